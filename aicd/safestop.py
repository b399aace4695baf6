"""Zero the actuator from outside the engine: the one safe-stop path.

Used by ``aicd safe-stop`` (systemd's ``ExecStopPost``) and by the supervisor when the
engine process ended without zeroing (killed, crashed, stuck and killed). It builds the
configured driver afresh in this process (after the driver's own
:meth:`~drivers.base.Driver.zero_before_build`, where it can zero from its parameters
alone, faster than a build), in two steps so that a constructor that fails
half-way still gets ``safe_stop()`` (which zeroes in any state, even UNCONFIGURED), reads
the output back where the driver can (:meth:`drivers.base.Driver.read_output`), then
closes the driver.

The report says what is known, no more: ``zeroed`` (the driver reported no failure),
``readback`` (the effort read back after the zero, or None where the driver cannot read
back) and ``message`` (one line for the log and the operator).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any


class _Clock:
    def now_ns(self) -> int:
        return time.monotonic_ns()


@dataclass(frozen=True)
class SafeStopReport:
    driver: str
    zeroed: bool
    readback: float | None
    message: str
    built: bool = True
    early: str | None = None  # what zero_before_build did (None: the driver cannot)

    @property
    def confirmed(self) -> bool:
        """The zero was read back from the device."""
        return self.zeroed and self.readback == 0.0


def safe_stop_driver(name: str, params: Any) -> SafeStopReport:
    """Build driver ``name`` with validated ``params``, zero it, read back, close it."""
    from drivers.registry import load

    cls = load(name)
    early: str | None = None
    try:
        if cls.zero_before_build(params):
            early = "zeroed before the build"
    except Exception as exc:
        early = f"zeroing before the build failed: {exc}"
    driver = cls.__new__(cls)
    built = True
    problem: str | None = None
    try:
        driver.__init__(params, _Clock())  # type: ignore[misc]
    except Exception as exc:
        built = False
        problem = f"driver constructor failed: {exc}"
    driver.safe_stop()
    err = getattr(driver, "last_error", None)  # a half-built object may lack it
    readback: float | None = None
    if built:
        try:
            readback = driver.read_output()
        except Exception as exc:
            problem = problem or f"read-back failed: {exc}"
        driver.close()
    zeroed = built and not err
    if not zeroed:
        text = f"safe stop FAILED: {problem or err}"
    elif readback is None:
        text = "output zeroed (this driver cannot read its output back)"
    elif readback == 0.0:
        text = "output zero (read back 0.0)"
    else:
        zeroed = False
        text = f"safe stop FAILED: the output reads back {readback!r} after zeroing"
    return SafeStopReport(name, zeroed, readback, text, built, early)

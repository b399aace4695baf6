"""What the engine needs of a control law. Pure math: no I/O, no clock, no threads.

Two kinds of law exist:

* An :class:`ImpulseController` decides one pulse per positioning event. The engine
  applies ``v = sgn(p)·Vsat`` for ``|p|`` µs, waits for the axis to settle, then calls
  ``observe``. Errors are in counts (``e = r - y``), pulses in signed µs.
* A :class:`SampleController` runs every sample period and returns an effort
  (signed fraction of full scale, -1..1).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class ImpulseController(Protocol):
    name: str

    def next_pulse(self, e_i: float) -> float:
        """Signed pulse length in µs meant to move the axis by ``e_i`` counts."""
        ...

    def observe(self, e_i: float, p_us: float, e_f: float) -> None:
        """Learn from a delivered pulse: error before (``e_i``) and after (``e_f``), counts."""
        ...

    def status(self) -> dict[str, Any]:
        """Every internal state as plain values (for ``status`` and recording)."""
        ...


@runtime_checkable
class SampleController(Protocol):
    name: str

    def step(self, e: float, dt: float) -> float:
        """Effort (-1..1) for error ``e`` counts after ``dt`` seconds since the last call."""
        ...

    def reset(self) -> None:
        """Forget integrator and derivative history (a new reference)."""
        ...

    def status(self) -> dict[str, Any]: ...

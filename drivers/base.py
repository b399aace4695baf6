"""The driver interface: one positioning axis (actuator + encoders), with a life cycle.

A driver knows registers, buses and plants; it knows nothing of control.

Units
    effort      signed fraction of the actuator's full scale, -1.0 ... +1.0
                (+1 drives the axis towards increasing counts at full voltage)
    position    encoder counts, already unwrapped to Python ints
                (load encoder: 16000 counts/rev on the ECP 220)
    current     amperes; NaN when the driver has no current sense

Life cycle (modelled on ros2_control hardware components)::

    UNCONFIGURED --configure()--> INACTIVE --activate()--> ACTIVE
         ^                           |  ^                     |
         |                           |  +---deactivate()------+
         +---------(never)           +--close()--> CLOSED
    any state --hook raised--> FAULT   (outputs zeroed; only deactivate/close/safe_stop)

* ``configure()`` opens the device read-only: inputs may be read, outputs may not.
* ``activate()`` allows outputs; the output starts at zero.
* ``deactivate()`` zeroes the output and forbids further writes.
* ``close()`` releases the device (deactivating first).
* ``safe_stop()`` zeroes the actuator in *any* state, even on a half-built object whose
  ``__init__`` raised, and never raises.

Every transition is idempotent: calling it in the state it leads to does nothing.
Nothing writes to a driver that is not ACTIVE: ``write_effort`` raises
:class:`DriverInactiveError`. A hook that raises puts the driver in FAULT, runs
``safe_stop`` and re-raises as :class:`DriverError` naming the driver and the stage.
"""

from __future__ import annotations

import abc
import contextlib
import enum
import math
from collections.abc import Mapping
from typing import Any, ClassVar, NamedTuple, Protocol

from pydantic import BaseModel, ConfigDict


class TimeSource(Protocol):
    """The engine's clock as a driver may see it (a simulated plant needs it)."""

    def now_ns(self) -> int:
        """Current time in ns on the engine's time base (monotonic or virtual)."""
        ...


class DriverState(enum.Enum):
    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    CLOSED = "closed"
    FAULT = "fault"


class Reading(NamedTuple):
    """One sample of the axis. A tuple so that the 10 kHz loop allocates nothing gc-tracked."""

    load_counts: int
    motor_counts: int
    current_a: float


class DriverError(RuntimeError):
    """A driver failed; the message names the driver and what it was doing."""


class DriverInactiveError(DriverError):
    """An output was written while the driver was not ACTIVE."""


class DriverFault(DriverError):
    """A run-time fault (lost bus, stuck ADC, impossible encoder jump, ...)."""


class CompiledPlant(Protocol):
    """A simulated plant the engine can advance inside its compiled loop.

    ``advance(state, params, effort, dt_s)`` and ``read(state, params, out)`` are numba
    functions over the live ``state``/``params`` arrays (not copies). A caller that
    advances ``state`` owns the plant's time from then on and hands it back with
    ``sync(t_ns, effort)`` when the compiled loop returns. ``current_scale`` is (ADC code
    of 0 A, amperes per ADC code), or None when the plant has no current sense.
    """

    @property
    def advance(self) -> Any: ...

    @property
    def read(self) -> Any: ...

    @property
    def state(self) -> Any: ...

    @property
    def params(self) -> Any: ...

    @property
    def current_scale(self) -> tuple[float, float] | None: ...

    def sync(self, t_ns: int, effort: float) -> None: ...


class DriverParams(BaseModel):
    """Base of every driver's parameter model: unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class Driver(abc.ABC):
    """Base class of every driver. Subclasses implement the ``_on_*`` hooks."""

    #: registered name (the entry-point name in group ``aicd.drivers``)
    name: ClassVar[str] = "driver"
    #: the pydantic model that validates this driver's ``params`` config section
    params_model: ClassVar[type[DriverParams]] = DriverParams
    #: capabilities the engine may rely on
    has_motor_encoder: ClassVar[bool] = False
    has_current_sense: ClassVar[bool] = False

    def __init__(self, params: DriverParams | Mapping[str, Any], clock: TimeSource) -> None:
        self._state = DriverState.UNCONFIGURED
        self.params = (
            params if isinstance(params, DriverParams) else self.params_model.model_validate(params)
        )
        self.clock = clock
        self.last_error: str | None = None

    # -- life cycle ------------------------------------------------------------------
    @property
    def state(self) -> DriverState:
        # getattr: safe on an object whose __init__ failed before setting it
        return getattr(self, "_state", DriverState.UNCONFIGURED)

    def configure(self) -> None:
        if self.state in (DriverState.INACTIVE, DriverState.ACTIVE):
            return
        self._require(DriverState.UNCONFIGURED, "configure")
        self._run_hook("configure", self._on_configure)
        self._state = DriverState.INACTIVE

    def activate(self) -> None:
        if self.state is DriverState.ACTIVE:
            return
        self._require(DriverState.INACTIVE, "activate")
        self._run_hook("activate", self._on_activate)
        self._state = DriverState.ACTIVE

    def deactivate(self) -> None:
        if self.state in (DriverState.INACTIVE, DriverState.UNCONFIGURED, DriverState.CLOSED):
            return
        was_fault = self.state is DriverState.FAULT
        self.safe_stop()
        if self.state is DriverState.ACTIVE:
            self._run_hook("deactivate", self._on_deactivate)
        if not was_fault:
            self._state = DriverState.INACTIVE

    def close(self) -> None:
        if self.state is DriverState.CLOSED:
            return
        self.safe_stop()
        if self.state is DriverState.ACTIVE:
            try:
                self._on_deactivate()
            except Exception as exc:  # closing anyway; remember why
                self.last_error = f"{self.name}: deactivate during close failed: {exc}"
        try:
            if self.state is not DriverState.UNCONFIGURED:
                self._on_close()
        except Exception as exc:
            self.last_error = f"{self.name}: close failed: {exc}"
        finally:
            self._state = DriverState.CLOSED

    def safe_stop(self) -> None:
        """Zero the actuator now. Any state, never raises."""
        try:
            self._zero_output()
        except Exception as exc:  # a safe stop must not throw; record it
            with contextlib.suppress(Exception):
                self.last_error = f"{getattr(self, 'name', 'driver')}: safe_stop failed: {exc}"

    # -- I/O -----------------------------------------------------------------------
    def read(self) -> Reading:
        """Sample the axis. Allowed in INACTIVE and ACTIVE."""
        st = self.state
        if st is not DriverState.ACTIVE and st is not DriverState.INACTIVE:
            raise DriverError(f"{self.name}: read() in state {st.value}; configure() first")
        try:
            return self._read()
        except DriverError as exc:
            self._fault("read", exc)
            raise
        except Exception as exc:
            self._fault("read", exc)
            raise DriverFault(f"{self.name}: read failed: {exc}") from exc

    def write_effort(self, effort: float) -> None:
        """Command ``effort`` (fraction of full scale, -1..1). Only in ACTIVE."""
        if self.state is not DriverState.ACTIVE:
            raise DriverInactiveError(
                f"{self.name}: write_effort() in state {self.state.value}; outputs need ACTIVE"
            )
        if not (-1.0 <= effort <= 1.0) or math.isnan(effort):
            raise ValueError(f"{self.name}: effort {effort!r} outside [-1, 1]")
        try:
            self._write(effort)
        except DriverError as exc:
            self._fault("write", exc)
            raise
        except Exception as exc:
            self._fault("write", exc)
            raise DriverFault(f"{self.name}: write failed: {exc}") from exc

    @classmethod
    def zero_before_build(cls, params: DriverParams) -> bool:
        """Zero the actuator from ``params`` alone, before the (slower) full build of a
        safe stop; True if it did. The default cannot (False): the safe stop then zeroes
        through the built driver only. Never raises past the caller's except."""
        return False

    def compiled_plant(self) -> CompiledPlant | None:
        """The plant's compiled functions and live arrays, for the engine's compiled
        virtual-time loop, or None (the default): this driver has no compiled plant and
        the engine runs its per-sample Python loop."""
        return None

    def probe(self) -> list[str]:
        """What answers on the configured hardware, one line per finding, opened
        read-only (``aicd probe``). The default lists :meth:`status`."""
        return [f"{k}: {v}" for k, v in self.status().items()]

    def read_output(self) -> float | None:
        """The output the actuator holds now, read back from the device (effort, -1..1),
        or None: this driver cannot read its output back. Any state; never raises past
        the caller's except. Who zeroes after a crash checks the zero with it."""
        return None

    def status(self) -> dict[str, Any]:
        """Every internal state worth seeing, as plain values."""
        return {"driver": self.name, "state": self.state.value, "last_error": self.last_error}

    # -- hooks for subclasses ------------------------------------------------------------
    def _on_configure(self) -> None:  # noqa: B027 (optional hook)
        """Open the device read-only."""

    def _on_activate(self) -> None:  # noqa: B027 (optional hook)
        """Enable outputs (at zero)."""

    def _on_deactivate(self) -> None:  # noqa: B027 (optional hook)
        """Disable outputs (already zeroed by safe_stop)."""

    def _on_close(self) -> None:  # noqa: B027 (optional hook)
        """Release the device."""

    @abc.abstractmethod
    def _zero_output(self) -> None:
        """Put the actuator at zero. Must work in any state, including half-built."""

    @abc.abstractmethod
    def _read(self) -> Reading: ...

    @abc.abstractmethod
    def _write(self, effort: float) -> None: ...

    # -- internals ---------------------------------------------------------------------
    def _require(self, expected: DriverState, stage: str) -> None:
        if self.state is not expected:
            raise DriverError(
                f"{self.name}: cannot {stage} from state {self.state.value} "
                f"(expected {expected.value})"
            )

    def _run_hook(self, stage: str, hook: Any) -> None:
        try:
            hook()
        except Exception as exc:
            self._fault(stage, exc)
            raise DriverError(f"{self.name}: {stage} failed: {exc}") from exc

    def _fault(self, stage: str, exc: BaseException) -> None:
        self.last_error = f"{self.name}: {stage} failed: {exc}"
        self._state = DriverState.FAULT
        self.safe_stop()

    def __enter__(self) -> Driver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

"""The driver interface: one positioning axis (actuator + encoders), with a life cycle.

A driver knows registers, buses and plants; it knows nothing of control.

Units
    effort      signed fraction of the actuator's full scale, -1.0 ... +1.0
                (+1 drives the axis towards increasing counts at full voltage)
    position    encoder counts, already unwrapped to Python ints
                (load encoder: 16000 counts/rev on the ECP 220); a driver without a motor
                encoder (``has_motor_encoder`` False) repeats the load count as the motor
                count, so whoever reads the motor position sees a rigid axis, not a jump
    current     amperes; NaN exactly when the driver has no current sense
                (``has_current_sense`` False)

Life cycle (modelled on ros2_control hardware components; ``reset`` is its ``on_error``)::

                  configure()              activate()
    UNCONFIGURED -------------> INACTIVE -------------> ACTIVE
         |                       ^  |  ^                  |
         |                       |  |  +--deactivate()----+
         |        reset() ok     |  |
         |     +-----------------+  +--close()--> CLOSED <-- close() from any state
         |     |
         +--> FAULT <-- a hook raised, in any state (outputs zeroed)
               |  ^
               +--+ reset() failed (still FAULT, last_error is the new error)

* ``configure()`` opens the device read-only: inputs may be read, outputs may not.
* ``activate()`` allows outputs; the output starts at zero.
* ``deactivate()`` zeroes the output and forbids further writes.
* ``close()`` releases the device (deactivating first).
* ``reset()`` is the way out of FAULT: zero the output, release the device as ``close``
  does (``_on_close``; a failure there is recorded, not raised), then re-run
  ``_on_configure``. Only if that succeeds does the driver land in INACTIVE (outputs still
  forbidden: ``activate()`` is then allowed again); else it stays in FAULT and raises
  with the new error. In INACTIVE or ACTIVE it does nothing (there is no fault to leave).
* ``safe_stop()`` zeroes the actuator in *any* state, even on a half-built object whose
  ``__init__`` raised, and never raises.

In FAULT only ``deactivate`` (zeroes, stays FAULT), ``close``, ``safe_stop`` and
``reset`` are allowed. Every transition is idempotent: calling it in the state it leads
to does nothing. Nothing writes to a driver that is not ACTIVE: ``write_effort`` raises
:class:`DriverInactiveError`. A hook that raises puts the driver in FAULT, runs
``safe_stop`` and re-raises as :class:`DriverError` naming the driver and the stage.

Optional abilities are methods of the base class with a documented default, never
attributes looked up by name: :meth:`Driver.compiled_plant`, :meth:`Driver.probe`,
:meth:`Driver.read_output`, :meth:`Driver.zero_before_build`, :meth:`Driver.device_keys`,
:attr:`Driver.has_motor_encoder` and :attr:`Driver.has_current_sense`.

Typed parameters: ``class MyDriver(Driver[MyParams])`` with ``params_model = MyParams``;
``self.params`` is then a ``MyParams`` for mypy. A bare ``Driver`` means
``Driver[DriverParams]`` and accepts every driver.
"""

from __future__ import annotations

import abc
import contextlib
import enum
import math
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, Generic, NamedTuple, Protocol, cast

from pydantic import BaseModel, ConfigDict
from typing_extensions import TypeVar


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


#: a driver's params model; covariant, so that every ``Driver[X]`` is a ``Driver``
P = TypeVar("P", bound=DriverParams, default=DriverParams, covariant=True)


class Driver(abc.ABC, Generic[P]):
    """Base class of every driver. Subclasses implement the ``_on_*`` hooks."""

    #: registered name (the entry-point name in group ``aicd.drivers``)
    name: ClassVar[str] = "driver"
    #: the pydantic model that validates this driver's ``params`` config section (``P``)
    params_model: ClassVar[type[DriverParams]] = DriverParams

    # class-level defaults: a half-built object (its __init__ raised) still has these
    _state: DriverState = DriverState.UNCONFIGURED
    #: the last failure, as one line naming the driver and the stage; None: none yet
    last_error: str | None = None
    #: how many times reset() left FAULT, and the fault each last left
    resets: int = 0
    last_reset_fault: str | None = None

    def __init__(self, params: DriverParams | Mapping[str, Any], clock: TimeSource) -> None:
        self._state = DriverState.UNCONFIGURED
        self.params: P = self._validate_params(params)
        self.clock = clock
        self.last_error = None

    @classmethod
    def _validate_params(cls, params: DriverParams | Mapping[str, Any]) -> P:
        model = cls.params_model
        if isinstance(params, model):
            return cast(P, params)
        if isinstance(params, DriverParams):
            raise DriverError(
                f"{cls.name}: params are a {type(params).__name__} (expected "
                f"{model.__name__}, or a mapping of its keys)"
            )
        return cast(P, model.model_validate(params))

    def _built_params(self) -> P | None:
        """``params``, or None on an object whose ``__init__`` failed before setting them
        (what a safe stop on a half-built driver has to live with)."""
        params = vars(self).get("params")
        return cast(P, params) if isinstance(params, self.params_model) else None

    # -- abilities (fixed per configured instance) ----------------------------------------
    @property
    def has_motor_encoder(self) -> bool:
        """The reading's ``motor_counts`` come from a motor encoder. False (the default):
        they repeat ``load_counts``."""
        return False

    @property
    def has_current_sense(self) -> bool:
        """The reading's ``current_a`` is measured. False (the default): it is NaN."""
        return False

    def abilities(self) -> dict[str, bool]:
        """What this configured driver offers (in ``status()`` and the default ``probe()``)."""
        return {
            "motor_encoder": self.has_motor_encoder,
            "current_sense": self.has_current_sense,
        }

    # -- life cycle ------------------------------------------------------------------
    @property
    def state(self) -> DriverState:
        return self._state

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

    def reset(self) -> None:
        """Leave FAULT: zero, release the device, configure again; INACTIVE if that
        succeeded, else still FAULT (raises, naming the new error). A no-op in INACTIVE and
        ACTIVE; from UNCONFIGURED or CLOSED an error (nothing to reset)."""
        st = self.state
        if st in (DriverState.INACTIVE, DriverState.ACTIVE):
            return
        self._require(DriverState.FAULT, "reset")
        fault = self.last_error
        self.safe_stop()
        try:
            self._on_close()
        except Exception as exc:  # configure again anyway: it says whether the device is back
            self.last_error = f"{self.name}: release before reset failed: {exc}"
        self._run_hook("reset (configure)", self._on_configure)
        self._state = DriverState.INACTIVE
        self.resets += 1
        self.last_reset_fault = fault
        self.last_error = None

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
                self.last_error = f"{self.name}: safe_stop failed: {exc}"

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

    @classmethod
    def device_keys(cls, params: DriverParams) -> list[str]:
        """The hardware this configuration drives, named from ``params`` alone (nothing is
        opened): the daemon's one-daemon-per-device lock keys, ``isa-port-0xBASE-0xEND``
        per ISA card, ``can-INTERFACE-CHANNEL-nodeN`` per CANopen node. The default: []
        (nothing outside this process)."""
        return []

    def compiled_plant(self) -> CompiledPlant | None:
        """The plant's compiled functions and live arrays, for the engine's compiled
        virtual-time loop, or None (the default): this driver has no compiled plant and
        the engine runs its per-sample Python loop."""
        return None

    def probe(self) -> list[str]:
        """What answers on the configured hardware, one line per finding, opened
        read-only (``aicd probe``). The default lists :meth:`status`, abilities first."""
        return [self.abilities_line()] + [
            f"{k}: {v}" for k, v in self.status().items() if k != "abilities"
        ]

    def abilities_line(self) -> str:
        """One probe line: which of the reading's channels are measured."""
        a = self.abilities()
        motor = "motor encoder" if a["motor_encoder"] else "no motor encoder (motor = load)"
        current = "current sense" if a["current_sense"] else "no current sense (current = NaN)"
        return f"axis: load encoder, {motor}, {current}"

    def read_output(self) -> float | None:
        """The output the actuator holds now, read back from the device (effort, -1..1),
        or None: this driver cannot read its output back. Any state; never raises past
        the caller's except. Who zeroes after a crash checks the zero with it."""
        return None

    def status(self) -> dict[str, Any]:
        """Every internal state worth seeing, as plain values."""
        return {
            "driver": self.name,
            "state": self.state.value,
            "last_error": self.last_error,
            "resets": self.resets,
            "last_reset_fault": self.last_reset_fault,
            "abilities": self.abilities(),
        }

    # -- hooks for subclasses ------------------------------------------------------------
    def _on_configure(self) -> None:
        """Open the device read-only."""

    def _on_activate(self) -> None:
        """Enable outputs (at zero)."""

    def _on_deactivate(self) -> None:
        """Disable outputs (already zeroed by safe_stop)."""

    def _on_close(self) -> None:
        """Release the device (also before ``reset`` configures again: ``_on_configure``
        must reopen whatever this released; both must cope with a half-done configure)."""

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

    def _run_hook(self, stage: str, hook: Callable[[], None]) -> None:
        try:
            hook()
        except Exception as exc:
            self._fault(stage, exc)
            raise DriverError(f"{self.name}: {stage} failed: {exc}") from exc

    def _fault(self, stage: str, exc: BaseException) -> None:
        self.last_error = f"{self.name}: {stage} failed: {exc}"
        self._state = DriverState.FAULT
        self.safe_stop()

    def __enter__(self) -> Driver[P]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

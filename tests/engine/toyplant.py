"""A test plug-in plant: a mass with Coulomb friction, integrated exactly (no time step).

Units: position ``x`` in load counts, velocity counts/s. With effort ``u`` (-1..1) the
drive is ``A·u`` counts/s² and Coulomb friction ``Fc`` counts/s² opposes motion; the
mass sticks when ``v = 0`` and ``|A·u + ext| <= Fc`` (``ext``: an external push in
counts/s², for the runaway test). Between effort changes the acceleration is constant
piecewise, so every segment is solved in closed form: results do not depend on how
the time is cut, and pulse edges can be checked to the nanosecond.

The plant also logs every change of the applied effort with its plant time (ns), so a
test can see exactly when the actuator went on and off in both engine paths.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numba import njit

from drivers.base import CompiledPlant, Driver, DriverParams, Reading

S_X = 0
S_V = 1
S_U = 2  # effort in force
S_T = 3  # plant time, ns (float: exact up to 2^53 ns)
S_NLOG = 4
LOG0 = 8
LOG_MAX = 4096
N_STATE = LOG0 + 2 * LOG_MAX

P_A = 0
P_FC = 1
P_EXT = 2
P_MOTOR_RATIO = 3


@njit(cache=True)
def toy_advance(state: Any, params: Any, duration_s: float, effort: float) -> None:
    if effort != state[S_U]:
        n = int(state[S_NLOG])
        if n < LOG_MAX:
            state[LOG0 + 2 * n] = state[S_T]
            state[LOG0 + 2 * n + 1] = effort
            state[S_NLOG] = n + 1
        state[S_U] = effort
    f = params[P_A] * effort + params[P_EXT]
    fc = params[P_FC]
    x = state[S_X]
    v = state[S_V]
    t = duration_s
    while t > 0.0:
        if v == 0.0:
            if abs(f) <= fc:
                break
            a = f - fc if f > 0 else f + fc
            x += 0.5 * a * t * t
            v = a * t
            break
        a = f - fc if v > 0 else f + fc
        if a * v < 0.0:
            t_stop = -v / a
            if t_stop <= t:
                x += v * t_stop + 0.5 * a * t_stop * t_stop
                v = 0.0
                t -= t_stop
                continue
        x += v * t + 0.5 * a * t * t
        v += a * t
        break
    state[S_X] = x
    state[S_V] = v
    state[S_T] += duration_s * 1e9


@njit(cache=True)
def toy_read(state: Any, params: Any, out: Any) -> None:
    c = math.floor(state[S_X])
    out[0] = float(int(c) & 0xFFFFFF)
    m = math.floor(state[S_X] * params[P_MOTOR_RATIO])
    out[1] = float(int(m) & 0xFFFFFF)
    out[2] = 2048.0 + 400.0 * state[S_U]


class ToyParams(DriverParams):
    accel: float = 2.0e6  # counts/s² at effort 1
    friction: float = 5.0e5  # counts/s²
    x0: float = 0.5
    motor_ratio: float = 0.25


class ToyDriver(Driver):
    """Driver over the toy plant; logs every write (t_ns, effort) for the tests."""

    name: ClassVar[str] = "toy"
    params_model: ClassVar[type[DriverParams]] = ToyParams
    has_motor_encoder: ClassVar[bool] = True
    has_current_sense: ClassVar[bool] = True

    def __init__(self, params: Any, clock: Any) -> None:
        super().__init__(params, clock)
        p = self.params
        assert isinstance(p, ToyParams)
        self.pstate = np.zeros(N_STATE)
        self.pstate[S_X] = p.x0
        self.pparams = np.array([p.accel, p.friction, 0.0, p.motor_ratio])
        self._effort = 0.0
        self._last_ns: int | None = None
        self._out = np.zeros(3)
        toy_read(self.pstate, self.pparams, self._out)
        self._raw = [int(self._out[0]), int(self._out[1])]
        self._unw = [self._signed(self._raw[0]), self._signed(self._raw[1])]
        self.writes: list[tuple[int, float]] = []
        self.fail_read_after: int | None = None
        self.reads = 0

    @staticmethod
    def _signed(raw: int) -> int:
        return raw - (1 << 24) if raw >= (1 << 23) else raw

    def _catch_up(self) -> None:
        now = int(self.clock.now_ns())
        if self._last_ns is None:
            self._last_ns = now
            self.pstate[S_T] = float(now)
            return
        if now > self._last_ns:
            toy_advance(self.pstate, self.pparams, (now - self._last_ns) * 1e-9, self._effort)
            self._last_ns = now

    def _on_configure(self) -> None:
        self._catch_up()

    def _zero_output(self) -> None:
        try:
            if getattr(self, "_last_ns", None) is not None:
                self._catch_up()
        finally:
            if hasattr(self, "_effort"):
                self._effort = 0.0
                self.writes.append((int(self.clock.now_ns()), 0.0))

    def _read(self) -> Reading:
        self.reads += 1
        if self.fail_read_after is not None and self.reads > self.fail_read_after:
            raise OSError("toy: bus lost")
        self._catch_up()
        toy_read(self.pstate, self.pparams, self._out)
        for i in (0, 1):
            raw = int(self._out[i])
            d = (raw - self._raw[i]) & 0xFFFFFF
            if d >= 1 << 23:
                d -= 1 << 24
            self._unw[i] += d
            self._raw[i] = raw
        return Reading(self._unw[0], self._unw[1], (float(self._out[2]) - 2048.0) * 0.01)

    def _write(self, effort: float) -> None:
        self._catch_up()
        self._effort = float(effort)
        self.writes.append((int(self.clock.now_ns()), float(effort)))

    # -- the compiled-loop interface the engine uses ----------------------------------
    def compiled_plant(self) -> CompiledPlant | None:
        return _ToyCompiledPlant(self)

    def _sync_compiled(self, t_ns: int, effort: float) -> None:
        self._last_ns = int(t_ns)
        self._effort = float(effort)

    @property
    def effort(self) -> float:
        return self._effort

    def plant_log(self) -> list[tuple[int, float]]:
        """(plant time ns, effort) at every change of the applied effort."""
        n = int(self.pstate[S_NLOG])
        return [
            (round(self.pstate[LOG0 + 2 * i]), float(self.pstate[LOG0 + 2 * i + 1]))
            for i in range(n)
        ]


class _ToyCompiledPlant:
    def __init__(self, driver: ToyDriver) -> None:
        self._driver = driver
        self.advance = toy_advance
        self.read = toy_read
        self.state = driver.pstate
        self.params = driver.pparams
        self.current_scale: tuple[float, float] | None = (2048.0, 0.01)

    def sync(self, t_ns: int, effort: float) -> None:
        self._driver._sync_compiled(t_ns, effort)


class NoCompiledToyDriver(ToyDriver):
    """The toy without a compiled plant: the engine must use its Python loop."""

    def compiled_plant(self) -> CompiledPlant | None:
        return None

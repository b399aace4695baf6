"""What the register emulators are coupled to: a position/current source that takes effort.

Interface (:class:`AxisSource`)
    ``sample(t_ns) -> AxisSample``  advance the source to ``t_ns`` (never backwards) and
                                   return load and motor position in quadrature edges
                                   (= x4 counts; the ECP 220 load encoder gives 16000/rev)
                                   and the motor current in A.
    ``set_effort(t_ns, effort)``    from ``t_ns`` on, the motor sees ``effort`` (signed
                                   fraction of Vsat, -1..1), held until the next call.

:class:`SimpleAxis` is a small stand-in plant (rigid inertia with viscous and Coulomb
friction, fixed-step semi-implicit Euler)::

    a = a_max * effort - c_visc * v - a_coulomb * sgn(v)      (counts/s^2)
    sticks (v = 0) while |a_max * effort| <= a_coulomb and v == 0
    i = i_max * effort - k_emf * v                             (A; i_max = Vsat/R)

:class:`ScriptedSource` replays a function of time (tests: jumps, wrap-around).
:func:`make_source` builds what the config names; ``plant: ecp220`` couples the simulated
ECP 220 (``drivers.sim.plant.Ecp220Plant``, with ``advance(duration_s, effort)``/``read()``)
when that module is present.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Literal, NamedTuple, Protocol

from pydantic import Field

from drivers.base import DriverParams


class AxisSample(NamedTuple):
    load_counts: float
    motor_counts: float
    current_a: float


class AxisSource(Protocol):
    def sample(self, t_ns: int) -> AxisSample: ...

    def set_effort(self, t_ns: int, effort: float) -> None: ...


class SimpleAxis:
    """Rigid axis with viscous + Coulomb friction; positions in x4 counts."""

    def __init__(
        self,
        a_max_counts_s2: float = 2.0e6,
        c_visc_per_s: float = 30.0,
        a_coulomb_counts_s2: float = 3.0e5,
        i_max_a: float = 10.0 / 1.896,
        k_emf_a_per_count_s: float = 2.0e-6,
        motor_per_load: float = 1.0,
        step_ns: int = 20_000,
        start_counts: float = 0.0,
    ) -> None:
        self.a_max = a_max_counts_s2
        self.c_visc = c_visc_per_s
        self.a_coulomb = a_coulomb_counts_s2
        self.i_max = i_max_a
        self.k_emf = k_emf_a_per_count_s
        self.motor_per_load = motor_per_load
        self.step_ns = step_ns
        self.t_ns: int | None = None
        self.pos = float(start_counts)
        self.vel = 0.0
        self.effort = 0.0

    def _advance(self, t_ns: int) -> None:
        if self.t_ns is None:
            self.t_ns = t_ns
            return
        while self.t_ns < t_ns:
            dt_ns = min(self.step_ns, t_ns - self.t_ns)
            dt = dt_ns * 1e-9
            drive = self.a_max * self.effort
            if self.vel == 0.0 and abs(drive) <= self.a_coulomb:
                acc = 0.0
            else:
                sgn = math.copysign(1.0, self.vel if self.vel != 0.0 else drive)
                acc = drive - self.c_visc * self.vel - self.a_coulomb * sgn
                new_vel = self.vel + acc * dt
                if self.vel != 0.0 and (new_vel > 0) != (self.vel > 0):
                    new_vel = 0.0  # friction stops the axis; it does not reverse it
                self.vel = new_vel
            self.pos += self.vel * dt
            self.t_ns += dt_ns

    def sample(self, t_ns: int) -> AxisSample:
        self._advance(t_ns)
        current = self.i_max * self.effort - self.k_emf * self.vel
        return AxisSample(self.pos, self.pos * self.motor_per_load, current)

    def set_effort(self, t_ns: int, effort: float) -> None:
        self._advance(t_ns)
        self.effort = max(-1.0, min(1.0, effort))


class ScriptedSource:
    """Positions from ``fn(t_ns) -> (load, motor)``; records the efforts it was given."""

    def __init__(self, fn: Callable[[int], tuple[float, float]]) -> None:
        self.fn = fn
        self.efforts: list[tuple[int, float]] = []
        self.effort = 0.0

    def sample(self, t_ns: int) -> AxisSample:
        load, motor = self.fn(t_ns)
        return AxisSample(load, motor, 0.0)

    def set_effort(self, t_ns: int, effort: float) -> None:
        self.effort = effort
        self.efforts.append((t_ns, effort))


class PlantSource:
    """Adapter for ``drivers.sim.plant.Ecp220Plant`` (``advance(duration_s, effort)``,
    unquantised ``load_counts()``/``motor_counts()``, current in ``status()``)."""

    def __init__(self, plant: Any, current_index: int) -> None:
        self.plant = plant
        self.current_index = current_index  # index of the motor current in plant.state
        self.t_ns: int | None = None
        self.effort = 0.0
        self._last: AxisSample | None = None

    def _advance(self, t_ns: int) -> None:
        if self.t_ns is None:
            self.t_ns = t_ns
        elif t_ns > self.t_ns:
            self.plant.advance((t_ns - self.t_ns) * 1e-9, self.effort)
            self.t_ns = t_ns
            self._last = None

    def sample(self, t_ns: int) -> AxisSample:
        self._advance(t_ns)
        if self._last is None:
            p = self.plant
            cur = float(p.state[self.current_index])
            self._last = AxisSample(p.load_counts(), p.motor_counts(), cur)
        return self._last

    def set_effort(self, t_ns: int, effort: float) -> None:
        self._advance(t_ns)
        self.effort = max(-1.0, min(1.0, effort))


class SourceParams(DriverParams):
    """The simulated axis behind the emulators (``emulator.plant`` in config)."""

    plant: Literal["simple", "ecp220"] = Field(
        "simple", description="simple: SimpleAxis; ecp220: drivers.sim.plant.Ecp220Plant"
    )
    preset: str = Field("ecp220", min_length=1, description="ecp220 plant preset")
    seed: int = Field(1, ge=0, description="ecp220 plant seed")
    start_counts: float = Field(0.0, description="initial load position (x4 counts)")


def make_source(params: SourceParams) -> AxisSource:
    if params.plant == "simple":
        return SimpleAxis(start_counts=params.start_counts)
    from drivers.sim.layout import S_I
    from drivers.sim.plant import Ecp220Plant  # numba: imported only when asked for

    plant = Ecp220Plant(params.preset, seed=params.seed, position_counts=params.start_counts)
    return PlantSource(plant, S_I)

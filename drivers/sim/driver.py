"""``sim``: the simulated ECP 220 plant behind the driver interface.

On every ``read()``/``write_effort()`` the plant is first advanced from its last time to
``clock.now_ns()`` with the effort that was in force over that interval (exact at the
instant: the integrator shortens its substep to hit it). Then:

* ``read()``: samples the load and motor 24-bit counters and unwraps them
  (delta = (raw - last) mod 2^24, taken in [-2^23, 2^23)), and converts the ADC code to
  amperes: i = (code - 2048) * (10 V / 4096) / 0.245 ohm.
* ``write_effort(e)``: from now on the DAC holds round(e * 807) codes (see
  :mod:`drivers.sim.plant`; +1 = +10 V at the motor).

The clock is the engine's: monotonic in real time (``clock: realtime``) or virtual
(``clock: virtual``); the driver only reads it. Outputs are zero unless ACTIVE.

``output_latch: KEY`` mirrors the DAC's effort into a shared-memory latch
(:mod:`drivers.latch`) on every write and zero, so that the simulated actuator outlives
the engine process as a real DAC does: after ``kill -9`` of the engine the latch still
holds the pulse's effort until a safe stop (the supervisor's, or ``aicd safe-stop``)
zeroes it, and :meth:`SimDriver.read_output` reads it back. The compiled virtual-time
loop writes the plant directly; the latch then follows at each ``CompiledPlant.sync``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar, Literal

import numpy as np

from drivers.base import (
    CompiledPlant,
    Driver,
    DriverError,
    DriverParams,
    Reading,
    TimeSource,
)
from drivers.latch import OutputLatch
from drivers.sim.layout import P_ADC_HALF, P_ADC_LSB, P_COUNTER_MOD, P_RSENSE
from drivers.sim.plant import Ecp220Plant, advance_kernel_for, plant_read
from drivers.sim.presets import load_preset


class SimParams(DriverParams):
    """``driver.params`` for ``sim``."""

    preset: str = "ecp220"
    seed: int = 0
    clock: Literal["realtime", "virtual"] = "virtual"
    initial_load_counts: int = 0
    output_latch: str | None = None  # a drivers.latch key; null = no latch


class SimDriver(Driver[SimParams]):
    name: ClassVar[str] = "sim"
    params_model: ClassVar[type[DriverParams]] = SimParams

    # class-level defaults: what _zero_output needs exists even on a half-built object
    _effort: float = 0.0
    _last_ns: int | None = None
    _latch: OutputLatch | None = None

    def __init__(self, params: DriverParams | Mapping[str, Any], clock: TimeSource) -> None:
        super().__init__(params, clock)
        p = self.params
        self.sim_params: SimParams = p
        self.preset = load_preset(p.preset)
        self.plant = Ecp220Plant(self.preset, seed=p.seed, position_counts=p.initial_load_counts)
        self._effort = 0.0
        self._last_ns: int | None = None
        self._out = np.zeros(3)
        self._mod = int(self.plant.params[P_COUNTER_MOD])
        self._half_mod = self._mod // 2
        self._raw_load = 0
        self._raw_motor = 0
        self._load = 0
        self._motor = 0
        self._amps_per_code = float(self.plant.params[P_ADC_LSB] / self.plant.params[P_RSENSE])
        self._adc_half = float(self.plant.params[P_ADC_HALF])
        self._latch = OutputLatch(p.output_latch) if p.output_latch else None
        self._init_counters()

    def _init_counters(self) -> None:
        plant_read(self.plant.state, self.plant.params, self._out)
        self._raw_load = int(self._out[0])
        self._raw_motor = int(self._out[1])
        # the counters hold absolute counts; read them back signed
        self._load = (
            self._raw_load - self._mod if self._raw_load >= self._half_mod else self._raw_load
        )
        self._motor = (
            self._raw_motor - self._mod if self._raw_motor >= self._half_mod else self._raw_motor
        )

    # -- plant time ------------------------------------------------------------------
    def _catch_up(self) -> None:
        now = int(self.clock.now_ns())
        last = self._last_ns
        if last is None:
            self._last_ns = now
            return
        if now < last:
            raise DriverError(f"{self.name}: clock went backwards ({now} ns < {last} ns)")
        if now > last:
            advance = advance_kernel_for(self.plant.params)
            advance(self.plant.state, self.plant.params, (now - last) * 1e-9, self._effort)
            self._last_ns = now

    @property
    def has_motor_encoder(self) -> bool:
        return True

    @property
    def has_current_sense(self) -> bool:
        return True

    # -- hooks -------------------------------------------------------------------------
    def _on_configure(self) -> None:
        key = self.params.output_latch
        if key and (self._latch is None or self._latch.closed):  # closed by a reset's release
            self._latch = OutputLatch(key)
        self._effort = 0.0
        # first configure: the plant's time starts now; after a reset it has run on (at
        # zero effort since the fault's safe stop) up to now
        self._catch_up()

    def _on_activate(self) -> None:
        self._catch_up()
        self._effort = 0.0

    def _zero_output(self) -> None:
        # advance with the old effort up to now, then zero (never raises past safe_stop)
        try:
            if self._last_ns is not None:
                self._catch_up()
        finally:
            self._effort = 0.0
            latch = self._latch
            if latch is not None and not latch.closed:
                latch.set(0.0)

    @classmethod
    def zero_before_build(cls, params: DriverParams) -> bool:
        """The latch alone is the simulated DAC: zero it without building a plant."""
        key = params.output_latch if isinstance(params, SimParams) else None
        if not key:
            return False
        latch = OutputLatch(key)
        try:
            latch.set(0.0)
        finally:
            latch.close()
        return True

    def read_output(self) -> float | None:
        """The effort the latch holds (what a meter on the DAC would show); None: no latch."""
        latch = self._latch
        return None if latch is None or latch.closed else latch.get()

    def _read(self) -> Reading:
        self._catch_up()
        out = self._out
        plant_read(self.plant.state, self.plant.params, out)
        raw_l = int(out[0])
        raw_m = int(out[1])
        d = (raw_l - self._raw_load) % self._mod
        if d >= self._half_mod:
            d -= self._mod
        self._load += d
        self._raw_load = raw_l
        d = (raw_m - self._raw_motor) % self._mod
        if d >= self._half_mod:
            d -= self._mod
        self._motor += d
        self._raw_motor = raw_m
        current = (float(out[2]) - self._adc_half) * self._amps_per_code
        return Reading(self._load, self._motor, current)

    def _write(self, effort: float) -> None:
        self._catch_up()
        self._effort = float(effort)
        if self._latch is not None:
            self._latch.set(self._effort)

    def _on_close(self) -> None:
        if self._latch is not None:
            self._latch.close()

    # -- for the engine's compiled virtual-time loop ------------------------------------
    def compiled_plant(self) -> CompiledPlant:
        """The plant's numba functions and its live arrays (see ``CompiledPlant``)."""
        return _SimCompiledPlant(self)

    def _sync_compiled(self, t_ns: int, effort: float) -> None:
        """A compiled loop advanced the plant to ``t_ns`` with ``effort`` in force last:
        take that as the driver's own time and effort, so its clock catch-up resumes there."""
        self._last_ns = int(t_ns)
        self._effort = float(effort)
        if self._latch is not None:
            self._latch.set(self._effort)

    def status(self) -> dict[str, Any]:
        st = super().status()
        st.update(
            {
                "preset": self.preset.name,
                "seed": self.plant.seed,
                "clock": self.sim_params.clock,
                "effort": self._effort,
                "load_counts": self._load,
                "motor_counts": self._motor,
                "plant": self.plant.status(),
            }
        )
        return st

    @property
    def effort(self) -> float:
        """The effort in force (zero unless ACTIVE and written)."""
        return self._effort if math.isfinite(self._effort) else 0.0


class _SimCompiledPlant:
    """:class:`~drivers.base.CompiledPlant` over one :class:`SimDriver`'s plant."""

    def __init__(self, driver: SimDriver) -> None:
        self._driver = driver
        self.advance = advance_kernel_for(driver.plant.params)
        self.read = plant_read
        self.state = driver.plant.state
        self.params = driver.plant.params
        self.current_scale: tuple[float, float] | None = (
            driver._adc_half,
            driver._amps_per_code,
        )

    def sync(self, t_ns: int, effort: float) -> None:
        self._driver._sync_compiled(t_ns, effort)

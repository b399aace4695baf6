"""The oracle's one coupling to the engine: clone its state, replay a pulse, read the outcome.

Everything the oracle knows of the engine and plant is here, so that an engine refactor is
adapted in this module alone. It uses only public names: ``Engine.si``/``Engine.sf`` (the
kernel registers ``K.I_*``/``K.F_*``), ``Engine.ecfg``, ``Engine.period_ns``,
``Engine.driver.compiled_plant()`` (live plant ``state``/``params`` arrays) and
``aicd.engine.vloop.make_virtual_runner`` (the engine's own compiled virtual-time loop; it is
cached per plant, so the replay runs the very function the engine runs).

A decision of an impulse law is taken at the engine's decision sample ``t_d`` (``si[I_T_SAMPLE]``:
the settle sample of the previous pulse, or the sample before the reference was applied).
A replay of a candidate pulse ``p`` [µs], on copies of everything that evolves::

    si', sf', plant state'  = copies of si, sf, plant state   (the plant state holds the
                              friction noise n(t), its next update time and the Park-Miller
                              LCG state S_RNG: the noise generator is cloned with it)
    p = cap_pulse(p, max_pulse_us)                             as the engine's _arm
    si'[RING_CAP] = 0                                          (no samples to a ring)
    arm_pulse(si', arm_t_ns = t_d + pulse_lead_samples·T, p)   the engine's own arming
                              (aicd.engine.arming: ARM_T, PULSE_NS, PULSE_LEVEL, no travel
                              cut, no brake, PULSES += 1, MODE = ARMED)
    run the compiled loop on the copies until SETTLED, SETTLE_TIMEOUT or FAULT

The outcome is read from the copies exactly as the engine reads its own registers at that
event: ``y_f = si'[I_Y]``, the settle sample ``si'[I_T_SAMPLE]``, and ``t_in = si'[I_T_IN]``
(first sample of the final unbroken run inside the tolerance; settling time
``t_in - si[I_T_REF]``). The params array is shared (the plant only reads it).
Cost: one replay is one pulse plus its settle detection in the compiled loop (about
0.1-0.5 s of virtual time), plus three array copies (si is ~60 k int64 with its histograms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from aicd.engine import kernels as K
from aicd.engine.arming import arm_pulse, cap_pulse
from aicd.engine.vloop import make_virtual_runner

#: The engine slot the oracle runs in. The engine's method list is fixed today (``aic``,
#: the Y&T laws, ``fixed``, ``pid``); like the study's AIC variants, the oracle takes the
#: ``aic`` slot (an impulse law slot with no kernel state). After the plug-in refactor,
#: set this to ``"oracle"`` once the engine accepts registry names.
ENGINE_SLOT = "aic"


class OracleUnavailable(ValueError):
    """The engine's driver cannot be cloned (no compiled simulated plant)."""


@dataclass(frozen=True, slots=True)
class Outcome:
    """What a replayed pulse did, as the engine would see it at the pulse's settle event."""

    p_us: float  # the pulse replayed (after the engine's cap) [µs]
    y_f_counts: int  # position at the settle event [counts]
    settle_ns: int  # the settle event's sample [engine ns]
    t_in_ns: int  # first sample of the final run inside the tolerance; -1 = outside
    event: str  # "settled", "timeout" or "fault"

    def lands(self, r_counts: int, tol_counts: float) -> bool:
        return self.event == "settled" and abs(r_counts - self.y_f_counts) <= tol_counts


class EngineCloneSource:
    """Clones one :class:`~aicd.engine.engine.Engine` on a compiled simulated plant.

    ``snapshot()`` copies the state at a decision; ``replay(p)`` runs a pulse on a fresh copy
    of that snapshot. Build it with :func:`clone_source_for` (which refuses an engine whose
    driver cannot be cloned).
    """

    def __init__(self, engine: Any, compiled: Any) -> None:
        self._engine = engine
        self._cp = compiled
        self._run = make_virtual_runner(compiled.advance, compiled.read, compiled.current_scale)
        self._lead_ns = int(engine.ecfg.pulse_lead_samples) * int(engine.period_ns)
        self._max_pulse_us = float(engine.ecfg.max_pulse_us)
        self._snap_si = np.empty_like(engine.si)
        self._snap_sf = np.empty_like(engine.sf)
        self._snap_ps = np.empty_like(compiled.state)
        self._si = np.empty_like(engine.si)
        self._sf = np.empty_like(engine.sf)
        self._ps = np.empty_like(compiled.state)
        self._ring = np.zeros((1, K.SAMPLE_WIDTH))
        self._pid = np.zeros(16)
        self._rbuf = np.zeros(3)
        self.replays = 0  # replays since construction (cost accounting)

    @property
    def max_pulse_us(self) -> float:
        return self._max_pulse_us

    @property
    def period_ns(self) -> int:
        return int(self._engine.period_ns)

    def snapshot(self) -> int:
        """Copy the engine and plant state now (at a decision); return the decision sample."""
        np.copyto(self._snap_si, self._engine.si)
        np.copyto(self._snap_sf, self._engine.sf)
        np.copyto(self._snap_ps, self._cp.state)
        return int(self._snap_si[K.I_T_SAMPLE])

    def tolerance_counts(self) -> float:
        """The snapshot's move tolerance (``F_TOL``) [counts]."""
        return float(self._snap_sf[K.F_TOL])

    def reference_applied_ns(self) -> int:
        """The sample at which the snapshot's reference was applied (``T_REF``) [ns]."""
        return int(self._snap_si[K.I_T_REF])

    def replay(self, p_us: float) -> Outcome:
        """Apply ``p_us`` to a copy of the snapshot and run it to its settle event."""
        if not math.isfinite(p_us):
            raise ValueError(f"replay: pulse must be a finite number of µs, got {p_us!r}")
        p, _clamped = cap_pulse(float(p_us), self._max_pulse_us)
        si, sf, ps = self._si, self._sf, self._ps
        np.copyto(si, self._snap_si)
        np.copyto(sf, self._snap_sf)
        np.copyto(ps, self._snap_ps)
        si[K.I_RING_CAP] = 0
        arm_pulse(si, arm_t_ns=int(self._snap_si[K.I_T_SAMPLE]) + self._lead_ns, p_us=p)
        self.replays += 1
        while True:
            ev = int(
                self._run(
                    si, sf, self._ring, self._pid, self._pid, ps, self._cp.params, self._rbuf,
                    K.NEVER, 1 << 40,
                )
            )  # fmt: skip
            if ev in (K.EV_SETTLED, K.EV_SETTLE_TIMEOUT, K.EV_FAULT):
                break
        name = {K.EV_SETTLED: "settled", K.EV_SETTLE_TIMEOUT: "timeout"}.get(ev, "fault")
        return Outcome(p, int(si[K.I_Y]), int(si[K.I_T_SAMPLE]), int(si[K.I_T_IN]), name)


def clone_source_for(engine: Any) -> EngineCloneSource:
    """A clone source over ``engine``, or :class:`OracleUnavailable` naming the driver."""
    driver = engine.driver
    name = getattr(driver, "name", type(driver).__name__)
    compiled = driver.compiled_plant() if bool(getattr(engine, "virtual", False)) else None
    if compiled is None:
        why = (
            "it runs in real time"
            if not getattr(engine, "virtual", False)
            else "it has no compiled plant (real hardware or a register-level emulator)"
        )
        raise OracleUnavailable(
            f"the oracle needs a clonable simulated plant in virtual time; driver {name!r} "
            f"cannot be cloned: {why}. Use driver 'sim' with clock: virtual."
        )
    return EngineCloneSource(engine, compiled)

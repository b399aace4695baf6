"""The hold: an effort the kernel outputs whenever no pulse is on, for a HoldingLaw.

A :class:`~aicd.control.protocols.HoldingLaw` (an integral term against a steady load:
a return spring, gravity) is asked ``law.hold_effort(ctx)`` at every decision of the law
(before its pulse is decided) and once when one of its references is finished (met or
``n_max``), with the context at that sample::

    asked  = law.hold_effort(ctx)                  [signed fraction of full scale]
    hold   = clamp(asked, -hold_max, +hold_max)    engine.hold_max; 0 = holding off
    sf[HOLD_EFFORT] = hold;  sf[HOLD_ASKED] = asked
    no pulse on (IDLE, SETTLE, ARMED): sf[OUT] = hold   (written at the next sample)
    every pulse end writes EDGE_OUT = hold          (pulses stay ±1: full voltage)

A law that raises, or asks a non-finite effort, gets an ``error`` event and the hold is
dropped. The hold stays on after a met reference while the law stays the engine's; it
drops to 0 (``_zero_now``; the kernel's ``trip``) on stop, disable, a fault (watchdog
included), a change of method, ``reset``, a job of another method or kind (training,
pulse lists: open loop from rest) and on every exit path (``zero_and_close``, the safe
stop). ``status()["hold"]`` shows the effort, what was asked, ``hold_max`` and whether
holding is off.
"""

from __future__ import annotations

import math

from aicd.control.protocols import HoldingLaw, LawContext
from aicd.engine import kernels as K
from aicd.engine.limits import SoftLimits

_NO_PULSE_ON = (K.M_IDLE, K.M_SETTLE, K.M_ARMED)


class Holding(SoftLimits):
    def _ask_hold(self, law: HoldingLaw, ctx: LawContext, method: str, cmd_id: object) -> None:
        """Ask the law for its hold at this decision and apply it, clamped."""
        try:
            asked = float(law.hold_effort(ctx))
        except Exception as exc:
            self._emit({"ev": "error", "cmd_id": cmd_id, "message": f"hold_effort: {exc}"})
            self._drop_hold()
            return
        if not math.isfinite(asked):
            message = f"hold_effort returned {asked!r}: expected a finite effort in [-1, 1]"
            self._emit({"ev": "error", "cmd_id": cmd_id, "message": message})
            self._drop_hold()
            return
        limit = float(self.ecfg.hold_max)
        held = max(-limit, min(limit, asked)) + 0.0  # (+ 0.0: no -0.0 in the status)
        self._set_hold(held, asked, method)

    def _set_hold(self, effort: float, asked: float, method: str | None) -> None:
        si, sf = self.si, self.sf
        sf[K.F_HOLD_ASKED] = asked
        sf[K.F_HOLD_EFFORT] = effort
        if int(si[K.I_BRAKE_STAGE]) != K.BS_GAP:  # (in a gap, the next edge is the brake)
            sf[K.F_EDGE_OUT] = effort
        if int(si[K.I_MODE]) in _NO_PULSE_ON:
            sf[K.F_OUT] = effort
        # (idle with a hold on, the kernel's runaway check is armed at once, from the
        # position idle began at, and the soft limits apply: a hold must never carry the
        # load away)
        self._hold_method = method if effort != 0.0 else None

    def _drop_hold(self) -> None:
        """The hold to 0 (written at the next sample; ``_zero_now`` writes at once)."""
        if self.sf[K.F_HOLD_EFFORT] != 0.0 or self.sf[K.F_HOLD_ASKED] != 0.0:
            self._set_hold(0.0, 0.0, None)
        self._hold_method = None

"""The engine's safe states outside the kernel: zero the output now (the hold and a
pending brake with it), and the soft limits a move is checked against (widened for a
recovery move that starts outside them)."""

from __future__ import annotations

from aicd.engine import kernels as K
from aicd.engine.state import EngineState
from drivers.base import DriverError


class SoftLimits(EngineState):
    def _zero_now(self) -> None:
        """Output to zero at once (between samples); cancel a pulse in progress, a plan's
        brake that has not fired and the hold."""
        si, sf = self.si, self.sf
        sf[K.F_OUT] = 0.0
        si[K.I_EDGE_T] = K.NEVER
        si[K.I_BRAKE_STAGE] = K.BS_NONE
        sf[K.F_EDGE_OUT] = 0.0
        sf[K.F_HOLD_EFFORT] = 0.0
        sf[K.F_HOLD_ASKED] = 0.0
        self._hold_method = None
        mode = int(si[K.I_MODE])
        if mode in (K.M_ARMED, K.M_PULSE, K.M_SETTLE, K.M_PID):
            K.enter_idle(si, int(si[K.I_T_SAMPLE]), False)
        if sf[K.F_OUT_W] != 0.0:
            if self.fast:
                sf[K.F_PLANT_EFFORT] = 0.0
            else:
                try:
                    self.driver.write_effort(0.0)
                except DriverError:
                    self.driver.safe_stop()
            sf[K.F_OUT_W] = 0.0

    def _check_ref(self, v: int) -> int | str:
        lo, hi = self.ecfg.soft_limit_min_counts, self.ecfg.soft_limit_max_counts
        if not lo <= v <= hi:
            return f"reference {v} outside the soft limits [{lo}, {hi}] counts"
        return v

    def _outside_limits(self) -> str | None:
        """Why the axis is outside the soft limits now, or None."""
        y = int(self.si[K.I_Y])
        lo, hi = self.ecfg.soft_limit_min_counts, self.ecfg.soft_limit_max_counts
        if lo <= y <= hi:
            return None
        return (
            f"position {y} counts is outside the soft limits [{lo}, {hi}]: only a move "
            "back inside them (a recovery move) is allowed"
        )

    def _allow_recovery(self) -> None:
        """Outside a soft limit, this reference (inside them: checked) may travel back in;
        it trips only if it goes ``recovery_slack_counts`` further out than it started."""
        si = self.si
        y = int(si[K.I_Y])
        slack = self.ecfg.recovery_slack_counts
        si[K.I_SOFT_MIN] = min(self.ecfg.soft_limit_min_counts, y - slack)
        si[K.I_SOFT_MAX] = max(self.ecfg.soft_limit_max_counts, y + slack)

    def _restore_limits(self) -> None:
        self.si[K.I_SOFT_MIN] = self.ecfg.soft_limit_min_counts
        self.si[K.I_SOFT_MAX] = self.ecfg.soft_limit_max_counts

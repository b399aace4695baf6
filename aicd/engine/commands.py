"""The engine's command handlers: one small handler per command, found in a table.

Every command popped from the ring is first parsed (:func:`aicd.engine.api.parse_command`:
the shape of its keys), then handed to its handler, which checks what depends on the
engine's state (fault, disabled, busy, soft limits, a known method) and either acts or
answers ``error``; a refused command changes nothing. A handler that raises is answered
with an ``error`` too: the engine never crashes on a command.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

from aicd.control.protocols import StatefulLaw
from aicd.engine import api
from aicd.engine import kernels as K
from aicd.engine.jobs import MoveJob, PulseListJob, TrainingJob
from aicd.engine.lawbook import AIC
from aicd.engine.state import EngineState
from drivers.base import DriverError

COUNT_LIMIT = 2**53


class Commands(EngineState):
    """See the module docstring; :data:`HANDLERS` names each command's handler."""

    def _poll_commands(self) -> None:
        for raw in self._cmds.pop_all():
            cid = raw.get("id") if isinstance(raw, dict) else None
            try:
                cmd = api.parse_command(raw)
                HANDLERS[cmd["cmd"]](self, cmd)
            except api.CommandError as exc:
                self._emit({"ev": "error", "cmd_id": cid, "message": str(exc)})
            except Exception as exc:  # the engine answers, never crashes on a command
                message = f"{type(exc).__name__}: {exc}"
                self._emit({"ev": "error", "cmd_id": cid, "message": message})

    def _error(self, cmd: Any, message: str) -> None:
        self._emit({"ev": "error", "cmd_id": cmd["id"], "message": message})

    def _ack(self, cmd: Any, **extra: Any) -> None:
        self._emit({"ev": "ack", "cmd_id": cmd["id"], "cmd": cmd["cmd"], **extra})

    def _in_fault(self) -> bool:
        return int(self.si[K.I_MODE]) == K.M_FAULT

    def _refuse_motion(self, cmd: Any) -> bool:
        """Answer a motion command the engine cannot take now; True if refused."""
        if self._in_fault():
            self._error(cmd, "engine in fault: send 'reset' first")
        elif self._disabled:
            self._error(cmd, "the actuator is disabled: send 'enable' first")
        else:
            return False
        return True

    def _check_law(self, method: str | None) -> str | None:
        """Build the law now (a law that cannot be built is refused before it is queued)."""
        try:
            self.laws.get(method or self.method)
        except Exception as exc:
            return f"method {method or self.method}: {exc}"
        return None

    def _refuse_method(self, cmd: Any, method: str | None) -> bool:
        """Refuse (True) an unknown method or a law that cannot be built."""
        if method is not None and not self.laws.known(method):
            self._error(cmd, self.laws.unknown_message(method))
            return True
        if why := self._check_law(method):
            self._error(cmd, why)
            return True
        return False

    def _queue_job(self, job: MoveJob | TrainingJob | PulseListJob) -> None:
        self._queue.append(job)
        if self._job is None:
            self._start_next_job()

    # ---- motion ---------------------------------------------------------------------------
    def _cmd_motion(self, cmd: api.MotionCommand) -> None:
        if self._refuse_motion(cmd) or self._refuse_method(cmd, cmd["method"]):
            return
        relative = cmd["cmd"] == "jog"
        if not relative:
            for r in cmd["references"]:
                if isinstance(checked := self._check_ref(r), str):
                    self._error(cmd, checked)
                    return
        method = cmd["method"] or self.method
        job = MoveJob(cmd["id"], list(cmd["references"]), cmd["tolerance"], method, relative)
        job.max_pulse_us = cmd["max_pulse_us"]
        self._queue_job(job)

    def _cmd_train(self, cmd: api.TrainCommand) -> None:
        if self._refuse_motion(cmd):
            return
        method = cmd["method"] or AIC
        if self._refuse_method(cmd, method):
            return
        if (why := self._outside_limits()) is not None:
            self._error(cmd, why)
            return
        self._queue_job(TrainingJob(cmd["id"], method))

    def _cmd_pulses(self, cmd: api.PulsesCommand) -> None:
        if self._refuse_motion(cmd):
            return
        if (why := self._outside_limits()) is not None:
            self._error(cmd, why)
            return
        if any(abs(p) > self.ecfg.max_pulse_us for p in cmd["pulses_us"]):
            self._error(cmd, f"a pulse exceeds max_pulse_us = {self.ecfg.max_pulse_us}")
            return
        job = PulseListJob(cmd["id"], self.method, pulses_us=list(cmd["pulses_us"]))
        job.place_edges = cmd["edge_phase"]
        self._queue_job(job)

    def _cmd_stop(self, cmd: api.PlainCommand) -> None:
        self._zero_now()
        self._abort("stopped")
        self._ack(cmd)
        self._emit({"ev": "state", "state": self.mode_name()})

    def _cmd_shutdown(self, cmd: api.PlainCommand) -> None:
        self._zero_now()
        self._abort("shutdown")
        self.exit_reason = "shutdown"
        self._stop_loop = True
        self._ack(cmd)

    # ---- the actuator -----------------------------------------------------------------
    def _cmd_reset(self, cmd: api.PlainCommand) -> None:
        """Leave FAULT: the driver's own way out first (``driver.reset()``: FAULT →
        INACTIVE → configure; nothing to do when it is INACTIVE), then activate, re-seed
        the position from a fresh reading, IDLE. A driver that does not come back leaves
        the engine in FAULT, unchanged, with an error naming the driver's. Outside FAULT
        it only drops the hold."""
        si = self.si
        if not self._in_fault():
            self._drop_hold()
            self._ack(cmd, was_fault=False)
            return
        try:
            self.driver.reset()
            if not self._disabled:
                self.driver.activate()
            y_old = self._reseed_position()
        except DriverError as exc:
            with contextlib.suppress(DriverError):
                self.driver.deactivate()
            self._error(cmd, f"reset: the driver did not come back ({exc}); still in fault")
            return
        si[K.I_FAULT] = K.F_NONE
        si[K.I_HB_T] = si[K.I_T_SAMPLE]
        if self._disabled:
            si[K.I_MODE] = K.M_DISABLED
        else:
            K.enter_idle(si, int(si[K.I_T_SAMPLE]), False)
        self._ack(cmd, was_fault=True, position_counts=int(si[K.I_Y]), was_counts=y_old)
        self._emit({"ev": "state", "state": self.mode_name()})
        self._publish_info()

    def _reseed_position(self) -> int:
        """Take the position from a fresh driver reading (a re-configured device may have
        restarted its counters): no encoder-jump check against the old one. Returns the
        old position [counts]."""
        si, sf = self.si, self.sf
        rd = self.driver.read()
        y_old = int(si[K.I_Y])
        y = int(rd[0]) + int(si[K.I_POS_OFFSET])
        for cell in (K.I_Y, K.I_Y_PREV, K.I_HOLD_Y, K.I_SETTLE_Y):
            si[cell] = y
        si[K.I_YM] = int(rd[1])
        sf[K.F_CUR] = float(rd[2])
        if self._plant is not None:  # the compiled loop unwraps the plant's raw counters
            _adv, read, pstate, pparams = self._plant
            read(pstate, pparams, self._rbuf)
            si[K.I_RAW_L] = int(self._rbuf[0])
            si[K.I_RAW_M] = int(self._rbuf[1])
        si[K.I_FIRST] = 1  # the next sample is a first one: no jump check
        return y_old

    def _cmd_disable(self, cmd: api.PlainCommand) -> None:
        si = self.si
        if not self._disabled:
            self._zero_now()
            self._abort("disabled")
            self._disabled = True
            with contextlib.suppress(DriverError):
                self.driver.deactivate()
            if int(si[K.I_MODE]) != K.M_FAULT:
                si[K.I_MODE] = K.M_DISABLED
        self._ack(cmd, enabled=False)
        self._emit({"ev": "state", "state": self.mode_name()})
        self._publish_info()

    def _cmd_enable(self, cmd: api.PlainCommand) -> None:
        si = self.si
        if self._disabled:
            if self._in_fault():
                self._error(cmd, "engine in fault: send 'reset' first, then 'enable'")
                return
            self.driver.activate()
            self._disabled = False
            si[K.I_HB_T] = si[K.I_T_SAMPLE]
            K.enter_idle(si, int(si[K.I_T_SAMPLE]), False)
        self._ack(cmd, enabled=True)
        self._emit({"ev": "state", "state": self.mode_name()})
        self._publish_info()

    def _cmd_position(self, cmd: api.PositionCommand) -> None:
        """``position``: the load count becomes this now; ``offset``: set the offset itself
        (restoring a persisted one). Idle only; shifts every held position with it, so the
        encoder-jump and runaway checks see no jump."""
        si = self.si
        if self._job is not None or self._queue:
            self._error(cmd, "busy: position.set is refused while a motion runs")
            return
        if self._in_fault():
            self._error(cmd, "engine in fault: send 'reset' first")
            return
        old = int(si[K.I_POS_OFFSET])
        raw = int(si[K.I_Y]) - old
        off, pos = cmd["offset"], cmd["position"]
        new = off if off is not None else int(pos or 0) - raw
        if abs(new) >= COUNT_LIMIT:
            self._error(cmd, f"offset {new} counts is out of range (|offset| < 2**53)")
            return
        delta = new - old
        for cell in (K.I_POS_OFFSET, K.I_Y, K.I_Y_PREV, K.I_HOLD_Y, K.I_SETTLE_Y):
            si[cell] += delta
        self._ack(cmd, offset_counts=new, position_counts=int(si[K.I_Y]))
        self._publish_info()

    # ---- laws -----------------------------------------------------------------------------
    def _cmd_method(self, cmd: api.MethodCommand) -> None:
        method = cmd["method"]
        if not self.laws.known(method):
            self._error(cmd, self.laws.unknown_message(method))
            return
        if self._job is not None or self._queue:
            self._error(cmd, "busy: method.set is refused while a move runs")
            return
        self.laws.get(method)
        if method != self.method:
            self._zero_now()  # the hold belongs to the law that set it
        self.method = method
        self._use_law(method)
        self._ack(cmd)
        self._publish_map(force=True)
        self._publish_info()

    def _cmd_map_set(self, cmd: api.MapSetCommand) -> None:
        """AIC's alias of law.set_state: the map itself (None: cold start)."""
        if self._job is not None:
            self._error(cmd, "busy: map.set is refused while a move runs")
            return
        self.laws.set_aic_map(cmd["map"], self.method)
        self._ack(cmd)
        self._publish_map(force=True)

    def _cmd_law_state(self, cmd: api.LawStateCommand) -> None:
        """Give a StatefulLaw a state it published (or None: cold start)."""
        method = cmd["method"]
        if self._job is not None:
            self._error(cmd, "busy: law.set_state is refused while a move runs")
            return
        if self._refuse_method(cmd, method):
            return
        law = self.laws.get(method)
        if not isinstance(law, StatefulLaw):
            self._error(cmd, f"method {method} ({type(law).__name__}) keeps no state")
            return
        ours = law.state_fingerprint()
        if cmd["fingerprint"] != ours:
            self._error(
                cmd,
                f"state fingerprint {cmd['fingerprint']!r} does not match method {method}'s "
                f"{ours!r}: the state belongs to another law or shape",
            )
            return
        try:
            law.load_state(cmd["state"])
        except ValueError as exc:
            self._error(cmd, f"state refused by {method}: {exc}")
            return
        if method == self._hold_method:  # the effort belonged to the state just replaced
            self._drop_hold()
        self._ack(cmd)
        if self.laws.built("aic") is law:  # AIC's map channel and ``map`` event follow it
            self._publish_map(force=True)
        else:
            self._publish_law_state(method)


HANDLERS: dict[str, Callable[[Commands, Any], None]] = {
    "move": Commands._cmd_motion,
    "run": Commands._cmd_motion,
    "jog": Commands._cmd_motion,
    "map.train": Commands._cmd_train,
    "law.train": Commands._cmd_train,
    "pulses": Commands._cmd_pulses,
    "stop": Commands._cmd_stop,
    "shutdown": Commands._cmd_shutdown,
    "reset": Commands._cmd_reset,
    "enable": Commands._cmd_enable,
    "disable": Commands._cmd_disable,
    "position.set": Commands._cmd_position,
    "method.set": Commands._cmd_method,
    "map.set": Commands._cmd_map_set,
    "law.set_state": Commands._cmd_law_state,
}
assert set(HANDLERS) == set(api.COMMANDS)

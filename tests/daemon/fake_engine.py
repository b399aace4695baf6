"""An in-process EngineLink test double that follows aicd.engine.api's contract.

For protocol/server/supervisor unit tests only; the end-to-end tests use the real engine
and SimDriver. Moves are simulated step by step: each ``poll_events`` advances the active
command by one pulse (``pulses_per_move`` pulses, then ``done``), so a test can watch a
motion in progress, stop it, or inject a fault. The output effort it would write is kept
in ``effort`` (0.0 whenever it is not "pulsing") so safety tests can assert on it;
``hold_pulse`` keeps a pulse on until something zeroes it.
"""

from __future__ import annotations

import mmap
import threading
import time
from collections import deque
from typing import Any

import numpy as np

from aicd.control.aicmap import AICMap
from aicd.control.config import ControllerConfig
from aicd.daemon.lawdoc import aic_key
from aicd.engine.api import SAMPLE_COLUMNS, Command, Event


def default_map() -> dict[str, Any]:
    """The training table of the SPEC (lighter brake) as an AICMap dict."""
    d = [-1e5, -1e4, -1e3, -100.0, -10.0, -1.0, 0.0, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5]
    p = [
        -1008164.0,
        -106651.0,
        -12109.0,
        -1797.0,
        -361.0,
        -100.0,
        0.0,
        100.0,
        280.0,
        1639.0,
        12103.0,
        109140.0,
        1032332.0,
    ]
    return AICMap(d, p).to_dict()


class FakeEngineLink:
    def __init__(self, pulses_per_move: int = 2, fail_start: str | None = None) -> None:
        self.pulses_per_move = pulses_per_move
        self.fail_start = fail_start
        self.posted: list[Command] = []
        self.events: deque[Event] = deque()
        self.queue: deque[tuple[int, int, int]] = deque()  # (cmd_id, reference, tol)
        self.active: list[Any] | None = None  # [cmd_id, ref, tol, pulses_done]
        self.method = "aic"
        self.map: dict[str, Any] | None = None
        self.position = 0
        self.effort = 0.0
        self.started = False
        self.stopped = False
        self.frozen = False  # engine heartbeat stops advancing
        self.fault: str | None = None
        self.trainings = 0
        self.train_hook: Any = None  # replaces the training's outcome in a test
        self.miss = False  # moves end one count short (not met at tol 0)
        #: set: the active move's first pulse stays on (effort +-1) until stop, disable,
        #: a fault or a dead engine, so a safety test can see the output go to zero
        self.hold_pulse = False
        #: set: the active move makes no progress (no pulse, no done) until cleared, so a
        #: test can act while a motion is certainly in progress, however slow the host
        self.paused = False
        #: AIC's law fingerprint (that of the default config's grid): every ``map``
        #: event is followed by a ``law_state`` event of AIC, as the engine does
        self.law_fingerprint: str = aic_key(
            {"controller.aic.d_grid": ControllerConfig().aic.d_grid}
        ).fingerprint
        #: the stateful laws this engine knows besides AIC, method -> fingerprint; each
        #: keeps ``{"pulses": n}`` (pulses it decided), published after every pulse
        self.stateful_laws: dict[str, str] = {}
        self.law_states: dict[str, dict[str, Any] | None] = {}
        self._move_method: dict[int, str] = {}  # cmd_id -> the method it runs
        self._hb_mem = mmap.mmap(-1, mmap.PAGESIZE)  # shared: the helper process beats
        self._hb_cells = np.frombuffer(self._hb_mem, dtype=np.int64, count=1)
        self._hb = 0
        self.samples_per_poll = 50
        self.steps_per_poll = 1
        self.lock = threading.Lock()
        self.ring_limit = 10_000
        self.exit_code: int | None = None  # set: the engine "process" ended with it
        self.refuse_moves: str | None = None  # set: every move is refused with this
        self.enabled = True
        self.offset = 0

    # --- EngineLink ---------------------------------------------------------------------

    def start(self, timeout_s: float = 10.0) -> None:
        if self.fail_start:
            raise RuntimeError(self.fail_start)
        self.started = True
        self.events.append({"ev": "state", "state": "idle"})

    def post(self, command: Command) -> None:
        with self.lock:
            if len(self.posted) > self.ring_limit:
                raise OverflowError("command ring full")
            self.posted.append(dict(command))
            cmd, cid = command["cmd"], command["id"]
            if cmd in ("move", "run", "jog") and self.refuse_moves is not None:
                self.events.append({"ev": "error", "cmd_id": cid, "message": self.refuse_moves})
            elif cmd == "move":
                self._move_method[cid] = command.get("method") or self.method
                self.queue.append((cid, command["reference"], command["tolerance"]))
            elif cmd == "jog":
                self.queue.append((cid, self.position + command["counts"], command["tolerance"]))
            elif cmd == "run":
                for r in command["references"]:
                    self.queue.append((cid, r, command["tolerance"]))
            elif cmd == "stop":
                self.effort = 0.0
                if self.active is not None:
                    self._done(self.active[0], self.active[1], False, "stopped")
                for cid2, r, _ in self.queue:
                    self._done(cid2, r, False, "stopped")
                self.queue.clear()
                self.active = None
                self._ack(cid, cmd)
            elif cmd == "reset":
                self.fault = None
                self._ack(cid, cmd)
            elif cmd in ("enable", "disable"):
                self.enabled = cmd == "enable"
                if not self.enabled:
                    self.effort = 0.0
                    if self.active is not None:
                        self._done(self.active[0], self.active[1], False, "disabled")
                        self.active = None
                    for cid2, r, _ in self.queue:
                        self._done(cid2, r, False, "disabled")
                    self.queue.clear()
                self.events.append(
                    {"ev": "ack", "cmd_id": cid, "cmd": cmd, "enabled": self.enabled}
                )
            elif cmd == "position.set":
                off = command.get("offset")
                new = off if off is not None else self.offset + command["position"] - self.position
                self.position += new - self.offset
                self.offset = new
                self.events.append(
                    {
                        "ev": "ack", "cmd_id": cid, "cmd": cmd, "offset_counts": new,
                        "position_counts": self.position,
                    }
                )  # fmt: skip
            elif cmd == "method.set":
                self.method = command["method"]
                self._ack(cid, cmd)
            elif cmd == "map.set":
                m = command["map"]
                if m is not None and not isinstance(m.get("d_counts"), list):
                    self.events.append({"ev": "error", "cmd_id": cid, "message": "bad map"})
                else:
                    self.map = None if m is None else dict(m)
                    self._ack(cid, cmd)
                    self.publish_map()
            elif cmd == "law.set_state":
                self._set_law_state(command)
            elif cmd in ("map.train", "law.train") and self.train_hook is not None:
                self.trainings += 1
                self.train_hook(command)
            elif cmd in ("map.train", "law.train"):
                self.trainings += 1
                self.map = default_map()
                self.publish_map()
                self.events.append(
                    {
                        "ev": "done",
                        "cmd_id": cid,
                        "met": True,
                        "reason": "trained",
                        "pulses": 10,
                        "training": {"pulses_us": [], "displacements": []},
                    }
                )
            elif cmd == "shutdown":
                self.stop()

    def publish_map(self) -> None:
        self.events.append({"ev": "map", "map": None if self.map is None else dict(self.map)})
        state = None if self.map is None else {"law": "aic", "version": 1, "map": self.map}
        self.events.append(
            {"ev": "law_state", "method": "aic", "fingerprint": self.law_fingerprint,
             "state": state}
        )  # fmt: skip

    def _law_state_event(self, method: str) -> None:
        self.events.append(
            {"ev": "law_state", "method": method, "fingerprint": self.stateful_laws[method],
             "state": self.law_states.get(method)}
        )  # fmt: skip

    def _set_law_state(self, command: Command) -> None:
        """law.set_state as the engine answers it: an unknown or stateless law, or
        another fingerprint, is an error event; else ack and the law's law_state event."""
        cid, method, state = command["id"], command["method"], command["state"]
        own = self.law_fingerprint if method == "aic" else self.stateful_laws.get(method)
        if own is None:
            self.events.append({"ev": "error", "cmd_id": cid, "message": f"{method}: no state"})
        elif command["fingerprint"] != own:
            self.events.append({"ev": "error", "cmd_id": cid, "message": "fingerprint"})
        elif method == "aic":
            self.map = None if state is None else dict(state["map"])
            self._ack(cid, "law.set_state")
            self.publish_map()
        else:
            self.law_states[method] = None if state is None else dict(state)
            self._ack(cid, "law.set_state")
            self._law_state_event(method)

    def _ack(self, cid: int, cmd: str) -> None:
        self.events.append({"ev": "ack", "cmd_id": cid, "cmd": cmd})

    def _done(self, cid: int, ref: int, met: bool, reason: str) -> None:
        self.events.append(
            {
                "ev": "done",
                "cmd_id": cid,
                "met": met,
                "reference": ref,
                "y": self.position,
                "pulses": 0,
                "settling_s": None,
                "reason": reason,
                "last": True,
            }
        )

    def poll_events(self, max_events: int = 1000) -> list[Event]:
        with self.lock:
            if not self.stopped:
                for _ in range(self.steps_per_poll):
                    self._step()
            out = []
            while self.events and len(out) < max_events:
                out.append(self.events.popleft())
            return out

    def _step(self) -> None:
        if self.active is None and self.queue:
            cid, r, tol = self.queue.popleft()
            self.active = [cid, r, tol, 0]
            self.events.append({"ev": "state", "state": "moving"})
        if self.active is None or self.paused:
            return
        cid, r, tol, n = self.active
        e_i = r - self.position
        self.effort = 1.0 if e_i > 0 else -1.0
        if self.hold_pulse:
            return
        last = n + 1 >= self.pulses_per_move
        self.position += e_i // 2 if not last else e_i - (1 if self.miss and e_i else 0)
        self.events.append(
            {
                "ev": "pulse",
                "cmd_id": cid,
                "r": r,
                "y_i": r - e_i,
                "e_i": e_i,
                "p_us": 100.0,
                "delta": e_i,
                "e_f": r - self.position,
                "t_f_s": 0.02,
                "late": False,
            }
        )
        self.effort = 0.0
        self.active[3] = n + 1
        method = self._move_method.get(cid, self.method)
        if method in self.stateful_laws:
            learned = self.law_states.get(method) or {"pulses": 0}
            self.law_states[method] = {"pulses": int(learned["pulses"]) + 1}
            self._law_state_event(method)
        if n + 1 >= self.pulses_per_move:
            self.events.append(
                {
                    "ev": "done",
                    "cmd_id": cid,
                    "met": abs(r - self.position) <= tol,
                    "reference": r,
                    "y": self.position,
                    "pulses": n + 1,
                    "settling_s": 0.05,
                    "reason": "met" if abs(r - self.position) <= tol else "n_max",
                    "last": not self.queue or self.queue[0][0] != cid,
                }
            )
            self.active = None
            if not self.queue:
                self.events.append({"ev": "state", "state": "idle"})

    def read_samples(self, max_samples: int = 100_000) -> np.ndarray:
        n = 0 if self.stopped else self.samples_per_poll
        arr = np.zeros((n, len(SAMPLE_COLUMNS)))
        arr[:, 0] = time.monotonic()
        arr[:, 1] = self.position
        return arr

    def heartbeat(self) -> None:
        self._hb_cells[0] += 1

    @property
    def heartbeats(self) -> int:
        return int(self._hb_cells[0])

    def engine_heartbeat(self) -> int:
        if not self.frozen and not self.stopped:
            self._hb += 1
        return self._hb

    def current_map(self) -> dict[str, Any] | None:
        return self.map if self.method == "aic" else None

    def status(self) -> dict[str, Any]:
        return {
            "state": "moving" if self.active else ("stopped" if self.stopped else "idle"),
            "method": self.method,
            "position_counts": self.position,
            "overruns": 0,
            "late_fraction": 0.0,
            "current_a": float("nan"),
        }

    def stop(self, timeout_s: float = 5.0) -> None:
        if self.exit_code is None:  # a dead engine zeroes nothing
            self.effort = 0.0
        self.stopped = True

    def exit_status(self) -> int | None:
        return self.exit_code

    # --- test hooks ---------------------------------------------------------------------

    def die(self, code: int = -9) -> None:
        """The engine process is gone (kill -9): the output stays where it was."""
        with self.lock:
            self.exit_code = code
            self.frozen = True

    def inject_fault(self, reason: str = "runaway", detail: str = "test") -> None:
        with self.lock:
            self.effort = 0.0
            self.active = None
            self.queue.clear()
            self.fault = reason
            self.events.append({"ev": "fault", "reason": reason, "detail": detail})

"""The contract between the supervisor (daemon) and the engine (real-time core).

The supervisor never touches the driver. It talks to the engine only through an
:class:`EngineLink`: commands go in (a ring in shared memory), events come out (another
ring), samples stream out (a third ring), and the current map and a status block are
readable at any time. In real time the engine is its own process; in virtual time
(tests, the study) the same engine runs in-process against the simulated plant.

Commands are plain JSON-able dicts, validated by the supervisor *before* they are
posted (the engine re-checks ranges and answers ``error`` events, never crashes):

=============  ================================================================
``cmd``        other keys
=============  ================================================================
move           id, reference (counts, int), tolerance (counts, >= 0), method (str|None),
               max_pulse_us (a cap below engine.max_pulse_us; 0/absent = none)
run            id, references (list of int counts), tolerance, method, max_pulse_us
jog            id, counts (nonzero int: the target is y + counts at the job's start),
               tolerance, method, max_pulse_us
pulses         id, pulses_us (list of signed µs), edge_phase (bool, default true: place
               ends by the phase map; false: start at once)  -- open loop, one settle each
stop           id                      -- zero output now, abort the queue
method.set     id, method              -- refused while a move runs
map.set        id, map (AICMap dict | None)   -- import / reset (None = cold start)
map.train      id, method (default aic)  -- run the open-loop training pulses
reset          id                      -- leave FAULT: re-activate the driver, idle
               (ack has was_fault: false when there was none)
disable        id                      -- zero, abort, driver INACTIVE; motion refused
enable         id                      -- driver ACTIVE again (not in FAULT), idle
position.set   id, position | offset (counts, int) -- idle only: reported position =
               driver count + offset (ack: offset_counts, position_counts)
shutdown       id                      -- zero output, deactivate, exit
=============  ================================================================

Events are dicts with ``ev`` one of (every event also has ``t``: engine time in s):

* ``pulse``: cmd_id, r, y_i, e_i, p_us, delta, e_f, t_f_s, late (the source's per-pulse
  record ``[r, y_i, e_i, p, δ, e_f, t_f]`` plus whether the pulse end came late), and
  y_f, t_s, edge_error_us, start_delay_us (real time: samples the start waited so that
  the end misses the host's interference, see ``edge_phase.py``), settle_timeout,
  clamped, training, open_loop, method.
  A pulse that came late or did not settle is reported but not learned from.
* ``done``: cmd_id, met (bool), reference, tolerance, y, pulses, settling_s, reason
  (met, n_max, pid_cap, stopped, fault, shutdown, trained, applied, controller error:
  ...), method, index (position in a ``run``), last (the last reference of the command).
  One ``done`` per reference; ``map.train`` also carries ``training`` (pulses, d).
* ``fault``: reason (encoder_jump, watchdog, soft_limit, runaway, max_pulse, driver,
  exception, start), detail, y -- the engine has zeroed the output and deactivated
* ``error``: cmd_id, message -- a command was refused; nothing changed
* ``ack``: cmd_id, cmd -- stop, method.set, map.set, reset, enable, disable,
  position.set, shutdown took effect

A motion command is refused (``error``) before it is queued when its law cannot be built
(e.g. ``fixed`` with no ``controller.fixed.b`` and no AIC map to derive it from), when the
actuator is disabled, in a fault, or (training, pulses) outside the soft limits.
* ``map``: map (AICMap dict) -- after an update (throttled by the engine)
* ``state``: state -- engine state changes (idle, moving, training, pulsing, fault,
  stopped (with reason))

Implementations (:mod:`aicd.engine.link`): ``ProcessEngineLink(loaded_config)`` -- the
real-time engine process (what the daemon uses); ``LocalEngineLink(config)`` -- the same
engine in-process in virtual time, with ``run(seconds=None, until_idle=True)`` and
``move(reference, tolerance, method) -> done event`` for tests and the study.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

Command = dict[str, Any]
#: engine process exit codes after which the engine had zeroed the output itself:
#: 0 (shutdown, signal), 3 (driver fault: zero_and_close ran)
CLEAN_EXITS = (0, 3)
Event = dict[str, Any]

#: columns of the sample stream (10 kS/s): time_s, load_counts, motor_counts,
#: current_a, command_effort, engine_state_code
SAMPLE_COLUMNS = ("t_s", "load_counts", "motor_counts", "current_a", "effort", "state")


class EngineLink(Protocol):
    def start(self, timeout_s: float = 10.0) -> None:
        """Start the engine; return once the driver is ACTIVE and a first good cycle ran.

        Raises RuntimeError with the engine's reason if it failed to come up.
        """
        ...

    def post(self, command: Command) -> None:
        """Queue a command. Never blocks; raises OverflowError if the command ring is full."""
        ...

    def poll_events(self, max_events: int = 1000) -> list[Event]:
        """Events produced since the last call (non-blocking)."""
        ...

    def read_samples(self, max_samples: int = 100_000) -> np.ndarray:
        """Samples since the last call, shape (n, len(SAMPLE_COLUMNS)), float64."""
        ...

    def heartbeat(self) -> None:
        """The supervisor is alive (the engine faults and zeroes if this stops)."""
        ...

    def engine_heartbeat(self) -> int:
        """The engine's own cycle counter; advancing means the loop is running."""
        ...

    def current_map(self) -> dict[str, Any] | None:
        """The AIC map the engine is using now (a dict), or None if not AIC."""
        ...

    def status(self) -> dict[str, Any]:
        """Engine status: state, method, position, overruns, late fraction, sched, drops..."""
        ...

    def exit_status(self) -> int | None:
        """None while the engine runs (always, in-process); once its process has ended,
        its exit code (negative: killed by that signal). Only 0 and 3 mean the engine
        zeroed the output itself (CLEAN_EXITS)."""
        ...

    def stop(self, timeout_s: float = 5.0) -> None:
        """Zero the output, deactivate and end the engine. Idempotent."""
        ...

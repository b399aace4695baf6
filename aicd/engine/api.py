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
move           id, reference (counts, int), tolerance (counts, >= 0), method (str|None)
run            id, references (list of int counts), tolerance, method (str|None)
stop           id                      -- zero output now, abort the queue
method.set     id, method
map.set        id, map (AICMap dict)   -- import / reset
map.train      id                      -- run the open-loop training pulses
shutdown       id                      -- zero output, deactivate, exit
=============  ================================================================

Events are dicts with ``ev`` one of:

* ``pulse``: cmd_id, r, y_i, e_i, p_us, delta, e_f, t_f_s, late (the source's per-pulse
  record ``[r, y_i, e_i, p, δ, e_f, t_f]`` plus whether the pulse end came late)
* ``done``: cmd_id, met (bool), reference, y, pulses, settling_s, reason
* ``fault``: reason, detail -- the engine has zeroed the output and deactivated
* ``error``: cmd_id, message -- a command was refused; nothing changed
* ``map``: map (AICMap dict) -- after an update (throttled by the engine)
* ``state``: state -- engine state changes (starting, idle, moving, fault, stopped)
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

Command = dict[str, Any]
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

    def stop(self, timeout_s: float = 5.0) -> None:
        """Zero the output, deactivate and end the engine. Idempotent."""
        ...

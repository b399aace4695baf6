"""The pump: the one asyncio task that talks to the engine link after start-up.

Every ``poll_interval_ms``:

1. tell the heartbeat helper the loop is alive (:mod:`aicd.daemon.heartbeat`), and once
   a second restart the helper if it died;
2. ``poll_events()`` -> :func:`aicd.daemon.events.route_event`, each;
3. ``read_samples()``: drained always (the engine's ring never fills), to the sample
   stream's subscribers, and to the recorder while recording;
4. the engine is alive: its process has not ended (``exit_status()`` is None) and its
   cycle counter ``engine_heartbeat()`` advanced within ``engine_stall_s``; else the
   engine is lost (:meth:`Supervisor.engine_lost_because`: fail everything, exit 1). An
   advancing counter is offered to the systemd watchdog gate (``WATCHDOG=1`` only then);
5. a dirty law state is saved in a worker thread, at most every ``map_save_interval_s``;
6. sd_notify ``STATUS=`` and the ``status`` subscribers' periodic events;
7. the motion queue's stale progress notes.

An exception in 2-4 is counted (``pump_errors``) and logged (the first 10, then every
1000th); the pump goes on.
"""

from __future__ import annotations

import asyncio
import time
from typing import TYPE_CHECKING

import structlog

from aicd.daemon import rpc
from aicd.daemon.events import route_event

if TYPE_CHECKING:
    from aicd.daemon.supervisor import Supervisor

log = structlog.get_logger("aicd.supervisor")


class Pump:
    def __init__(self, sup: Supervisor) -> None:
        self.sup = sup
        self.errors = 0
        self._hb_last_value: int | None = None
        self._hb_last_change_s = time.monotonic()
        self._last_beat_check_s = 0.0

    async def run(self) -> None:
        sup = self.sup
        link = sup.engine()
        while True:
            now = time.monotonic()
            try:
                if sup.beat is not None:
                    sup.beat.loop_alive(now)
                    if now - self._last_beat_check_s >= 1.0:
                        self._last_beat_check_s = now
                        if sup.beat.restart_if_dead():
                            log.error("heartbeat helper died; restarted it")
                for ev in link.poll_events():
                    route_event(sup, ev)
                samples = link.read_samples()
                sup.sample_stream.push(samples, sup.server.clients.values(), now)
                if sup.recorder.active and len(samples):
                    sup.recorder.add_samples(samples)
                self.check_engine_alive(link.engine_heartbeat(), now, link.exit_status())
            except Exception as exc:
                self.errors += 1
                if self.errors <= 10 or self.errors % 1000 == 0:
                    log.exception("pump error", error=str(exc), count=self.errors)
            if sup.law_state.save_due(now, sup.dcfg.map_save_interval_s):
                sup.background(sup.law_state.save_async())
            for state in sup.law_states.save_due(now, sup.dcfg.map_save_interval_s):
                sup.background(state.save_async())
            self.status_notifications(now)
            sup.queue.note_stale()
            await asyncio.sleep(sup.dcfg.poll_interval_ms / 1000)

    def check_engine_alive(self, counter: int, now: float, exit_status: int | None) -> None:
        sup = self.sup
        if exit_status is not None and sup.state == "ready":
            log.error("engine process ended", exit_status=exit_status)
            sup.engine_lost_because(f"the engine process ended (exit status {exit_status})")
            return
        if counter != self._hb_last_value:
            self._hb_last_value = counter
            self._hb_last_change_s = now
        elif now - self._hb_last_change_s > sup.dcfg.engine_stall_s and sup.state == "ready":
            log.error(
                "engine heartbeat stopped", counter=counter, stalled_s=now - self._hb_last_change_s
            )
            sup.engine_lost_because("the engine stopped running (heartbeat stopped)")
            return
        if sup.watchdog is not None and sup.state == "ready" and sup.watchdog.offer(counter, now):
            sup.notifier.watchdog()

    def status_notifications(self, now: float) -> None:
        sup = self.sup
        if sup.state == "ready":
            sup.set_status(sup.view.line())
        for client in list(sup.server.clients.values()):
            if (
                "status" in client.subscriptions
                and client.status_interval_s > 0
                and now - client.last_status_s >= client.status_interval_s
            ):
                client.last_status_s = now
                client.send(
                    rpc.notification_message("event", {"kind": "status", **sup.view.brief()})
                )

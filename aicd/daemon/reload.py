"""SIGHUP: re-read the config file; apply what is safe now, report what needs a restart.

* A file that does not load (aicd.configfile: ``FILE:LINE: key: message``) changes
  nothing: ``reload.ok`` is false and the message is kept in ``status``.
* The ``driver``, ``engine`` and ``controller`` sections, and the daemon keys not in
  :data:`RELOADABLE_DAEMON_KEYS`, need a restart: they are listed in
  ``reload.restart_needed`` (and as a warning), and the running values stay.
* The reloadable daemon keys take effect at once (:func:`apply_daemon_config`).

Command-line overrides (``--socket``, ``--state-dir``) win over the file, before and
after a reload.
"""

from __future__ import annotations

import asyncio
import time
from typing import TYPE_CHECKING, Any

import structlog

from aicd.config import load_config
from aicd.configfile import ConfigError
from aicd.daemon.config import DaemonConfig
from aicd.daemon.server import AccessPolicy

if TYPE_CHECKING:
    from aicd.daemon.supervisor import Supervisor

log = structlog.get_logger("aicd.supervisor")

#: daemon keys a SIGHUP can change while running; the others need a restart
RELOADABLE_DAEMON_KEYS = frozenset(
    {
        "allowed_uids",
        "allowed_groups",
        "observer_uids",
        "observer_groups",
        "client_idle_timeout_s",
        "map_backup_interval_s",
        "map_save_interval_s",
        "map_backups",
        "on_bad_map",
        "train_on_cold_start",
        "record_queue_chunks",
        "max_clients",
        "client_queue_max",
        "max_inflight_per_client",
        "max_references",
        "reference_limit_counts",
        "max_tolerance_counts",
        "poll_interval_ms",
        "engine_start_timeout_s",
        "engine_stall_s",
        "jog_max_pulse_us",
        "log_format",
        "log_level",
    }
)


async def reload(sup: Supervisor) -> None:
    sup.notifier.reloading()
    sup.reload_info["count"] += 1
    path = sup.config_path or sup.loaded.source
    try:
        new = await asyncio.to_thread(load_config, path)
    except ConfigError as exc:
        sup.reload_info.update(ok=False, message=str(exc), at=time.time())
        log.error("reload failed; the running config stays", problems=exc.problems)
        sup.notifier.ready(sup.view.line())
        return
    restart: list[str] = []
    for section in ("driver", "engine", "controller"):
        if getattr(new.config, section) != getattr(sup.loaded.config, section):
            restart.append(section)
    newd = new.config.daemon.model_copy(update=sup.overrides)
    update: dict[str, Any] = {}
    for key in DaemonConfig.model_fields:
        if getattr(newd, key) != getattr(sup.dcfg, key):
            if key in RELOADABLE_DAEMON_KEYS:
                update[key] = getattr(newd, key)
            else:
                restart.append(f"daemon.{key}")
    sup.dcfg = sup.dcfg.model_copy(update=update)
    apply_daemon_config(sup)
    sup.reload_info.update(
        ok=True,
        applied=sorted(update),
        restart_needed=restart,
        at=time.time(),
        message="reloaded" + (f"; needs a restart for {', '.join(restart)}" if restart else ""),
    )
    log.info("reloaded", applied=sorted(update), restart_needed=restart)
    sup.notifier.ready(sup.view.line())


def apply_daemon_config(sup: Supervisor) -> None:
    d = sup.dcfg
    sup.store.backups = d.map_backups
    sup.recorder.queue_chunks = d.record_queue_chunks
    sup.server.policy = AccessPolicy.from_config(d)
    sup.server.idle_timeout_s = d.client_idle_timeout_s
    sup.store.backup_interval_s = d.map_backup_interval_s
    sup.server.queue_max = d.client_queue_max
    sup.server.max_clients = d.max_clients
    sup.server.max_inflight = d.max_inflight_per_client
    if sup.on_log_config is not None:
        sup.on_log_config(d)

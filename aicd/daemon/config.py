"""Daemon (supervisor) configuration: socket, access, state directory, persistence,
recording, logging and the limits that keep one client from hurting the others.

Every limit here is enforced by the supervisor, never by the engine: the engine only ever
sees commands that already passed these checks.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field

_OCTAL_STRING = re.compile(r"0[oO]?([0-7]{1,4})|0")


def parse_octal_mode(value: Any) -> Any:
    """A file mode written in octal: an int (YAML reads ``0660`` as octal already, and
    ``0o660`` in Python), or a string ``"0o660"``/``"0660"`` (leading 0 required; a
    string without it, such as ``"444"``, is refused as ambiguous). Range 0 .. 0o777."""
    if isinstance(value, bool | float):
        raise ValueError(f"expected an octal file mode such as 0660 or '0o660', got {value!r}")
    if isinstance(value, str):
        m = _OCTAL_STRING.fullmatch(value.strip())
        if m is None:
            raise ValueError(
                f"expected an octal file mode: a string needs the leading 0 and digits 0-7, "
                f"such as '0660' or '0o660' (got {value!r}; without the 0 it is ambiguous)"
            )
        value = int(m.group(1) or "0", 8)
    if isinstance(value, int) and not 0 <= value <= 0o777:
        raise ValueError(f"expected a file mode 0 .. 0o777, got 0o{value:o} ({value})")
    return value


OctalMode = Annotated[int, BeforeValidator(parse_octal_mode)]


class DaemonConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    # --- socket and access -------------------------------------------------------------
    socket_path: str = Field(
        "/run/aicd/aicd.sock", min_length=1, max_length=107, description="the Unix socket"
    )
    socket_mode: OctalMode = Field(
        0o660,
        ge=0,
        le=0o777,
        description="file mode of the socket, octal: 0660 (YAML int) or '0o660'/'0660'",
    )
    socket_group: str | None = Field(
        "aicd", description="group owning the socket; null = the daemon's own group"
    )
    allowed_uids: list[int] = Field(
        default_factory=list,
        description="peer uids allowed besides root and the daemon's own uid (SO_PEERCRED)",
    )
    allowed_groups: list[str | int] = Field(
        default_factory=list,
        description="groups (names or gids) whose members may connect; socket_group is "
        "always included",
    )
    observer_uids: list[int] = Field(
        default_factory=list,
        description="peer uids with the read-only observe role (status, watch, map.get, "
        "map.export); allowed_uids/groups win",
    )
    observer_groups: list[str | int] = Field(
        default_factory=list,
        description="groups (names or gids) whose members get the observe role",
    )
    client_idle_timeout_s: float = Field(
        300.0,
        ge=0,
        le=86_400,
        description="close a connection silent this long (no request, nothing sent, "
        "nothing running, no subscription); 0 = off",
    )
    device_lock_dir: str | None = Field(
        None,
        description="where per-device locks live; null = /run/lock/aicd if writable, "
        "else <temp dir>/aicd-locks",
    )

    # --- state and map persistence -----------------------------------------------------
    state_dir: str = Field(
        "/var/lib/aicd", min_length=1, description="map, backups, recordings, lock"
    )
    map_save_interval_s: float = Field(5.0, gt=0, le=3600, description="throttle of map saves")
    map_backups: int = Field(3, ge=0, le=100, description="rotated backups kept beside the map")
    map_backup_interval_s: float = Field(
        3600.0,
        ge=0,
        le=30 * 86_400,
        description="rotate the backups at most this often, across restarts (so a crash "
        "loop cannot overwrite the history); 0 = on every save",
    )
    on_bad_map: Literal["train", "refuse"] = Field(
        "train",
        description="a corrupt or mismatched AIC map file (map.json): set aside, then "
        "train from cold (train) or refuse the motions that run on AIC's map (aic; fixed "
        "with b null) until a map is imported or trained (refuse); another law's bad "
        "state file is set aside and that law starts cold (trained at start-up when it "
        "is the configured method and trainable)",
    )
    train_on_cold_start: bool = Field(
        True, description="no map on disk: run the training pulses at start-up"
    )

    # --- recording ---------------------------------------------------------------------
    record_dir: str | None = Field(
        None, description="where recordings go; null = <state_dir>/recordings"
    )
    record_queue_chunks: int = Field(
        2048, ge=1, le=100_000, description="sample blocks queued to the writer before drops"
    )

    # --- protocol limits ---------------------------------------------------------------
    max_line_bytes: int = Field(1 << 20, ge=1024, le=64 << 20, description="longest request")
    max_clients: int = Field(64, ge=1, le=4096, description="connections at once")
    client_queue_max: int = Field(
        1000, ge=10, le=1_000_000, description="messages queued to one client before it is dropped"
    )
    max_inflight_per_client: int = Field(
        16, ge=1, le=1024, description="requests one connection may have running"
    )
    max_references: int = Field(100_000, ge=1, le=10_000_000, description="longest run")
    reference_limit_counts: int = Field(
        8_000_000, ge=1, le=2**31 - 1, description="|reference| above this is refused"
    )
    max_tolerance_counts: int = Field(
        100_000, ge=0, le=2**31 - 1, description="largest tolerance accepted"
    )

    # --- timing ------------------------------------------------------------------------
    poll_interval_ms: float = Field(
        5.0, gt=0, le=100, description="engine events/samples are drained this often"
    )
    heartbeat_interval_ms: float = Field(
        20.0, gt=0, le=10_000, description="supervisor heartbeat to the engine"
    )
    avoid_engine_cpu: bool = Field(
        True, description="keep the supervisor off the CPU the engine is pinned to"
    )
    heartbeat_priority: int = Field(
        10, ge=0, le=99, description="SCHED_FIFO priority of the heartbeat helper; 0 = none"
    )
    loop_stall_s: float = Field(
        2.0, gt=0, le=60, description="event loop silent this long: stop the heartbeat"
    )
    engine_start_timeout_s: float = Field(
        15.0, gt=0, le=600, description="driver ACTIVE and a first good cycle within this"
    )
    engine_stall_s: float = Field(
        2.0, gt=0, le=600, description="engine heartbeat not advancing this long = engine dead"
    )

    # --- logging -----------------------------------------------------------------------
    log_format: Literal["auto", "json", "console"] = Field(
        "auto", description="auto: JSON lines unless stdout is a terminal"
    )
    log_level: Literal["debug", "info", "warning", "error"] = "info"

    # --- motion (aicd.daemon.motion) ------------------------------------------------------
    jog_max_pulse_us: float = Field(
        20_000.0, gt=0, le=2_000_000, description="aicctl jog: no pulse longer than this"
    )

"""Daemon (supervisor) configuration: socket, state directory, persistence, logging."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class DaemonConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    socket_path: str = "/run/aicd/aicd.sock"
    socket_mode: int = Field(0o660, ge=0, le=0o777)
    socket_group: str | None = "aicd"
    state_dir: str = "/var/lib/aicd"
    map_save_interval_s: float = Field(5.0, gt=0, le=3600)
    map_backups: int = Field(3, ge=0, le=100)
    on_bad_map: Literal["train", "refuse"] = "train"
    log_format: Literal["auto", "json", "console"] = "auto"

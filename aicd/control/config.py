"""Controller configuration: which law runs and each law's parameters."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

Method = Literal["aic", "yt-output", "yt-input", "yt-mrac", "fixed", "pid"]


class ControllerConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    method: Method = "aic"
    n_max: int = Field(50, ge=20, le=200, description="give up after this many pulses")

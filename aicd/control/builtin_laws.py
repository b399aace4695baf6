"""The six laws of the source as ``aicd.laws`` entry points (see :mod:`registry`)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from aicd.control.config import AICConfig, ControllerConfig, FixedConfig, PIDConfig, YTConfig
from aicd.control.registry import LawKind, LawPlugin


def _plugin(
    name: str, summary: str, kind: LawKind, params: type[BaseModel], section: str
) -> LawPlugin:
    def build(cfg: ControllerConfig) -> Any:
        from aicd.control import factory

        return factory.controller_from_config(cfg.model_copy(update={"method": name}))

    return LawPlugin(name, summary, build, kind, params, f"controller.{section}")


AIC = _plugin(
    "aic", "Adaptive Impulse Control: the learned d->p map", "trainable", AICConfig, "aic"
)
YT_OUTPUT = _plugin("yt-output", "Yang & Tomizuka output self-tuning", "impulse", YTConfig, "yt")
YT_INPUT = _plugin("yt-input", "Yang & Tomizuka input self-tuning", "impulse", YTConfig, "yt")
YT_MRAC = _plugin("yt-mrac", "Yang & Tomizuka model-reference adaptive", "impulse", YTConfig, "yt")
FIXED = _plugin("fixed", "p = sgn(e) sqrt(|e|/b), b fixed", "impulse", FixedConfig, "fixed")
PID = _plugin("pid", "sample-rate PID (Ziegler-Nichols tuned)", "sample", PIDConfig, "pid")

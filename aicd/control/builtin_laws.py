"""The six laws of the source as ``aicd.laws`` entry points (see :mod:`registry`)."""

from __future__ import annotations

from typing import Any

from aicd.control.config import ControllerConfig
from aicd.control.registry import LawPlugin


def _builder(method: str) -> Any:
    def build(cfg: ControllerConfig) -> Any:
        from aicd.control import factory

        return factory.controller_from_config(cfg.model_copy(update={"method": method}))

    return build


AIC = LawPlugin("aic", "Adaptive Impulse Control: the learned d->p map", _builder("aic"))
YT_OUTPUT = LawPlugin("yt-output", "Yang & Tomizuka output self-tuning", _builder("yt-output"))
YT_INPUT = LawPlugin("yt-input", "Yang & Tomizuka input self-tuning", _builder("yt-input"))
YT_MRAC = LawPlugin("yt-mrac", "Yang & Tomizuka model-reference adaptive", _builder("yt-mrac"))
FIXED = LawPlugin("fixed", "p = sgn(e) sqrt(|e|/b), b fixed", _builder("fixed"))
PID = LawPlugin("pid", "sample-rate PID (Ziegler-Nichols tuned)", _builder("pid"))

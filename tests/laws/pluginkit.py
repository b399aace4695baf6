"""A control law from outside aicd: a tiny distribution ``aicd-testlaw`` written into a
temporary site directory (its package and a ``.dist-info`` with ``entry_points.txt``, as
pip leaves an installed wheel), found by a subprocess through ``PYTHONPATH``.

The law, ``halfstep``: ``p = sgn(e)·max(sqrt(gain·|e|/b), p_min_us)`` [µs] for error
``e`` [counts]; it covers a fraction ``gain`` of the error per pulse on a plant with
``δ = b·p²``. Nothing in aicd names it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

NAME = "halfstep"
DIST = "aicd-testlaw"
VERSION = "0.1.0"

SOURCE = '''
"""halfstep: p = sgn(e) max(sqrt(gain |e| / b), p_min_us) [us]; learns nothing."""

import math

from pydantic import BaseModel, ConfigDict, Field

from aicd.control.protocols import LawContext
from aicd.control.registry import LawPlugin


class HalfstepParams(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    b: float = Field(9.839e-7, gt=0.0, description="counts/us^2")
    gain: float = Field(0.6, gt=0.0, le=1.0)
    p_min_us: float = Field(0.0, ge=0.0, description="0 = off")


class Halfstep:
    name = "halfstep"

    def __init__(self, params: HalfstepParams) -> None:
        self.params = params
        self.pulses = 0

    def next_pulse(self, ctx: LawContext) -> float:
        e = ctx.e_i_counts
        if e == 0.0:
            return 0.0
        p = max(math.sqrt(self.params.gain * abs(e) / self.params.b), self.params.p_min_us)
        return math.copysign(p, e)

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        self.pulses += 1

    def status(self) -> dict:
        return {"name": self.name, "b": self.params.b, "gain": self.params.gain,
                "pulses": self.pulses}


PLUGIN = LawPlugin.from_params(
    "halfstep", "a fraction of the error per pulse (test plug-in)", "impulse",
    HalfstepParams, Halfstep,
)
'''


def install(site: Path) -> Path:
    """Write the distribution into ``site`` (a directory to put on ``sys.path``)."""
    pkg = site / "aicd_testlaw"
    pkg.mkdir(parents=True, exist_ok=True)
    (pkg / "__init__.py").write_text(SOURCE)
    info = site / f"aicd_testlaw-{VERSION}.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {DIST}\nVersion: {VERSION}\nSummary: test law\n"
    )
    (info / "entry_points.txt").write_text(f"[aicd.laws]\n{NAME} = aicd_testlaw:PLUGIN\n")
    (info / "top_level.txt").write_text("aicd_testlaw\n")
    (info / "RECORD").write_text(
        "aicd_testlaw/__init__.py,,\n"
        + "".join(f"{info.name}/{f},,\n" for f in ("METADATA", "entry_points.txt", "top_level.txt"))
        + f"{info.name}/RECORD,,\n"
    )
    return site


def env(site: Path) -> dict[str, str]:
    """The environment of a subprocess that has the plug-in installed."""
    path = os.environ.get("PYTHONPATH", "")
    return {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(site), path) if p)}


AICD = [sys.executable, "-m", "aicd.cli.aicd_main"]
AICCTL = [sys.executable, "-m", "aicd.cli.aicctl_main"]
AICBENCH = [sys.executable, "-m", "aicd.cli.aicbench_main"]

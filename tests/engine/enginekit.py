"""Engine test helpers (configs, the toy plant's link, a recording law), in a module of
their own: ``from conftest import ...`` would find whichever test folder's conftest was
imported first under that name."""

from __future__ import annotations

from typing import Any

from toyplant import ToyDriver

from aicd.config import AicdConfig
from aicd.control.protocols import LawContext
from aicd.engine.link import LocalEngineLink


def make_config(**engine: Any) -> AicdConfig:
    return AicdConfig.model_validate({"driver": {"name": "toy"}, "engine": engine})


class FixedLaw:
    """A test impulse law: returns the queued pulses in order, records observe calls."""

    name = "fixed-test"

    def __init__(self, pulses: list[float]) -> None:
        self.pulses = list(pulses)
        self.observed: list[tuple[float, float, float]] = []

    def next_pulse(self, ctx: LawContext) -> float:
        return self.pulses.pop(0) if self.pulses else 0.0

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        self.observed.append((ctx.e_i_counts, p_us, e_f))

    def status(self) -> dict[str, Any]:
        return {"name": self.name}


def toy_link(
    *,
    fast: bool = True,
    watchdog: bool = False,
    driver_cls: type[ToyDriver] = ToyDriver,
    laws: dict[str, Any] | None = None,
    driver_params: dict[str, Any] | None = None,
    **engine: Any,
) -> tuple[LocalEngineLink, ToyDriver]:
    cfg = make_config(**engine)
    link = LocalEngineLink(
        cfg, driver=_driver(driver_cls, driver_params), fast=fast, watchdog=watchdog, laws=laws
    )
    drv = link.driver
    assert isinstance(drv, ToyDriver)
    link.start()
    return link, drv


def sim_link(laws: dict[str, Any], fast: bool, seed: int = 5, **engine: Any) -> LocalEngineLink:
    """A started engine on the simulated ECP 220 in virtual time, with ``laws`` given by
    method name; the watchdog is on only when ``watchdog_ms`` is given."""
    cfg = AicdConfig.model_validate(
        {
            "driver": {
                "name": "sim",
                "params": {"preset": "ecp220", "seed": seed, "clock": "virtual"},
            },
            "engine": engine,
        }
    )
    link = LocalEngineLink(cfg, fast=fast, laws=laws, watchdog="watchdog_ms" in engine)
    link.start()
    return link


def _driver(cls: type[ToyDriver], params: dict[str, Any] | None) -> ToyDriver:
    from aicd.engine.clock import VirtualClock

    return cls(params or {}, VirtualClock())


class HoldLaw(FixedLaw):
    """A test HoldingLaw: FixedLaw's queued pulses, and a fixed hold asked of it at
    every decision (each call's context recorded)."""

    name = "hold-test"

    def __init__(self, pulses: list[float], hold: float) -> None:
        super().__init__(pulses)
        self.hold = hold
        self.asked: list[LawContext] = []

    def hold_effort(self, ctx: LawContext) -> float:
        self.asked.append(ctx)
        return self.hold

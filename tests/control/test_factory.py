"""make_controller / controller_from_config: every law, the protocols, and refusals."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from aicd.control import (
    LAWS,
    PID,
    AICController,
    AICMap,
    ImpulseLaw,
    SampleLaw,
    controller_from_config,
    make_controller,
)
from aicd.control.config import ControllerConfig
from aicd.control.protocols import LawContext

from .conftest import D25, P25


@pytest.mark.parametrize("name", sorted(LAWS))
def test_every_law_builds_and_follows_its_protocol(name: str) -> None:
    law = make_controller(name, **({"b": 9.8e-7} if name == "fixed" else {}))
    assert law.name == name
    proto = SampleLaw if name == "pid" else ImpulseLaw
    assert isinstance(law, proto)
    assert law.status()["name"] == name


def test_refusals() -> None:
    with pytest.raises(ValueError, match="unknown controller 'bangbang'; expected one of aic"):
        make_controller("bangbang")
    with pytest.raises(TypeError, match=r"pid: unknown parameter.*kp; expected some of"):
        make_controller("pid", kp=0.1)
    with pytest.raises(TypeError, match=r"yt-output: unknown parameter.*f_gain"):
        make_controller("yt-output", f_gain=1.0)
    with pytest.raises(TypeError, match=r"fixed: .*missing.*'b'"):
        make_controller("fixed")
    with pytest.raises(ValueError, match="lam must be in"):
        make_controller("aic", lam=2.0)


@pytest.mark.parametrize("method", sorted(LAWS))
def test_from_config(method: str) -> None:
    cfg = ControllerConfig.model_validate(
        {"method": method, "fixed": {"b": 1e-6}, "yt": {"lambda1": 0.9}, "aic": {"lam": 0.2}}
    )
    law = controller_from_config(cfg)
    assert law.name == method
    if method == "aic":
        assert isinstance(law, AICController) and law.lam == 0.2
    if method == "pid":
        assert isinstance(law, PID) and law.status()["kp_v_per_count"] == 0.024


def test_config_defaults_and_ranges() -> None:
    cfg = ControllerConfig()
    assert cfg.aic.interp == "loglog" and cfg.aic.distribution == "enhanced"
    assert cfg.aic.lam == 0.1 and cfg.aic.stability_b == 0.0 and cfg.yt.b0 == 1e-7
    assert (cfg.pid.k_v_per_count, cfg.pid.ti_s, cfg.pid.td_s) == (0.024, 0.014, 0.0038)
    with pytest.raises(ValueError, match=r"fixed\.b is null"):
        controller_from_config(ControllerConfig(method="fixed"))
    bad = [
        {"aic": {"lam": 1.5}},
        {"aic": {"interp": "spline"}},
        {"aic": {"d_grid": [0, 10, 1]}},
        {"aic": {"training_pulses_us": [100, 0]}},
        {"yt": {"lambda2": 2.0}},
        {"yt": {"b0": 0}},
        {"pid": {"volts_full_scale": 0}},
        {"pid": {"kp": 1}},
        {"fixed": {"init_iterations": 10, "init_mean_last": 20}},
    ]
    for data in bad:
        with pytest.raises(ValidationError):
            ControllerConfig.model_validate(data)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_status_is_plain_json(name: str) -> None:
    params: dict[str, object] = {"b": 9.8e-7} if name == "fixed" else {}
    if name == "aic":
        params = {"aic_map": AICMap(D25, P25)}
    law = make_controller(name, **params)
    for e in (500.0, -30.0, 7.0):
        if isinstance(law, SampleLaw):
            law.step(e, 1e-4)
        else:
            p = law.next_pulse(LawContext.at_error(e))
            law.observe(LawContext.at_error(e), p, 0.1 * e)
    json.dumps(law.status(), allow_nan=False)

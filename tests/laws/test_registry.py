"""The law registry: names, kinds, params models, origins; the config validates against it."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import pytest
from pydantic import ValidationError

from aicd.config import load_config_text
from aicd.configfile import ConfigError
from aicd.control import registry
from aicd.control.config import AICConfig, ControllerConfig, YTConfig

SIX = ("aic", "yt-output", "yt-input", "yt-mrac", "fixed", "pid")
YAML = "driver:\n  name: sim\ncontroller:\n  method: {method}\n{extra}"


def test_the_six_builtin_laws_come_first_with_kind_params_and_origin() -> None:
    assert registry.law_names()[:6] == SIX
    kinds = {n: registry.plugin(n).kind for n in SIX}
    assert kinds == {
        "aic": "trainable",
        "yt-output": "impulse",
        "yt-input": "impulse",
        "yt-mrac": "impulse",
        "fixed": "impulse",
        "pid": "sample",
    }
    assert registry.plugin("aic").params_model is AICConfig
    assert registry.plugin("yt-mrac").params_model is YTConfig
    assert registry.plugin("yt-mrac").section == "controller.yt"
    where = registry.origin("fixed")
    assert (where.distribution, where.entry_point) == ("aicd", "aicd.control.builtin_laws:FIXED")
    assert registry.impulse_law_names()[:5] == SIX[:5] and "pid" not in registry.impulse_law_names()


def test_unknown_law_errors_name_the_known_laws() -> None:
    with pytest.raises(
        registry.UnknownLawError, match="'bangbang'; expected one of aic, yt-output"
    ):
        registry.build_law("bangbang", ControllerConfig())
    with pytest.raises(registry.UnknownLawError, match="expected one of aic"):
        registry.origin("bangbang")


def test_a_params_model_that_allows_extra_keys_is_refused() -> None:
    from pydantic import BaseModel

    class Loose(BaseModel):
        x: float = 1.0

    with pytest.raises(ValueError, match="must forbid extra keys"):
        registry.LawPlugin("loose", "", lambda cfg: None, "impulse", Loose)
    with pytest.raises(ValueError, match="kind 'sideways'"):
        registry.LawPlugin("odd", "", lambda cfg: None, "sideways")  # type: ignore[arg-type]


def test_config_method_is_checked_against_the_registry_with_file_line_and_key() -> None:
    with pytest.raises(ConfigError) as exc:
        load_config_text(YAML.format(method="bangbang", extra=""), "plant.yaml")
    msg = str(exc.value)
    assert msg.startswith("plant.yaml:4: controller.method: ")
    assert "unknown method 'bangbang'; expected one of aic, yt-output, yt-input" in msg
    for name in SIX:
        assert load_config_text(YAML.format(method=name, extra="")).config.controller.method == name


def test_builtin_laws_keep_their_sections_not_controller_laws() -> None:
    text = YAML.format(method="aic", extra="  laws:\n    aic: {lam: 0.2}\n")
    with pytest.raises(
        ConfigError, match=r"controller.laws: .*built-in law; its params are in aic"
    ):
        load_config_text(text)
    text = YAML.format(method="aic", extra="  laws:\n    yt-input: {}\n")
    with pytest.raises(ConfigError, match="params are in yt"):
        load_config_text(text)
    text = YAML.format(method="aic", extra="  laws:\n    nosuch: {}\n")
    with pytest.raises(ConfigError, match="unknown method 'nosuch'; expected one of aic"):
        load_config_text(text)
    with pytest.raises(ValidationError, match="unknown method 'nosuch'"):
        ControllerConfig(method="nosuch")


def test_aicd_laws_lists_every_law_with_origin_and_params() -> None:
    cmd = [sys.executable, "-m", "aicd.cli.aicd_main", "laws", "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=True)
    laws = {law["name"]: law for law in json.loads(proc.stdout)["laws"]}
    assert tuple(laws)[:6] == SIX
    aic = laws["aic"]
    assert (aic["kind"], aic["distribution"], aic["section"]) == (
        "trainable",
        "aicd",
        "controller.aic",
    )
    assert aic["entry_point"] == "aicd.control.builtin_laws:AIC"
    assert aic["params"]["lam"]["default"] == 0.1
    assert laws["pid"]["params"]["ti_s"]["default"] == 0.014
    text = subprocess.run(cmd[:-1], capture_output=True, text=True, timeout=300, check=True)
    assert "yt-mrac [impulse]" in text.stdout and "from aicd " in text.stdout


def test_every_method_list_is_the_registry() -> None:
    from aicd.client.parser import METHODS, build_parser

    assert registry.law_names() == METHODS
    with pytest.raises(SystemExit):
        build_parser().parse_args(["move", "10", "--method", "bangbang"])


def test_bench_method_lists_are_the_registry(tmp_path: Any) -> None:
    bench = [sys.executable, "-m", "aicd.cli.aicbench_main"]
    r = subprocess.run(
        [*bench, "evolution", "--methods", "pid", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode != 0
    assert "['pid'] are not pulse laws of the registry; expected some of aic, yt-output" in (
        r.stderr
    )
    r = subprocess.run(
        [*bench, "study", "--methods", "nosuch", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode != 0 and "expected some of aic, yt-output, yt-input" in r.stderr
    assert "aic-enhanced-lookup-xi" in r.stderr  # the study's AIC variants by their names
    assert not any(tmp_path.iterdir())

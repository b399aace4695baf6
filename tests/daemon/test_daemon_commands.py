"""The engine commands the supervisor builds (aicd.daemon.commands): the shapes the
engine's command table (aicd.engine.api) documents, and no command of a kind it lacks."""

from __future__ import annotations

import pytest

from aicd.daemon import commands
from aicd.engine.api import CommandError, parse_command


def test_motion_commands_have_the_engine_tables_keys() -> None:
    assert commands.motion("move", [2000], 1, None) == {
        "cmd": "move", "tolerance": 1, "method": None, "reference": 2000,
    }  # fmt: skip
    assert commands.motion("run", [1, 2], 0, "pid") == {
        "cmd": "run", "tolerance": 0, "method": "pid", "references": [1, 2],
    }  # fmt: skip
    assert commands.motion("jog", [-50], 0, None, 3000.0) == {
        "cmd": "jog", "tolerance": 0, "method": None, "counts": -50, "max_pulse_us": 3000.0,
    }  # fmt: skip


def test_no_command_of_an_unknown_kind_is_built() -> None:
    with pytest.raises(ValueError, match="expected move, run or jog"):
        commands.motion("teleport", [1], 0, None)
    with pytest.raises(ValueError, match="expected reset, enable or disable"):
        commands.simple("shutdown")


def test_law_state_commands() -> None:
    assert commands.law_set_state("aic", "aic/state-v1/d_grid=0,1", None) == {
        "cmd": "law.set_state", "method": "aic", "fingerprint": "aic/state-v1/d_grid=0,1",
        "state": None,
    }  # fmt: skip
    assert commands.law_train("aic") == {"cmd": "law.train", "method": "aic"}
    assert commands.position_offset(-7) == {"cmd": "position.set", "offset": -7}


def test_a_command_the_engine_would_refuse_is_refused_here_naming_the_key() -> None:
    with pytest.raises(CommandError, match="tolerance") as exc:
        commands.motion("move", [2000], -1, None)
    assert exc.value.key == "tolerance"
    with pytest.raises(CommandError, match="method"):
        commands.method_set("")
    with pytest.raises(CommandError, match="state"):
        commands.law_set_state("aic", "fp", [1, 2])  # type: ignore[arg-type]


def test_every_builder_passes_the_engines_validator() -> None:
    built = [
        commands.motion("move", [2000], 1, None),
        commands.motion("run", [1, 2], 0, "pid"),
        commands.motion("jog", [-50], 0, None, 3000.0),
        commands.stop(3),
        *(commands.simple(n) for n in ("reset", "enable", "disable")),
        commands.position_set(5),
        commands.position_offset(-7),
        commands.method_set("aic"),
        commands.map_set(None),
        commands.map_train(),
        commands.law_set_state("aic", "fp", None),
        commands.law_train("aic"),
    ]
    assert [parse_command(c)["cmd"] for c in built] == [c["cmd"] for c in built]

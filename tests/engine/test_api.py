"""The one command validator (api.parse_command): typed commands out, and for bad input
a CommandError naming the key, the value and what was expected; the engine answers
such a command with an error event and changes nothing."""

from __future__ import annotations

from typing import Any

import pytest
from enginekit import toy_link

from aicd.engine.api import COMMANDS, CommandError, parse_command


@pytest.mark.parametrize(
    ("cmd", "key", "expected"),
    [
        ({"cmd": "move", "reference": "12"}, "reference", "a finite integer of counts"),
        ({"cmd": "move", "reference": 1.5}, "reference", "a whole number of counts"),
        ({"cmd": "move", "reference": float("nan")}, "reference", "a finite integer"),
        ({"cmd": "run", "references": []}, "references", "a non-empty list of counts"),
        ({"cmd": "move", "reference": 1, "tolerance": -1}, "tolerance", ">= 0"),
        ({"cmd": "move", "reference": 1, "tolerance": True}, "tolerance", ">= 0"),
        ({"cmd": "move", "reference": 1, "method": 3}, "method", "a law's name"),
        ({"cmd": "move", "reference": 1, "max_pulse_us": -2}, "max_pulse_us", ">= 0"),
        ({"cmd": "jog", "counts": 0}, "counts", "a nonzero integer"),
        ({"cmd": "pulses", "pulses_us": [1, "x"]}, "pulses_us", "finite numbers of µs"),
        ({"cmd": "pulses", "pulses_us": [1], "edge_phase": 1}, "edge_phase", "true or false"),
        ({"cmd": "law.train"}, "method", "a law's name"),
        ({"cmd": "method.set", "method": ""}, "method", "a law's name"),
        ({"cmd": "map.set", "map": [1]}, "map", "an AICMap dict or null"),
        ({"cmd": "law.set_state", "method": "aic", "state": 3}, "state", "an object"),
        ({"cmd": "law.set_state", "method": "aic", "state": None}, "fingerprint", "a string"),
        ({"cmd": "position.set", "position": 1.5}, "position", "an integer of counts"),
        ({"cmd": "position.set"}, "position", "exactly one of position or offset"),
        ({"cmd": "frobnicate"}, "cmd", "a command"),
        ([1, 2], "command", "a JSON object"),
    ],
)
def test_bad_commands_name_key_value_and_expectation(cmd: Any, key: str, expected: str) -> None:
    with pytest.raises(CommandError) as info:
        parse_command(cmd)
    assert info.value.key == key
    assert expected in info.value.expected or expected in str(info.value)
    value = cmd.get(key) if isinstance(cmd, dict) and key != "command" else cmd
    if key not in ("position",):  # (position.set names both keys in its message)
        assert repr(value) in str(info.value)


def test_good_commands_come_out_typed_with_their_defaults() -> None:
    assert parse_command({"cmd": "move", "id": 1, "reference": 2.0}) == {
        "cmd": "move", "id": 1, "references": [2], "tolerance": 0.0, "method": None,
        "max_pulse_us": 0.0,
    }  # fmt: skip
    assert parse_command({"cmd": "pulses", "pulses_us": [5, -5]})["edge_phase"] is True
    assert parse_command({"cmd": "jog", "counts": -3})["references"] == [-3]
    for name in ("stop", "shutdown", "reset", "enable", "disable"):
        assert parse_command({"cmd": name, "id": "x"}) == {"cmd": name, "id": "x"}
    assert "law.set_state" in COMMANDS and "map.set" in COMMANDS


def test_the_engine_answers_a_bad_command_and_changes_nothing(fast: bool) -> None:
    link, _drv = toy_link(fast=fast)
    before = link.status()
    link.post({"cmd": "move", "id": "bad", "reference": "home"})
    link.run(seconds=0.01, until_idle=False)
    (err,) = [e for e in link.poll_events(1000) if e["ev"] == "error"]
    assert err["cmd_id"] == "bad"
    assert err["message"] == "reference must be a finite integer of counts, got 'home'"
    after = link.status()
    assert link.engine.idle() and after["effort"] == 0.0 and after["state"] == "idle"
    assert after["position_counts"] == before["position_counts"]

"""``Driver.device_keys(params)``: each driver names the hardware its configuration drives.
The daemon's lock keys (aicd.daemon.devicelock) are derived today from the driver's name and
its params' fields; the drivers' own answer must be the same for every shipped config and
the odd cases, so that the daemon can ask the driver instead."""

from __future__ import annotations

from pathlib import Path

import pytest

from aicd.config import LoadedConfig, load_config, load_config_text
from aicd.daemon.devicelock import device_keys
from drivers.registry import load

CONFIG = Path(__file__).resolve().parents[2] / "config"

ODD = [
    "driver:\n  name: pc7166\n  params:\n    base: 0x200\n    layout: hal_stg\n"
    "    portio:\n      backend: dev_port\n",
    "driver:\n  name: das08\n  params:\n    base: 0x318\n    portio:\n      backend: ioperm\n",
    "driver:\n  name: das08\n  params:\n    portio:\n      backend: emulated\n",
    "driver:\n  name: can-servo\n  params:\n    interface: slcan\n"
    "    channel: /dev/ttyACM0\n    node_id: 12\n",
]


def _keys(loaded: LoadedConfig) -> list[str]:
    return load(loaded.config.driver.name).device_keys(loaded.driver_params)


@pytest.mark.parametrize("config", sorted(p.name for p in CONFIG.glob("*.yaml")))
def test_the_driver_names_what_the_daemon_locks(config: str) -> None:
    loaded = load_config(CONFIG / config)
    assert _keys(loaded) == device_keys(loaded)


@pytest.mark.parametrize("text", ODD)
def test_odd_cards_and_channels(text: str) -> None:
    loaded = load_config_text(text)
    assert _keys(loaded) == device_keys(loaded)


def test_the_keys_themselves() -> None:
    real = load_config(CONFIG / "ecp220-isa.yaml")
    assert _keys(real) == ["isa-port-0x300-0x307", "isa-port-0x310-0x31f"]
    assert _keys(load_config_text(ODD[3])) == ["can-slcan-_dev_ttyACM0-node12"]
    assert _keys(load_config_text(ODD[2])) == []  # emulated: no hardware

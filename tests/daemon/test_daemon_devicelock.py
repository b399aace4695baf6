"""One daemon per device (failure 5 of issue 11): device keys from the config alone, and
flock()s that refuse a second holder, naming the device and the holder's pid."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from aicd.config import load_config, load_config_text
from aicd.daemon.devicelock import (
    DAS08_PORTS,
    DeviceLock,
    DeviceLockError,
    claim_devices,
    device_keys,
)

CONFIG = Path(__file__).resolve().parents[2] / "config"


@pytest.mark.parametrize(
    ("config", "keys"),
    [
        ("sim.yaml", []),
        ("ecp220-isa.yaml", ["isa-port-0x300-0x307", "isa-port-0x310-0x31f"]),
        ("ecp220-isa-emulated.yaml", []),  # emulated port I/O touches no hardware
        ("can-servo.yaml", ["can-socketcan-can0-node1"]),
        ("can-servo-simulated.yaml", []),  # the virtual bus lives inside one process
    ],
)
def test_device_keys_of_the_shipped_configs(config: str, keys: list[str]) -> None:
    assert device_keys(load_config(CONFIG / config)) == keys


def test_device_keys_of_single_cards_and_odd_channels() -> None:
    pc = load_config_text(
        "driver:\n  name: pc7166\n  params:\n    base: 0x200\n    layout: hal_stg\n"
        "    portio:\n      backend: dev_port\n"
    )
    assert device_keys(pc) == ["isa-port-0x200-0x207"]
    das = load_config_text(
        "driver:\n  name: das08\n  params:\n    base: 0x318\n    portio:\n      backend: ioperm\n"
    )
    assert device_keys(das) == ["isa-port-0x318-0x327"]
    can = load_config_text(
        "driver:\n  name: can-servo\n  params:\n    interface: slcan\n"
        "    channel: /dev/ttyACM0\n    node_id: 12\n"
    )
    assert device_keys(can) == ["can-slcan-_dev_ttyACM0-node12"]


def test_das08_span_matches_the_driver() -> None:
    from drivers.das08 import DAS08_SPAN

    assert DAS08_PORTS == DAS08_SPAN


def test_two_locks_on_one_device(tmp_path: Path) -> None:
    first = DeviceLock(["isa-port-0x300-0x307"], tmp_path)
    first.acquire()
    second = DeviceLock(["isa-port-0x300-0x307"], tmp_path)
    with pytest.raises(DeviceLockError) as exc:
        second.acquire()
    msg = str(exc.value)
    assert msg.startswith("device isa-port-0x300-0x307 is in use by another aicd")
    assert f"pid {os.getpid()}" in msg and str(tmp_path / "isa-port-0x300-0x307.lock") in msg
    assert second.status()["held"] == []
    first.release()
    second.acquire()  # free again
    assert second.status()["held"] == ["isa-port-0x300-0x307"]
    second.release()


def test_overlapping_port_ranges_conflict(tmp_path: Path) -> None:
    with DeviceLock(["isa-port-0x300-0x307"], tmp_path):
        with pytest.raises(DeviceLockError) as exc:
            DeviceLock(["isa-port-0x304-0x30b"], tmp_path).acquire()
        assert "device isa-port-0x304-0x30b overlaps isa-port-0x300-0x307" in str(exc.value)
        assert f"pid {os.getpid()}" in str(exc.value)
        with DeviceLock(["isa-port-0x308-0x30f"], tmp_path) as beside:  # adjacent: fine
            assert beside.held
    with DeviceLock(["isa-port-0x304-0x30b"], tmp_path) as after:  # released: fine
        assert after.held


def test_all_or_nothing(tmp_path: Path) -> None:
    with DeviceLock(["can-socketcan-can0-node2"], tmp_path):
        both = DeviceLock(["can-socketcan-can0-node1", "can-socketcan-can0-node2"], tmp_path)
        with pytest.raises(DeviceLockError):
            both.acquire()
        with DeviceLock(["can-socketcan-can0-node1"], tmp_path) as one:  # not kept by `both`
            assert one.held


HOLDER = """
import sys
from aicd.daemon.devicelock import DeviceLock
DeviceLock(["can-socketcan-can0-node1"], sys.argv[1]).acquire()
print("held", flush=True)
sys.stdin.read()
"""


def test_lock_held_by_another_process_names_it_and_dies_with_it(tmp_path: Path) -> None:
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(tmp_path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        with pytest.raises(DeviceLockError) as exc:
            DeviceLock(["can-socketcan-can0-node1"], tmp_path).acquire()
        assert f"pid {holder.pid} (" in str(exc.value)
        holder.send_signal(signal.SIGKILL)  # the kernel drops its flock with the process
        holder.wait(10)
        with DeviceLock(["can-socketcan-can0-node1"], tmp_path) as lock:
            assert lock.held
    finally:
        holder.kill()
        holder.wait()


def test_claim_devices_and_a_bad_lock_dir(tmp_path: Path) -> None:
    loaded = load_config(CONFIG / "can-servo.yaml")
    lock = claim_devices(loaded, tmp_path)
    assert lock.status() == {
        "dir": str(tmp_path),
        "keys": ["can-socketcan-can0-node1"],
        "held": ["can-socketcan-can0-node1"],
    }
    lock.release()
    assert claim_devices(load_config(CONFIG / "sim.yaml"), tmp_path).held  # nothing to lock
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(DeviceLockError) as exc:
        DeviceLock(["x"], blocker / "locks").acquire()
    assert "device lock directory" in str(exc.value) and "device_lock_dir" in str(exc.value)

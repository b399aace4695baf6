"""``kill -9`` of the engine mid-pulse on the emulated ISA path (pc7166 + das08 over the
emulated port-I/O backend): the amplifier's output is mirrored in a latch
(``emulator.output_latch``), which outlives the engine process as a real amplifier
does, so a dead engine leaves the pulse on it. The supervisor must zero it through the
driver's own safe stop (a fresh ECP220ISADriver writing the DAC's zero code through
port I/O) and read it back before it logs "output zero"."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
import yaml

from drivers.latch import OutputLatch

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
AICD = [sys.executable, "-m", "aicd.cli.aicd_main"]


def _engine_pid(supervisor: int) -> int | None:
    for child in Path("/proc").glob("[0-9]*"):
        try:
            stat = (child / "stat").read_text()
            cmd = (child / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(re.sub(r"^.*\) ", "", stat).split()[1])
        if ppid == supervisor and b"aicd.engine.link" in cmd:
            return int(child.name)
    return None


def test_kill_9_of_the_engine_mid_pulse_on_the_emulated_isa_path(short_dir: Path) -> None:
    key = f"isa-{uuid.uuid4().hex[:10]}"
    raw = yaml.safe_load((ROOT / "config" / "ecp220-isa-emulated.yaml").read_text())
    raw["driver"]["params"]["emulator"]["output_latch"] = key
    cfg = short_dir / "isa.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    amp = OutputLatch(key)
    log = short_dir / "log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [*AICD, "run", "--config", str(cfg), "--socket", str(short_dir / "s"),
             "--state-dir", str(short_dir / "state")],
            stdout=out, stderr=subprocess.STDOUT,
        )  # fmt: skip
    try:
        # the cold start's training pulses (up to 1 s at full voltage) put effort on it;
        # wait for the 1 s one (still on 150 ms after it was first seen: the 0.1 s ones
        # are over by then) and kill the engine well inside it
        deadline = time.monotonic() + 180
        engine = None
        while engine is None:
            assert proc.poll() is None, log.read_text()[-3000:]
            assert time.monotonic() < deadline, "no engine process"
            engine = _engine_pid(proc.pid)
            time.sleep(0.05)
        while True:
            assert proc.poll() is None, log.read_text()[-3000:]
            assert time.monotonic() < deadline, "no 1 s training pulse seen"
            if amp.get() != 0.0:
                time.sleep(0.15)
                if amp.get() != 0.0:
                    os.kill(engine, signal.SIGKILL)
                    break
            time.sleep(0.0005)
        on_at_kill = amp.get()
        assert proc.wait(120) == 1
        assert on_at_kill != 0.0
        assert amp.get() == 0.0, "the amplifier was left on"
        text = log.read_text()
        assert "engine process ended" in text
        assert "output zero (read back 0.0)" in text, text[-3000:]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        amp.unlink()

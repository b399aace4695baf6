"""The wheel carries what the code loads at run time (a non-editable install has no repo)."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_wheel_ships_the_presets_the_eds_and_the_fingerprints(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", str(REPO), "--no-deps", "-w", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    (wheel,) = tmp_path.glob("aicd-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for needed in (
        "drivers/sim/preset_files/ecp220.yaml",
        "drivers/sim/preset_files/ecp220-light.yaml",
        "drivers/can_servo/sim_drive.eds",
        "aicd/data/fingerprints.yaml",
    ):
        assert needed in names, f"{needed} missing from {wheel.name}"


def test_presets_are_found_inside_the_package() -> None:
    import drivers.sim
    from drivers.sim.presets import PRESET_DIR, preset_path

    assert PRESET_DIR.parent == Path(drivers.sim.__file__).resolve().parent
    assert preset_path("ecp220").parent == PRESET_DIR

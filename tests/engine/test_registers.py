"""The register file is declared once (aicd/engine/registers.py) and the generated
layout the kernels compile against is that table, index for index."""

from __future__ import annotations

from pathlib import Path

import pytest

import aicd.engine.kernels as K
from aicd.engine import layout, registers
from aicd.engine.registers import SF_REGISTERS, SI_REGISTERS, Fault, KernelEvent, Mode


def test_every_register_has_a_unique_name_a_unit_and_a_meaning() -> None:
    for table in (SI_REGISTERS, SF_REGISTERS):
        names = [r.name for r in table]
        assert len(set(names)) == len(names), "a register is declared twice"
        for reg in table:
            assert reg.name.isidentifier() and reg.name.isupper(), reg
            assert reg.unit.strip(), f"{reg.name} has no unit"
            assert len(reg.meaning.split()) >= 2, f"{reg.name} has no meaning"


def test_every_index_is_unique_and_below_its_region() -> None:
    si_idx = [getattr(K, f"I_{r.name}") for r in SI_REGISTERS]
    sf_idx = [getattr(K, f"F_{r.name}") for r in SF_REGISTERS]
    assert si_idx == list(range(len(SI_REGISTERS)))
    assert sf_idx == list(range(len(SF_REGISTERS)))
    assert K.SI_SCALARS == len(SI_REGISTERS) <= K.I_LAT_HIST < K.I_EDGE_HIST < K.SI_SIZE
    assert len(SF_REGISTERS) <= K.SF_SIZE
    assert tuple(r.name for r in SI_REGISTERS) == K.SI_NAMES
    assert tuple(r.name for r in SF_REGISTERS) == K.SF_NAMES


def test_the_generated_layout_is_the_table() -> None:
    here = Path(layout.__file__)
    assert here.read_text() == registers.render_layout(), (
        "aicd/engine/layout.py is stale: run python -m aicd.engine.registers"
    )
    assert registers.stale_stamps() == [], (
        "a compiled module's '# register layout:' stamp is stale (numba's cache would "
        "keep the old indices): run python -m aicd.engine.registers"
    )


def test_modes_faults_and_events_are_intenums_with_the_kernel_values() -> None:
    for m in Mode:
        assert getattr(K, f"M_{m.name}") == m
    assert K.F_JUMP == Fault.ENCODER_JUMP and K.F_SIGNAL == Fault.SIGNAL
    for e in KernelEvent:
        assert getattr(K, f"EV_{e.name}") == e
    assert K.MODE_NAMES[Mode.DISABLED] == "disabled"
    assert K.FAULT_NAMES[Fault.WATCHDOG] == "watchdog"


def test_a_changed_table_makes_the_stamps_stale(monkeypatch: pytest.MonkeyPatch) -> None:
    before = registers.layout_hash()
    extra = registers.Register("X", "ns", "a new cell")
    monkeypatch.setattr(registers, "SI_REGISTERS", (*SI_REGISTERS, extra))
    assert registers.layout_hash() != before
    assert set(registers.stale_stamps()) == set(registers.STAMPED)

"""The register file is declared once (aicd/engine/registers.py) and the generated
layout the kernels compile against is that table, index for index."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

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


def test_a_changed_compiled_callee_makes_its_callers_stamp_stale(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """numba links pid_step's and hist_add's machine code into tick's cache entry, which
    is keyed on kernels.py alone: kernels.py's stamp covers their files."""
    real = registers._source

    def edited(name: str) -> str:
        text = real(name)
        return text + "\n# an edit\n" if name in ("../control/pid.py", "edges.py") else text

    assert registers.STAMPED["kernels.py"] == ("edges.py", "../control/pid.py")
    monkeypatch.setattr(registers, "_source", edited)
    assert registers.stale_stamps() == ["kernels.py"]


def _compiled_callees(fn: Any, seen: set[Any]) -> set[Any]:
    """Every numba dispatcher ``fn``'s Python code names, recursively."""
    from numba.core.registry import CPUDispatcher

    py = fn.py_func
    for name in py.__code__.co_names:
        obj = py.__globals__.get(name)
        if isinstance(obj, CPUDispatcher) and obj not in seen:
            seen.add(obj)
            _compiled_callees(obj, seen)
    return seen


def test_every_compiled_callee_of_a_stamped_kernel_is_covered_by_its_stamp() -> None:
    """The files of every compiled function a cached kernel calls (found by walking the
    names its code uses) are the module itself or in its stamp's list."""
    import inspect

    engine_dir = Path(registers.__file__).resolve().parent
    for module, kernels in (("kernels.py", (K.tick, K.trip)), ("edges.py", (K.mark_edge,))):
        covered = {module, *registers.STAMPED[module]}
        for root in kernels:
            for callee in _compiled_callees(root, set()):
                path = Path(inspect.getfile(callee.py_func)).resolve()
                rel = Path(os.path.relpath(path, engine_dir)).as_posix()
                assert rel in covered, f"{module}: {callee.__name__} ({rel}) is not in its stamp"

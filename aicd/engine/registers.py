"""The kernel's register file, declared once: every cell's name, unit and meaning.

The engine's per-sample state is two flat arrays (shared memory when the engine is its
own process): ``si`` (int64) and ``sf`` (float64). :data:`SI_REGISTERS` and
:data:`SF_REGISTERS` list their cells in order; a cell's index is its position in the
table. Times are ns on the engine clock, positions load encoder counts, effort a signed
fraction of full scale (-1..1).

numba freezes module-level integers into compiled code, so the kernels need the indices
as plain constants: :func:`render_layout` writes them, with the modes, faults and events,
into :mod:`aicd.engine.layout` (checked in, ``python -m aicd.engine.registers`` rewrites
it). Why a generated module, not names made at import: mypy and ruff see every ``I_*``
name, and numba's on-disk cache (keyed on each kernel file, blind to the globals it
froze, and blind to the compiled callees it linked in from other files) is kept honest
by a stamp: every module with compiled code that reads the layout carries
``# kernel cache stamp: <hash>`` of the layout and of the files of its cached code's
callees (:data:`STAMPED`: ``tick`` links in ``hist_add`` from edges.py and ``pid_step``
from aicd/control/pid.py), rewritten with them, so a changed table or callee changes
those files and their cached kernels are compiled again.
``tests/engine/test_registers.py`` fails when the generated module or a stamp is stale.
"""

from __future__ import annotations

import hashlib
import sys
from enum import IntEnum
from pathlib import Path
from typing import NamedTuple


class Register(NamedTuple):
    name: str
    unit: str
    meaning: str


class Mode(IntEnum):
    """The engine's mode (``si[I_MODE]``; also the "state" column of the sample stream)."""

    STARTING = 0
    IDLE = 1
    ARMED = 2
    PULSE = 3
    SETTLE = 4
    PID = 5
    FAULT = 6
    STOPPED = 7
    DISABLED = 8  # the operator disabled the actuator: driver INACTIVE, output zero


class Fault(IntEnum):
    """Why the engine tripped (``si[I_FAULT]``); the names are the fault event's reason."""

    NONE = 0
    ENCODER_JUMP = 1
    WATCHDOG = 2
    SOFT_LIMIT = 3
    RUNAWAY = 4
    MAX_PULSE = 5
    DRIVER = 6
    EXCEPTION = 7
    SIGNAL = 8


class KernelEvent(IntEnum):
    """What ``tick`` / the compiled loop return to Python (0: nothing to do)."""

    NONE = 0
    SETTLED = 1
    SETTLE_TIMEOUT = 2
    PID_DONE = 3
    FAULT = 4
    TIME = 5  # the compiled loop reached its time limit
    SAMPLES = 6  # the compiled loop ran its sample budget
    HANDOVER = 7  # a hybrid's sample phase gave the reference to pulses (output now 0)


class BrakeStage(IntEnum):
    """Where a plan's braking pulse is (``si[I_BRAKE_STAGE]``): the edge due at
    ``EDGE_T`` is the move's end (MOVE), the brake's start (GAP) or the brake's end
    (BRAKE); NONE: no brake, the edge due is an ordinary pulse end."""

    NONE = 0
    MOVE = 1  # the move pulse is armed or on; its end starts the gap
    GAP = 2  # between the move's end and the brake's start (the output holds)
    BRAKE = 3  # the brake pulse is on; its end is the event's last edge


#: the layout's constant prefixes per enum (the names the kernels have always used)
ENUM_PREFIXES: tuple[tuple[str, type[IntEnum], dict[str, str]], ...] = (
    ("M_", Mode, {}),
    ("F_", Fault, {"ENCODER_JUMP": "JUMP"}),
    ("EV_", KernelEvent, {}),
    ("BS_", BrakeStage, {}),
)

N = "ns (engine clock)"
C = "counts"

SI_REGISTERS: tuple[Register, ...] = (
    Register("MODE", "Mode", "the engine's mode"),
    Register("PERIOD", "ns", "sample period T"),
    Register("T_NEXT", N, "next scheduled sample time t_s = t_0 + k·T"),
    Register("T_SAMPLE", N, "scheduled time of the last sample"),
    Register("T_READ", N, "time the last sample was read"),
    Register("Y", C, "load position (driver count + POS_OFFSET)"),
    Register("YM", C, "motor position"),
    Register("Y_PREV", C, "load position of the previous sample"),
    Register("SAMPLES", "samples", "samples ticked"),
    Register("MISSED", "samples", "deadlines skipped (overrun policy: skip and count)"),
    Register("LATE_SAMPLES", "samples", "samples read more than T after their deadline"),
    Register("MAX_LATE", "ns", "largest wake-up lateness t_r - t_s"),
    Register("SUM_LATE", "ns", "sum of wake-up lateness"),
    Register("WRITES", "writes", "output writes to the driver"),
    Register("FIRST", "flag", "1 until the first sample (no jump or watchdog check)"),
    Register("EDGE_T", N, "when the pulse-end 0 is due (NEVER: none pending)"),
    Register("EDGE_NOM", N, "nominal pulse end t_write + |p| (or the cut sample)"),
    Register("EDGE_ACT", N, "when the pulse-end 0 was written (-1: not yet)"),
    Register("PULSE_NS", "ns", "length |p| of the armed or running pulse"),
    Register("PULSE_LEVEL", "sign", "+1 or -1: the pulse's effort (±Vsat)"),
    Register("PULSE_START", N, "when the pulse's first write happened (-1: not yet)"),
    Register("PULSE_LATE", "flag", "1: the last pulse end came later than LATE_BOUND_NS"),
    Register("PULSE_ERR", "ns", "edge error of the last pulse, EDGE_ACT - EDGE_NOM"),
    Register("PULSES", "pulses", "pulses armed since start"),
    Register("LATE_PULSES", "pulses", "pulses whose end came late"),
    Register("EDGE_MAX_ERR", "ns", "largest pulse-end edge error"),
    Register("EDGE_COUNT", "edges", "pulse ends written"),
    Register("SETTLE_COUNT", "samples", "identical load readings in a row while settling"),
    Register("SETTLE_Y", C, "the load reading being counted while settling"),
    Register("SETTLE_DEADLINE", N, "settle gives up (SETTLE_TIMEOUT event) at this time"),
    Register("REF", C, "reference r of the active move"),
    Register("T_REF", N, "sample at which the reference was applied"),
    Register("T_IN", N, "first sample of the last unbroken run with |r - y| <= tol (-1: out)"),
    Register("MOVE_ACTIVE", "flag", "1 while a move's reference is in force"),
    Register("PID_DEADLINE", N, "unused (kept so that later cells keep their index)"),
    Register("PID_LAST_T", N, "read time of the previous PID step (0: first step)"),
    Register("FAULT", "Fault", "why the engine tripped"),
    Register("FAULT_VALUE", "per fault", "the fault's value (counts, µs, see the event)"),
    Register("HOLD_Y", C, "IDLE: the held position the runaway check compares with"),
    Register("HOLD_ARMED", "flag", "1: the runaway check is armed"),
    Register("HOLD_DEADLINE", N, "the runaway check arms at this time at the latest"),
    Register("HOLD_COUNT", "samples", "identical readings in a row before the hold arms"),
    Register("HB_SUP", "beats", "supervisor heartbeat cell (the supervisor increments it)"),
    Register("HB_SEEN", "beats", "the heartbeat value last seen"),
    Register("HB_T", N, "when the heartbeat last changed (plus stall credit)"),
    Register("ENGINE_HB", "samples", "the engine's own heartbeat: +1 per sample"),
    Register("EVENT", "KernelEvent", "event of the last sample"),
    Register("WATCHDOG_NS", "ns", "watchdog on the supervisor heartbeat; 0 = off"),
    Register("RUNAWAY", C, "IDLE runaway bound; 0 = off"),
    Register("SOFT_MIN", C, "soft limit, low (widened for a recovery move)"),
    Register("SOFT_MAX", C, "soft limit, high (widened for a recovery move)"),
    Register("MAX_JUMP", C, "encoder jump bound per period; 0 = off"),
    Register("SETTLE_N", "samples", "identical readings that make a settle"),
    Register("SETTLE_TIMEOUT_NS", "ns", "settle time-out after a pulse end"),
    Register("MAX_PULSE_NS", "ns", "hard cap: output on for longer than this + T trips"),
    Register("LATE_BOUND_NS", "ns", "a pulse end later than this is late (not learned)"),
    Register("PID_MAX_NS", "ns", "a PID reference ends (PID_DONE) after this"),
    Register("GUARD_NS", "ns", "a pulse end this close after a sample is written first"),
    Register("PLANT_T", N, "compiled plant: time the plant was integrated to"),
    Register("RAW_L", "raw counts", "compiled plant: last raw 24-bit load counter"),
    Register("RAW_M", "raw counts", "compiled plant: last raw 24-bit motor counter"),
    Register("RING_HEAD", "rows", "sample ring: rows written (the engine advances it)"),
    Register("RING_TAIL", "rows", "sample ring: rows read (the reader advances it)"),
    Register("RING_DROPS", "rows", "sample ring: rows dropped on a full ring"),
    Register("RING_CAP", "rows", "sample ring capacity (power of 2); 0 = no stream"),
    Register("T_READ_PREV", N, "read time of the previous sample"),
    Register("ARM_T", N, "an armed pulse starts at the first sample at or after this"),
    Register("OVERRUNS", "samples", "samples whose deadline the engine's own work overran"),
    Register("OVERRUN_FLAG", "flag", "set by the loop: the deadline passed during its work"),
    Register("OVERRUN_LATE_SAMPLES", "samples", "overruns more than T late"),
    Register("HB_CREDIT", "ns", "engine stall credited to the heartbeat since the last one"),
    Register("POS_OFFSET", C, "added to the driver's load count (position.set); 0 = none"),
    Register("TRAVEL_CUT", C, "a pulse ends early once the load moved this far; 0 = off"),
    Register("CUT_Y0", C, "load position when the current pulse started"),
    Register("PULSE_CUT", "flag", "1: the current pulse was ended early by TRAVEL_CUT"),
    Register("HO_ACTIVE", "flag", "1: the PID phase is a hybrid's sample phase (hand-over)"),
    Register("HO_STALL_N", "samples", "hand-over: still samples needed in the band; 0 = off"),
    Register("HO_MAX_NS", "ns", "hand-over: the sample phase ends after this"),
    Register("HO_STILL", "samples", "hand-over: identical load readings in a row"),
    Register("ON_T", N, "when the output last went on (a move or a brake): the hard cap's clock"),
    Register("BRAKE_STAGE", "BrakeStage", "which edge of a plan is due at EDGE_T"),
    Register("BRAKE_NS", "ns", "length of the plan's braking pulse; 0 = no brake"),
    Register("BRAKE_GAP_NS", "ns", "from the move's end write to the brake's start"),
    Register("BRAKE_LEVEL", "sign", "+1 or -1: the brake's effort (opposite to the move's)"),
    Register("BRAKE_START", N, "when the brake's first write happened (-1: not yet)"),
    Register("MOVE_END", N, "when a plan's move-end write happened (-1: not yet)"),
    Register("BRAKE_EDGE_ERR", "ns", "largest edge error of a plan's move end and brake start"),
    Register("PLAN_DIR", "sign", "+1 or -1: the plan's move direction, outcome measured; 0 = off"),
    Register("PLAN_Y0", C, "the plan's y_i: excursions are measured from here"),
    Register("PLAN_PEAK", C, "furthest excursion past PLAN_Y0 in PLAN_DIR (>= 0)"),
    Register("PLAN_TROUGH", C, "least excursion since PLAN_PEAK was reached"),
)

SF_REGISTERS: tuple[Register, ...] = (
    Register("OUT", "effort", "effort the engine commands now (-1..1)"),
    Register("OUT_W", "effort", "effort last written to the driver"),
    Register("CUR", "A", "last current reading (NaN without current sense)"),
    Register("PLANT_EFFORT", "effort", "effort the compiled plant integrates with"),
    Register("TOL", C, "tolerance of the active move"),
    Register("ERR", C, "last error r - y"),
    Register("PID_EFFORT", "effort", "last effort of the sample-rate law"),
    Register("HO_BAND", C, "hand-over: |r - y| at or below this may hand over; 0 = off"),
    Register("EDGE_OUT", "effort", "what the edge due at EDGE_T writes (the hold, or a brake)"),
    Register("HOLD_EFFORT", "effort", "effort held while no pulse is on (clamped); 0 = none"),
    Register("HOLD_ASKED", "effort", "the hold the law asked for, before the clamp"),
    Register("HOLD_MAX", "effort", "engine.hold_max: |hold| clamp; 0 = holding off"),
)

#: the first histogram cell of ``si`` (the scalar cells must fit below it)
I_LAT_HIST = 128
SF_SIZE = 16

_STAMP_PREFIX = "# kernel cache stamp: "
_HERE = Path(__file__).resolve().parent
#: modules with disk-cached compiled code that read the layout (they carry the stamp), and
#: the files of the compiled callees each one's cached code takes in (numba links a
#: callee's machine code into its caller's cache entry, keyed on the caller's file
#: only): tick calls hist_add (edges.py) and pid_step (aicd/control/pid.py)
STAMPED: dict[str, tuple[str, ...]] = {
    "kernels.py": ("edges.py", "../control/pid.py"),
    "edges.py": (),
    "vloop.py": (),
}


def _source(name: str) -> str:
    """A stamped module's dependency text, without any stamp line (no circularity)."""
    text = (_HERE / name).read_text()
    return "".join(ln for ln in text.splitlines(True) if not ln.startswith(_STAMP_PREFIX))


def layout_hash() -> str:
    """A short hash of everything the generated layout contains."""
    text = render_layout(stamp=False)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def module_stamp(name: str) -> str:
    """The stamp of a stamped module: its layout and its compiled callees' sources."""
    h = hashlib.sha256(render_layout(stamp=False).encode())
    for dep in STAMPED[name]:
        h.update(dep.encode())
        h.update(_source(dep).encode())
    return h.hexdigest()[:12]


def render_layout(stamp: bool = True) -> str:
    """The source text of :mod:`aicd.engine.layout`."""
    if len(SI_REGISTERS) > I_LAT_HIST or len(SF_REGISTERS) > SF_SIZE:
        raise ValueError("the register table outgrew its array region")
    lines = [
        '"""Generated from aicd/engine/registers.py: do not edit (python -m',
        'aicd.engine.registers rewrites it). Indices of the kernel\'s register file."""',
        "",
        "from typing import Final",
        "",
    ]
    if stamp:
        lines += [f'LAYOUT_HASH: Final = "{layout_hash()}"', ""]
    for prefix, enum, rename in ENUM_PREFIXES:
        for member in enum:
            lines.append(f"{prefix}{rename.get(member.name, member.name)}: Final = {int(member)}")
        lines.append("")
    for i, reg in enumerate(SI_REGISTERS):
        lines.append(f"I_{reg.name}: Final = {i}  # [{reg.unit}] {reg.meaning}"[:99])
    lines += [f"SI_SCALARS: Final = {len(SI_REGISTERS)}", ""]
    for i, reg in enumerate(SF_REGISTERS):
        lines.append(f"F_{reg.name}: Final = {i}  # [{reg.unit}] {reg.meaning}"[:99])
    lines += [f"SF_SIZE: Final = {SF_SIZE}", f"I_LAT_HIST: Final = {I_LAT_HIST}", ""]
    lines.append("SI_NAMES: Final = (")
    lines += [f'    "{reg.name}",' for reg in SI_REGISTERS]
    lines += [")", "SF_NAMES: Final = ("]
    lines += [f'    "{reg.name}",' for reg in SF_REGISTERS]
    lines += [")", ""]
    return "\n".join(lines)


def stamp_line(name: str) -> str:
    return f"{_STAMP_PREFIX}{module_stamp(name)}"


def stale_stamps() -> list[str]:
    """The stamped modules whose stamp is not the current layout's and callees'."""
    return [
        name for name in STAMPED if stamp_line(name) not in (_HERE / name).read_text().splitlines()
    ]


def write_layout() -> None:
    (_HERE / "layout.py").write_text(render_layout())
    for name in STAMPED:
        want = stamp_line(name)
        path = _HERE / name
        lines = path.read_text().splitlines(keepends=True)
        for k, line in enumerate(lines):
            if line.startswith(_STAMP_PREFIX):
                lines[k] = want + "\n"
                break
        else:
            raise SystemExit(f"{path}: no '{_STAMP_PREFIX}' line to rewrite")
        path.write_text("".join(lines))


if __name__ == "__main__":
    write_layout()
    sys.exit(0)

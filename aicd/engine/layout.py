"""Generated from aicd/engine/registers.py: do not edit (python -m
aicd.engine.registers rewrites it). Indices of the kernel's register file."""

from typing import Final

LAYOUT_HASH: Final = "0b270efbf64b"

M_STARTING: Final = 0
M_IDLE: Final = 1
M_ARMED: Final = 2
M_PULSE: Final = 3
M_SETTLE: Final = 4
M_PID: Final = 5
M_FAULT: Final = 6
M_STOPPED: Final = 7
M_DISABLED: Final = 8

F_NONE: Final = 0
F_JUMP: Final = 1
F_WATCHDOG: Final = 2
F_SOFT_LIMIT: Final = 3
F_RUNAWAY: Final = 4
F_MAX_PULSE: Final = 5
F_DRIVER: Final = 6
F_EXCEPTION: Final = 7
F_SIGNAL: Final = 8

EV_NONE: Final = 0
EV_SETTLED: Final = 1
EV_SETTLE_TIMEOUT: Final = 2
EV_PID_DONE: Final = 3
EV_FAULT: Final = 4
EV_TIME: Final = 5
EV_SAMPLES: Final = 6
EV_HANDOVER: Final = 7

BS_NONE: Final = 0
BS_MOVE: Final = 1
BS_GAP: Final = 2
BS_BRAKE: Final = 3

I_MODE: Final = 0  # [Mode] the engine's mode
I_PERIOD: Final = 1  # [ns] sample period T
I_T_NEXT: Final = 2  # [ns (engine clock)] next scheduled sample time t_s = t_0 + k·T
I_T_SAMPLE: Final = 3  # [ns (engine clock)] scheduled time of the last sample
I_T_READ: Final = 4  # [ns (engine clock)] time the last sample was read
I_Y: Final = 5  # [counts] load position (driver count + POS_OFFSET)
I_YM: Final = 6  # [counts] motor position
I_Y_PREV: Final = 7  # [counts] load position of the previous sample
I_SAMPLES: Final = 8  # [samples] samples ticked
I_MISSED: Final = 9  # [samples] deadlines skipped (overrun policy: skip and count)
I_LATE_SAMPLES: Final = 10  # [samples] samples read more than T after their deadline
I_MAX_LATE: Final = 11  # [ns] largest wake-up lateness t_r - t_s
I_SUM_LATE: Final = 12  # [ns] sum of wake-up lateness
I_WRITES: Final = 13  # [writes] output writes to the driver
I_FIRST: Final = 14  # [flag] 1 until the first sample (no jump or watchdog check)
I_EDGE_T: Final = 15  # [ns (engine clock)] when the pulse-end 0 is due (NEVER: none pending)
I_EDGE_NOM: Final = 16  # [ns (engine clock)] nominal pulse end t_write + |p| (or the cut sample)
I_EDGE_ACT: Final = 17  # [ns (engine clock)] when the pulse-end 0 was written (-1: not yet)
I_PULSE_NS: Final = 18  # [ns] length |p| of the armed or running pulse
I_PULSE_LEVEL: Final = 19  # [sign] +1 or -1: the pulse's effort (±Vsat)
I_PULSE_START: Final = 20  # [ns (engine clock)] when the pulse's first write happened (-1: not yet
I_PULSE_LATE: Final = 21  # [flag] 1: the last pulse end came later than LATE_BOUND_NS
I_PULSE_ERR: Final = 22  # [ns] edge error of the last pulse, EDGE_ACT - EDGE_NOM
I_PULSES: Final = 23  # [pulses] pulses armed since start
I_LATE_PULSES: Final = 24  # [pulses] pulses whose end came late
I_EDGE_MAX_ERR: Final = 25  # [ns] largest pulse-end edge error
I_EDGE_COUNT: Final = 26  # [edges] pulse ends written
I_SETTLE_COUNT: Final = 27  # [samples] identical load readings in a row while settling
I_SETTLE_Y: Final = 28  # [counts] the load reading being counted while settling
I_SETTLE_DEADLINE: Final = 29  # [ns (engine clock)] settle gives up (SETTLE_TIMEOUT event) at this
I_REF: Final = 30  # [counts] reference r of the active move
I_T_REF: Final = 31  # [ns (engine clock)] sample at which the reference was applied
I_T_IN: Final = 32  # [ns (engine clock)] first sample of the last unbroken run with |r - y| <= tol
I_MOVE_ACTIVE: Final = 33  # [flag] 1 while a move's reference is in force
I_PID_DEADLINE: Final = 34  # [ns (engine clock)] unused (kept so that later cells keep their index
I_PID_LAST_T: Final = 35  # [ns (engine clock)] read time of the previous PID step (0: first step)
I_FAULT: Final = 36  # [Fault] why the engine tripped
I_FAULT_VALUE: Final = 37  # [per fault] the fault's value (counts, µs, see the event)
I_HOLD_Y: Final = 38  # [counts] IDLE: the held position the runaway check compares with
I_HOLD_ARMED: Final = 39  # [flag] 1: the runaway check is armed
I_HOLD_DEADLINE: Final = 40  # [ns (engine clock)] the runaway check arms at this time at the lates
I_HOLD_COUNT: Final = 41  # [samples] identical readings in a row before the hold arms
I_HB_SUP: Final = 42  # [beats] supervisor heartbeat cell (the supervisor increments it)
I_HB_SEEN: Final = 43  # [beats] the heartbeat value last seen
I_HB_T: Final = 44  # [ns (engine clock)] when the heartbeat last changed (plus stall credit)
I_ENGINE_HB: Final = 45  # [samples] the engine's own heartbeat: +1 per sample
I_EVENT: Final = 46  # [KernelEvent] event of the last sample
I_WATCHDOG_NS: Final = 47  # [ns] watchdog on the supervisor heartbeat; 0 = off
I_RUNAWAY: Final = 48  # [counts] IDLE runaway bound; 0 = off
I_SOFT_MIN: Final = 49  # [counts] soft limit, low (widened for a recovery move)
I_SOFT_MAX: Final = 50  # [counts] soft limit, high (widened for a recovery move)
I_MAX_JUMP: Final = 51  # [counts] encoder jump bound per period; 0 = off
I_SETTLE_N: Final = 52  # [samples] identical readings that make a settle
I_SETTLE_TIMEOUT_NS: Final = 53  # [ns] settle time-out after a pulse end
I_MAX_PULSE_NS: Final = 54  # [ns] hard cap: output on for longer than this + T trips
I_LATE_BOUND_NS: Final = 55  # [ns] a pulse end later than this is late (not learned)
I_PID_MAX_NS: Final = 56  # [ns] a PID reference ends (PID_DONE) after this
I_GUARD_NS: Final = 57  # [ns] a pulse end this close after a sample is written first
I_PLANT_T: Final = 58  # [ns (engine clock)] compiled plant: time the plant was integrated to
I_RAW_L: Final = 59  # [raw counts] compiled plant: last raw 24-bit load counter
I_RAW_M: Final = 60  # [raw counts] compiled plant: last raw 24-bit motor counter
I_RING_HEAD: Final = 61  # [rows] sample ring: rows written (the engine advances it)
I_RING_TAIL: Final = 62  # [rows] sample ring: rows read (the reader advances it)
I_RING_DROPS: Final = 63  # [rows] sample ring: rows dropped on a full ring
I_RING_CAP: Final = 64  # [rows] sample ring capacity (power of 2); 0 = no stream
I_T_READ_PREV: Final = 65  # [ns (engine clock)] read time of the previous sample
I_ARM_T: Final = 66  # [ns (engine clock)] an armed pulse starts at the first sample at or after th
I_OVERRUNS: Final = 67  # [samples] samples whose deadline the engine's own work overran
I_OVERRUN_FLAG: Final = 68  # [flag] set by the loop: the deadline passed during its work
I_OVERRUN_LATE_SAMPLES: Final = 69  # [samples] overruns more than T late
I_HB_CREDIT: Final = 70  # [ns] engine stall credited to the heartbeat since the last one
I_POS_OFFSET: Final = 71  # [counts] added to the driver's load count (position.set); 0 = none
I_TRAVEL_CUT: Final = 72  # [counts] a pulse ends early once the load moved this far; 0 = off
I_CUT_Y0: Final = 73  # [counts] load position when the current pulse started
I_PULSE_CUT: Final = 74  # [flag] 1: the current pulse was ended early by TRAVEL_CUT
I_HO_ACTIVE: Final = 75  # [flag] 1: the PID phase is a hybrid's sample phase (hand-over)
I_HO_STALL_N: Final = 76  # [samples] hand-over: still samples needed in the band; 0 = off
I_HO_MAX_NS: Final = 77  # [ns] hand-over: the sample phase ends after this
I_HO_STILL: Final = 78  # [samples] hand-over: identical load readings in a row
I_ON_T: Final = 79  # [ns (engine clock)] when the output last went on (a move or a brake): the har
I_BRAKE_STAGE: Final = 80  # [BrakeStage] which edge of a plan is due at EDGE_T
I_BRAKE_NS: Final = 81  # [ns] length of the plan's braking pulse; 0 = no brake
I_BRAKE_GAP_NS: Final = 82  # [ns] from the move's end write to the brake's start
I_BRAKE_LEVEL: Final = 83  # [sign] +1 or -1: the brake's effort (opposite to the move's)
I_BRAKE_START: Final = 84  # [ns (engine clock)] when the brake's first write happened (-1: not yet
I_MOVE_END: Final = 85  # [ns (engine clock)] when a plan's move-end write happened (-1: not yet)
I_BRAKE_EDGE_ERR: Final = 86  # [ns] largest edge error of a plan's move end and brake start
I_PLAN_DIR: Final = 87  # [sign] +1 or -1: the plan's move direction, outcome measured; 0 = off
I_PLAN_Y0: Final = 88  # [counts] the plan's y_i: excursions are measured from here
I_PLAN_PEAK: Final = 89  # [counts] furthest excursion past PLAN_Y0 in PLAN_DIR (>= 0)
I_PLAN_TROUGH: Final = 90  # [counts] least excursion since PLAN_PEAK was reached
SI_SCALARS: Final = 91

F_OUT: Final = 0  # [effort] effort the engine commands now (-1..1)
F_OUT_W: Final = 1  # [effort] effort last written to the driver
F_CUR: Final = 2  # [A] last current reading (NaN without current sense)
F_PLANT_EFFORT: Final = 3  # [effort] effort the compiled plant integrates with
F_TOL: Final = 4  # [counts] tolerance of the active move
F_ERR: Final = 5  # [counts] last error r - y
F_PID_EFFORT: Final = 6  # [effort] last effort of the sample-rate law
F_HO_BAND: Final = 7  # [counts] hand-over: |r - y| at or below this may hand over; 0 = off
F_EDGE_OUT: Final = 8  # [effort] what the edge due at EDGE_T writes (the hold, or a brake)
F_HOLD_EFFORT: Final = 9  # [effort] effort held while no pulse is on (clamped); 0 = none
F_HOLD_ASKED: Final = 10  # [effort] the hold the law asked for, before the clamp
F_HOLD_MAX: Final = 11  # [effort] engine.hold_max: |hold| clamp; 0 = holding off
SF_SIZE: Final = 16
I_LAT_HIST: Final = 128

SI_NAMES: Final = (
    "MODE",
    "PERIOD",
    "T_NEXT",
    "T_SAMPLE",
    "T_READ",
    "Y",
    "YM",
    "Y_PREV",
    "SAMPLES",
    "MISSED",
    "LATE_SAMPLES",
    "MAX_LATE",
    "SUM_LATE",
    "WRITES",
    "FIRST",
    "EDGE_T",
    "EDGE_NOM",
    "EDGE_ACT",
    "PULSE_NS",
    "PULSE_LEVEL",
    "PULSE_START",
    "PULSE_LATE",
    "PULSE_ERR",
    "PULSES",
    "LATE_PULSES",
    "EDGE_MAX_ERR",
    "EDGE_COUNT",
    "SETTLE_COUNT",
    "SETTLE_Y",
    "SETTLE_DEADLINE",
    "REF",
    "T_REF",
    "T_IN",
    "MOVE_ACTIVE",
    "PID_DEADLINE",
    "PID_LAST_T",
    "FAULT",
    "FAULT_VALUE",
    "HOLD_Y",
    "HOLD_ARMED",
    "HOLD_DEADLINE",
    "HOLD_COUNT",
    "HB_SUP",
    "HB_SEEN",
    "HB_T",
    "ENGINE_HB",
    "EVENT",
    "WATCHDOG_NS",
    "RUNAWAY",
    "SOFT_MIN",
    "SOFT_MAX",
    "MAX_JUMP",
    "SETTLE_N",
    "SETTLE_TIMEOUT_NS",
    "MAX_PULSE_NS",
    "LATE_BOUND_NS",
    "PID_MAX_NS",
    "GUARD_NS",
    "PLANT_T",
    "RAW_L",
    "RAW_M",
    "RING_HEAD",
    "RING_TAIL",
    "RING_DROPS",
    "RING_CAP",
    "T_READ_PREV",
    "ARM_T",
    "OVERRUNS",
    "OVERRUN_FLAG",
    "OVERRUN_LATE_SAMPLES",
    "HB_CREDIT",
    "POS_OFFSET",
    "TRAVEL_CUT",
    "CUT_Y0",
    "PULSE_CUT",
    "HO_ACTIVE",
    "HO_STALL_N",
    "HO_MAX_NS",
    "HO_STILL",
    "ON_T",
    "BRAKE_STAGE",
    "BRAKE_NS",
    "BRAKE_GAP_NS",
    "BRAKE_LEVEL",
    "BRAKE_START",
    "MOVE_END",
    "BRAKE_EDGE_ERR",
    "PLAN_DIR",
    "PLAN_Y0",
    "PLAN_PEAK",
    "PLAN_TROUGH",
)
SF_NAMES: Final = (
    "OUT",
    "OUT_W",
    "CUR",
    "PLANT_EFFORT",
    "TOL",
    "ERR",
    "PID_EFFORT",
    "HO_BAND",
    "EDGE_OUT",
    "HOLD_EFFORT",
    "HOLD_ASKED",
    "HOLD_MAX",
)

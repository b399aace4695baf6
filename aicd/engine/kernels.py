# ruff: noqa: F405  (the register names come from the generated aicd.engine.layout)
"""The per-sample engine logic as numba kernels on state arrays ("tick" kernels).

One implementation serves both time bases: the real-time loop (Python, one iteration
per sample) calls :func:`tick`, :func:`mark_write` and :func:`mark_edge` once per sample;
the virtual-time loop :func:`run_virtual` calls the very same kernels in compiled code
together with the simulated plant's ``plant_advance``/``plant_read`` and returns to
Python only at events (settle, settle time-out, PID done, fault, time limit).

State lives in two arrays (in shared memory when the engine is its own process, so the
supervisor reads status without asking): ``si`` (int64, layout ``I_*``, times in ns on
the engine clock, positions in load counts) and ``sf`` (float64, layout ``F_*``).
The lateness and pulse-edge histograms are regions of ``si``.

One sample, in order (the loop's part, then :func:`tick`)::

    t_s  = si[I_T_NEXT]                      scheduled sample time   t_s = t_0 + k·T
    if edge pending and t_edge <= t_s + guard:            guard: 10 µs real time, 0 virtual
        wait until t_edge; write 0; mark_edge            (a pulse end just after a sample
                                                          is not delayed by the read)
    wait until t_s; t_r = now; read (y, y_m, i)           lateness = t_r - t_s
    tick(t_r, y, y_m, i)                                  safety, settle, PID, pulse start
    if the output changed: write it; mark_write           (a pulse starts here: its end is
                                                          t_edge = t_write + |p|)
    if t_edge < t_s + T: wait until t_edge; write 0; mark_edge   (sub-sample pulse end)
    next deadline t_s + T; if now >= t_s + 2T the missed deadlines are skipped and
    counted (overrun policy: skip and count, never catch up)

tick(t_r, y, y_m, i), with the mode in ``si[I_MODE]``:

* statistics: wake-up lateness ``t_r - t_s`` into a 100 ns histogram; late if > T.
  A sample whose deadline passed while the loop handled an event or a command (the
  loop sets ``OVERRUN_FLAG``) is also an *overrun* (``OVERRUNS``; those more than T
  late: ``OVERRUN_LATE_SAMPLES``): the engine's own Python work, not a late wake-up,
  made it late.
* safety (any mode but FAULT), last check that trips wins, output forced to 0 at once:
  encoder jump ``|y - y_prev| > max_jump·(n+1)`` after ``n`` whole periods since the
  previous read (0 = off); watchdog: supervisor heartbeat cell unchanged for
  ``watchdog`` ns (0 = off) of the engine's running time: a gap between two reads longer
  than 2 T (the engine was not running) is credited, ``gap - 2 T``, up to ``watchdog`` ns
  per heartbeat (``HB_CREDIT``), so it trips after ``watchdog`` ns of running and at the
  latest ``2 watchdog`` ns of wall time after the last heartbeat; soft limits when not
  IDLE; runaway in IDLE: ``|y - y_hold| > runaway`` once the hold is armed (armed when
  the axis has been still for ``settle_samples`` samples or ``settle_timeout`` after the
  output went to 0);
  hard pulse cap: output on for longer than ``max_pulse + T``.
* ARMED: from the first sample at or after ``ARM_T`` (the decision's sample plus
  ``pulse_lead_samples`` periods, so that the Python work of the decision never delays
  the pulse's own samples), output ``sgn(p)`` (effort ±1 = ±Vsat) — or, for
  ``|p| = 0``, straight to SETTLE.
* PULSE: once the end edge was written: edge error ``t_write_off - t_edge``; late when
  it exceeds ``late_bound``; → SETTLE. With ``TRAVEL_CUT > 0`` (training pulses near a
  soft limit), the edge moves to this sample once ``|y - y_start| >= TRAVEL_CUT``
  (``PULSE_CUT = 1``).
* position: every load reading is ``driver count + POS_OFFSET`` (``aicctl position
  set``; the virtual loop unwraps the raw count against ``Y - POS_OFFSET``).
* DISABLED (the operator's ``disable``): as IDLE without the runaway and soft-limit
  checks (the driver is INACTIVE: nothing writes).
* SETTLE: count identical load readings; ``settle_samples`` of them → SETTLED event;
  ``settle_timeout`` after the edge → SETTLE_TIMEOUT event. → IDLE.
* PID: ``e = r - y``, ``dt = (t_r - t_r,prev)`` s, ``u = pid_step(e, dt)``; after
  ``pid_max`` ns from the reference → PID_DONE, output 0, → IDLE.
  A hybrid's sample phase (``HO_ACTIVE = 1``) has no PID_DONE; before the step, the
  hand-over rule: ``HO_STILL`` = identical load readings in a row (0 after a change);
  hand over when ``t_s - t_ref >= HO_MAX_NS``, or ``HO_BAND > 0`` and
  ``|r - y| <= HO_BAND`` and (``HO_STALL_N = 0`` or ``HO_STILL >= HO_STALL_N``): output
  0 at this sample, → SETTLE (from ``t_s``), HANDOVER event; no step this sample.
* while a move is active: ``t_in`` = first sample of the last unbroken run with
  ``|r - y| <= tol`` (settling time = ``t_in - t_ref``); -1 while outside.
* the sample ``(t_r s, y, y_m, i, output, mode)`` is pushed to the sample ring (dropped
  and counted when the ring is full; never blocks).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

from aicd.control.pid import pid_step
from aicd.engine.edges import (  # re-exported: the kernels' whole surface is K.*
    EDGE_BINS as EDGE_BINS,
)
from aicd.engine.edges import HIST_BIN_NS as HIST_BIN_NS
from aicd.engine.edges import I_EDGE_HIST as I_EDGE_HIST
from aicd.engine.edges import LAT_BINS as LAT_BINS
from aicd.engine.edges import NEVER as NEVER
from aicd.engine.edges import SI_SIZE as SI_SIZE
from aicd.engine.edges import edge_hist as edge_hist
from aicd.engine.edges import hist_add as hist_add
from aicd.engine.edges import lateness_hist as lateness_hist
from aicd.engine.edges import mark_edge as mark_edge
from aicd.engine.edges import mark_write as mark_write
from aicd.engine.edges import percentile_from_hist as percentile_from_hist
from aicd.engine.edges import schedule_next as schedule_next
from aicd.engine.edges import unwrap24 as unwrap24
from aicd.engine.layout import *  # noqa: F403  (re-exported: K.I_*, K.F_*, K.M_*, K.EV_*)
from aicd.engine.registers import Fault, Mode
from aicd.jit import kernel

# kernel cache stamp: e2a6679144e8

IArray = npt.NDArray[np.int64]
FArray = npt.NDArray[np.float64]

MODE_NAMES = tuple(m.name.lower() for m in Mode)
FAULT_NAMES = tuple(f.name.lower() for f in Fault)

SAMPLE_WIDTH = 6


def new_state(period_ns: int) -> tuple[IArray, FArray]:
    si = np.zeros(SI_SIZE, dtype=np.int64)
    sf = np.zeros(SF_SIZE, dtype=np.float64)
    init_state(si, sf, period_ns)
    return si, sf


def init_state(si: IArray, sf: FArray, period_ns: int) -> None:
    si[:] = 0
    sf[:] = 0.0
    si[I_PERIOD] = period_ns
    si[I_MODE] = M_STARTING
    si[I_EDGE_T] = NEVER
    si[I_T_IN] = -1
    si[I_FIRST] = 1
    si[I_HOLD_ARMED] = 0
    si[I_HOLD_DEADLINE] = NEVER
    sf[F_CUR] = np.nan


@njit(cache=True, inline="always")
def enter_idle(si: IArray, t_s: int, still: bool) -> None:
    """Enter IDLE holding the position now; ``still``: the runaway check arms at once
    (else after ``settle_samples`` still samples or ``settle_timeout`` from ``t_s``)."""
    si[I_MODE] = M_IDLE
    si[I_HOLD_Y] = si[I_Y]
    si[I_HOLD_COUNT] = 1
    if still:
        si[I_HOLD_ARMED] = 1
        si[I_HOLD_DEADLINE] = NEVER
    else:
        si[I_HOLD_ARMED] = 0
        si[I_HOLD_DEADLINE] = t_s + si[I_SETTLE_TIMEOUT_NS]


@njit(cache=True, inline="always")
def _hand_over_now(si: IArray, sf: FArray, t_s: int, y: int, y_prev: int) -> bool:
    """The hand-over rule (protocols.HandOver) at this sample: the load is within
    ``HO_BAND`` of the reference and has not moved for ``HO_STALL_N`` samples, or the
    phase has run ``HO_MAX_NS``. Counts the still samples (``HO_STILL``)."""
    if y == y_prev:
        si[I_HO_STILL] += 1
    else:
        si[I_HO_STILL] = 0
    if t_s - si[I_T_REF] >= si[I_HO_MAX_NS]:
        return True
    band = sf[F_HO_BAND]
    if band <= 0.0 or abs(si[I_REF] - y) > band:
        return False
    return bool(si[I_HO_STALL_N] == 0 or si[I_HO_STILL] >= si[I_HO_STALL_N])


@njit(cache=True, inline="always")
def enter_settle(si: IArray, y: int, deadline_ns: int) -> None:
    """Count identical load readings from ``y`` until ``deadline_ns`` (settle_timeout)."""
    si[I_MODE] = M_SETTLE
    si[I_SETTLE_COUNT] = 1
    si[I_SETTLE_Y] = y
    si[I_SETTLE_DEADLINE] = deadline_ns


@kernel()
def trip(si: IArray, sf: FArray, code: int, value: int) -> None:
    """Force the output to zero and enter FAULT (the loop writes the 0 at once)."""
    if si[I_MODE] == M_FAULT:
        return
    si[I_MODE] = M_FAULT
    si[I_FAULT] = code
    si[I_FAULT_VALUE] = value
    si[I_EDGE_T] = NEVER
    si[I_BRAKE_STAGE] = BS_NONE
    sf[F_OUT] = 0.0
    sf[F_EDGE_OUT] = 0.0
    sf[F_HOLD_EFFORT] = 0.0
    sf[F_HOLD_ASKED] = 0.0


@kernel()
def tick(
    si: IArray,
    sf: FArray,
    ring: FArray,
    pid_s: FArray,
    pid_p: FArray,
    t_r: int,
    y: int,
    ym: int,
    cur: float,
) -> int:
    """One sample's decisions (see the module header). Returns the event code."""
    period = si[I_PERIOD]
    t_s = si[I_T_NEXT]
    late = t_r - t_s
    si[I_SAMPLES] += 1
    si[I_SUM_LATE] += late
    if late > si[I_MAX_LATE]:
        si[I_MAX_LATE] = late
    if late > period:
        si[I_LATE_SAMPLES] += 1
    if late == 0:
        si[I_LAT_HIST] += 1  # virtual time: always on time (skips a division)
    else:
        hist_add(si, I_LAT_HIST, LAT_BINS, late)
    if si[I_OVERRUN_FLAG] != 0:
        # the deadline had passed before the loop began to wait: the engine's own work
        # (an event's Python, a slow read) overran it; counted as well as lateness
        si[I_OVERRUN_FLAG] = 0
        si[I_OVERRUNS] += 1
        if late > period:
            si[I_OVERRUN_LATE_SAMPLES] += 1

    first = si[I_FIRST] != 0
    si[I_FIRST] = 0
    y = y + si[I_POS_OFFSET]
    y_prev = si[I_Y]
    si[I_Y_PREV] = y_prev
    si[I_Y] = y
    si[I_YM] = ym
    sf[F_CUR] = cur
    si[I_T_SAMPLE] = t_s
    si[I_T_READ_PREV] = si[I_T_READ]
    si[I_T_READ] = t_r
    si[I_ENGINE_HB] += 1
    ev = EV_NONE
    mode = si[I_MODE]

    if mode != M_FAULT and mode != M_STOPPED:
        fault = F_NONE
        value = 0
        # watchdog on the supervisor's heartbeat cell
        hb = si[I_HB_SUP]
        wd = si[I_WATCHDOG_NS]
        if first or hb != si[I_HB_SEEN]:
            si[I_HB_SEEN] = hb
            si[I_HB_T] = t_s
            si[I_HB_CREDIT] = 0
        elif wd > 0:
            # a stretch in which the engine itself did not run (a host stall of the whole
            # guest) stopped the supervisor too: do not count it against the heartbeat,
            # but credit at most wd per heartbeat, so a dead supervisor trips within
            # 2 * wd of wall time whatever the host does
            stalled = t_r - si[I_T_READ_PREV] - 2 * period
            if stalled > 0:
                credit = min(stalled, wd - si[I_HB_CREDIT])
                if credit > 0:
                    si[I_HB_T] += credit
                    si[I_HB_CREDIT] += credit
            if t_s - si[I_HB_T] > wd:
                fault = F_WATCHDOG
                value = (t_s - si[I_HB_T] + si[I_HB_CREDIT]) // 1000
        mj = si[I_MAX_JUMP]
        if mj > 0 and not first:
            # the bound is per period: a stall of n periods allows n+1 times the change
            mj = mj * ((t_r - si[I_T_READ_PREV]) // period + 1)
        if not first and mj > 0 and abs(y - y_prev) > mj:
            fault = F_JUMP
            value = y - y_prev
        # idle with a hold on (a HoldingLaw's effort) drives the axis: limits apply
        if (
            (mode != M_IDLE or sf[F_OUT] != 0.0)
            and mode != M_STARTING
            and mode != M_DISABLED
            and (y < si[I_SOFT_MIN] or y > si[I_SOFT_MAX])
        ):
            fault = F_SOFT_LIMIT
            value = y
        if mode == M_IDLE and si[I_RUNAWAY] > 0:
            # a hold on (sf[F_OUT] != 0) must keep the load where idle began: armed at once
            if si[I_HOLD_ARMED] != 0 or sf[F_OUT] != 0.0:
                if abs(y - si[I_HOLD_Y]) > si[I_RUNAWAY]:
                    fault = F_RUNAWAY
                    value = y - si[I_HOLD_Y]
            else:
                if y == si[I_HOLD_Y]:
                    si[I_HOLD_COUNT] += 1
                else:
                    si[I_HOLD_Y] = y
                    si[I_HOLD_COUNT] = 1
                if si[I_HOLD_COUNT] >= si[I_SETTLE_N] or t_s >= si[I_HOLD_DEADLINE]:
                    si[I_HOLD_ARMED] = 1
                    si[I_HOLD_Y] = y
        if (
            mode == M_PULSE
            and si[I_PULSE_START] >= 0
            and si[I_EDGE_ACT] < 0
            and si[I_BRAKE_STAGE] != BS_GAP
            and t_s - si[I_ON_T] > si[I_MAX_PULSE_NS] + period
        ):
            fault = F_MAX_PULSE
            value = (t_s - si[I_ON_T]) // 1000
        if si[I_PLAN_DIR] != 0 and M_ARMED <= mode <= M_SETTLE:  # (ARMED, PULSE, SETTLE)
            # a plan's outcome: the furthest excursion in the move's direction, and the
            # least one since (reversal = peak - trough)
            d = (y - si[I_PLAN_Y0]) * si[I_PLAN_DIR]
            if d > si[I_PLAN_PEAK]:
                si[I_PLAN_PEAK] = d
                si[I_PLAN_TROUGH] = d
            elif d < si[I_PLAN_TROUGH]:
                si[I_PLAN_TROUGH] = d

        if fault != F_NONE:
            trip(si, sf, fault, value)
            ev = EV_FAULT
        elif mode == M_ARMED and t_s < si[I_ARM_T]:
            pass  # the pulse starts at the first sample at or after ARM_T
        elif mode == M_ARMED:
            if si[I_PULSE_NS] <= 0:
                si[I_EDGE_ACT] = t_s
                si[I_EDGE_NOM] = t_s
                si[I_PULSE_START] = t_s
                si[I_PULSE_ERR] = 0
                si[I_PULSE_LATE] = 0
                enter_settle(si, y, t_s + si[I_SETTLE_TIMEOUT_NS])
            else:
                sf[F_OUT] = float(si[I_PULSE_LEVEL])
                si[I_PULSE_START] = -1  # set by mark_write
                si[I_EDGE_ACT] = -1  # set by mark_edge
                si[I_CUT_Y0] = y
                si[I_PULSE_CUT] = 0
                si[I_MODE] = M_PULSE
        elif mode == M_PULSE:
            cut = si[I_TRAVEL_CUT]
            if (
                cut > 0
                and si[I_EDGE_ACT] < 0
                and si[I_BRAKE_STAGE] != BS_GAP
                and si[I_EDGE_T] > t_r
                and abs(y - si[I_CUT_Y0]) >= cut
            ):
                # the load has gone as far as it may under power: end the pulse now (the
                # loop writes the zero this sample); it is not late, it was cut
                si[I_EDGE_T] = t_r
                si[I_EDGE_NOM] = t_r
                si[I_PULSE_CUT] = 1
            if si[I_EDGE_ACT] >= 0:  # the last edge (a plan's: the brake's end) is written
                err = si[I_EDGE_ACT] - si[I_EDGE_NOM]
                if si[I_BRAKE_NS] > 0 and si[I_BRAKE_EDGE_ERR] > err:
                    err = si[I_BRAKE_EDGE_ERR]
                si[I_PULSE_ERR] = err
                si[I_PULSE_LATE] = 1 if err > si[I_LATE_BOUND_NS] else 0
                si[I_LATE_PULSES] += si[I_PULSE_LATE]
                enter_settle(si, y, si[I_EDGE_ACT] + si[I_SETTLE_TIMEOUT_NS])
        elif mode == M_SETTLE:
            if y == si[I_SETTLE_Y]:
                si[I_SETTLE_COUNT] += 1
            else:
                si[I_SETTLE_Y] = y
                si[I_SETTLE_COUNT] = 1
            if si[I_SETTLE_COUNT] >= si[I_SETTLE_N]:
                ev = EV_SETTLED
                enter_idle(si, t_s, True)
            elif t_s >= si[I_SETTLE_DEADLINE]:
                ev = EV_SETTLE_TIMEOUT
                enter_idle(si, t_s, False)
        elif mode == M_PID and si[I_HO_ACTIVE] != 0 and _hand_over_now(si, sf, t_s, y, y_prev):
            # a hybrid's sample phase ends here: zero now, the impulse phase starts with a
            # settle, like any pulse
            ev = EV_HANDOVER
            sf[F_OUT] = 0.0
            si[I_HO_ACTIVE] = 0
            enter_settle(si, y, t_s + si[I_SETTLE_TIMEOUT_NS])
        elif mode == M_PID:
            last = si[I_PID_LAST_T]
            dt_ns = t_r - last if last > 0 else period
            if dt_ns <= 0:
                dt_ns = period
            si[I_PID_LAST_T] = t_r
            e = float(si[I_REF] - y)
            u = pid_step(pid_s, pid_p, e, dt_ns * 1e-9)
            sf[F_PID_EFFORT] = u
            sf[F_OUT] = u
            if si[I_HO_ACTIVE] == 0 and t_s - si[I_T_REF] >= si[I_PID_MAX_NS]:
                ev = EV_PID_DONE
                sf[F_OUT] = 0.0
                enter_idle(si, t_s, False)

        if si[I_MOVE_ACTIVE] != 0:
            err_now = si[I_REF] - y
            sf[F_ERR] = float(err_now)
            if abs(err_now) > sf[F_TOL]:
                si[I_T_IN] = -1
            elif si[I_T_IN] < 0:
                si[I_T_IN] = t_s

    # the sample stream
    head = si[I_RING_HEAD]
    cap = si[I_RING_CAP]
    if cap > 0:
        if head - si[I_RING_TAIL] >= cap:
            si[I_RING_DROPS] += 1
        else:
            row = head & (cap - 1)
            ring[row, 0] = t_r * 1e-9
            ring[row, 1] = float(y)
            ring[row, 2] = float(ym)
            ring[row, 3] = cur
            ring[row, 4] = sf[F_OUT]
            ring[row, 5] = float(si[I_MODE])
            si[I_RING_HEAD] = head + 1
    si[I_EVENT] = ev
    return ev

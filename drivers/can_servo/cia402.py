"""CiA 402 drive state machine: statusword decoding and a non-blocking stepper.

Statusword -> state (mask, value), as canopen ``State402``::

    NOT READY TO SWITCH ON 0x4F/0x00   SWITCH ON DISABLED 0x4F/0x40
    READY TO SWITCH ON     0x6F/0x21   SWITCHED ON        0x6F/0x23
    OPERATION ENABLED      0x6F/0x27   QUICK STOP ACTIVE  0x6F/0x07
    FAULT REACTION ACTIVE  0x4F/0x0F   FAULT              0x4F/0x08

Controlword commands: shutdown 0x06, switch on 0x07, enable operation 0x0F, disable voltage
0x00, quick stop 0x02, fault reset = rising edge of bit 7 (0x00 then 0x80).

:class:`Stepper` (unlike canopen's blocking ``BaseNode402.state`` setter, which polls with
0.4 s per step) never waits: ``step(statusword)`` is called once per cycle (one fresh
statusword, i.e. one SYNC period) and returns the controlword for that cycle, the one command
of the single transition that leads from the current state towards the target::

    target OPERATION ENABLED:  SOD -> 0x06 -> RTSO -> 0x07 -> SO -> 0x0F -> OE
                               QSA -> 0x00 (-> SOD), FAULT -> reset (if allowed),
                               NRTSO / FRA -> wait (the drive moves by itself)
    target SWITCH ON DISABLED: RTSO / SO / OE / QSA -> 0x00, FAULT -> reset (if allowed)

``cycles`` counts the steps since ``request``; past ``timeout_cycles`` without reaching the
target, ``step`` raises :class:`StateTimeout`; a FAULT that may not be reset raises
:class:`DriveFaultState`. The stepper has no I/O and no clock.
"""

from __future__ import annotations

import enum
from typing import Any


class State(enum.Enum):
    NOT_READY_TO_SWITCH_ON = "NOT READY TO SWITCH ON"
    SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
    READY_TO_SWITCH_ON = "READY TO SWITCH ON"
    SWITCHED_ON = "SWITCHED ON"
    OPERATION_ENABLED = "OPERATION ENABLED"
    QUICK_STOP_ACTIVE = "QUICK STOP ACTIVE"
    FAULT_REACTION_ACTIVE = "FAULT REACTION ACTIVE"
    FAULT = "FAULT"


_DECODE = (
    (0x6F, 0x27, State.OPERATION_ENABLED),
    (0x6F, 0x23, State.SWITCHED_ON),
    (0x6F, 0x21, State.READY_TO_SWITCH_ON),
    (0x6F, 0x07, State.QUICK_STOP_ACTIVE),
    (0x4F, 0x40, State.SWITCH_ON_DISABLED),
    (0x4F, 0x0F, State.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, State.FAULT),
    (0x4F, 0x00, State.NOT_READY_TO_SWITCH_ON),
)

#: the statusword low bits each state shows (what the simulated drive sends)
STATUSWORD = {
    State.NOT_READY_TO_SWITCH_ON: 0x00,
    State.SWITCH_ON_DISABLED: 0x40,
    State.READY_TO_SWITCH_ON: 0x21,
    State.SWITCHED_ON: 0x23,
    State.OPERATION_ENABLED: 0x27,
    State.QUICK_STOP_ACTIVE: 0x07,
    State.FAULT_REACTION_ACTIVE: 0x0F,
    State.FAULT: 0x08,
}

CW_SHUTDOWN = 0x06
CW_SWITCH_ON = 0x07
CW_ENABLE_OPERATION = 0x0F
CW_DISABLE_VOLTAGE = 0x00
CW_QUICK_STOP = 0x02
CW_FAULT_RESET = 0x80

SW_FAULT = 0x0008
SW_WARNING = 0x0080


def decode(statusword: int) -> State | None:
    """The CiA 402 state a statusword shows; None for a pattern no state has."""
    for mask, value, state in _DECODE:
        if statusword & mask == value:
            return state
    return None


class StepperError(RuntimeError):
    pass


class StateTimeout(StepperError):
    """The target state was not reached within ``timeout_cycles``."""


class DriveFaultState(StepperError):
    """The drive is in FAULT and the stepper may not reset it."""


class Stepper:
    """One CiA 402 transition per ``step``; timeouts in cycles. No I/O, no waiting."""

    TARGETS = (State.OPERATION_ENABLED, State.SWITCH_ON_DISABLED)

    def __init__(self, timeout_cycles: int = 100, allow_fault_reset: bool = False) -> None:
        if timeout_cycles < 1:
            raise ValueError(f"timeout_cycles {timeout_cycles} (expected >= 1)")
        self.timeout_cycles = timeout_cycles
        self.allow_fault_reset = allow_fault_reset
        self.target: State | None = None
        self.cycles = 0
        self.last_state: State | None = None
        self.last_cw = CW_DISABLE_VOLTAGE
        self.path: list[str] = []

    def request(self, target: State) -> None:
        if target not in self.TARGETS:
            raise ValueError(
                f"target {target.value} (expected one of OPERATION ENABLED, SWITCH ON DISABLED)"
            )
        self.target = target
        self.cycles = 0
        self.path = []

    @property
    def done(self) -> bool:
        return self.target is not None and self.last_state is self.target

    def step(self, statusword: int) -> int | None:
        """Controlword for this cycle (None: nothing to send, the target is reached)."""
        if self.target is None:
            raise StepperError("step() before request()")
        state = decode(statusword)
        self.last_state = state
        if state is not None and (not self.path or self.path[-1] != state.value):
            self.path.append(state.value)
        if state is self.target:
            return None
        self.cycles += 1
        if self.cycles > self.timeout_cycles:
            shown = state.value if state else f"statusword 0x{statusword:04X}"
            raise StateTimeout(
                f"CiA 402: {self.target.value} not reached in {self.timeout_cycles} cycles; "
                f"the drive shows {shown} (path: {' -> '.join(self.path)})"
            )
        cw = self._command(state)
        if cw is not None:
            self.last_cw = cw
        return cw

    def _command(self, state: State | None) -> int | None:
        if state is State.FAULT:
            if not self.allow_fault_reset:
                raise DriveFaultState(
                    "CiA 402: the drive is in FAULT; reset it (or allow auto_fault_reset)"
                )
            return CW_DISABLE_VOLTAGE if self.last_cw & CW_FAULT_RESET else CW_FAULT_RESET
        if state in (None, State.NOT_READY_TO_SWITCH_ON, State.FAULT_REACTION_ACTIVE):
            return None  # the drive moves on by itself
        if self.target is State.SWITCH_ON_DISABLED:
            return CW_DISABLE_VOLTAGE
        return {
            State.SWITCH_ON_DISABLED: CW_SHUTDOWN,
            State.READY_TO_SWITCH_ON: CW_SWITCH_ON,
            State.SWITCHED_ON: CW_ENABLE_OPERATION,
            State.QUICK_STOP_ACTIVE: CW_DISABLE_VOLTAGE,
        }.get(state)

    def status(self) -> dict[str, Any]:
        return {
            "target": self.target.value if self.target else None,
            "state": self.last_state.value if self.last_state else None,
            "cycles": self.cycles,
            "last_controlword": self.last_cw,
            "path": list(self.path),
        }

"""The non-blocking CiA 402 stepper: decoding, paths, timeouts in cycles, fault reset edge."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.can_servo.cia402 import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    STATUSWORD,
    DriveFaultState,
    State,
    StateTimeout,
    Stepper,
    StepperError,
    decode,
)


def test_decode_every_state_and_ignore_unrelated_bits():
    for state, sw in STATUSWORD.items():
        assert decode(sw) is state
        assert decode(sw | 0x0210) is state  # voltage enabled, remote
    assert decode(0x0001) is None


def test_path_to_operation_enabled_one_transition_per_cycle():
    s = Stepper(timeout_cycles=10)
    s.request(State.OPERATION_ENABLED)
    assert s.step(0x40) == CW_SHUTDOWN
    assert s.step(0x21) == CW_SWITCH_ON
    assert s.step(0x23) == CW_ENABLE_OPERATION
    assert s.step(0x27) is None and s.done
    assert s.path == [
        "SWITCH ON DISABLED",
        "READY TO SWITCH ON",
        "SWITCHED ON",
        "OPERATION ENABLED",
    ]


def test_back_to_switch_on_disabled():
    s = Stepper()
    s.request(State.SWITCH_ON_DISABLED)
    assert s.step(0x27) == CW_DISABLE_VOLTAGE
    assert s.step(0x07) == CW_DISABLE_VOLTAGE  # from quick stop active too
    assert s.step(0x40) is None


def test_timeout_is_counted_in_cycles():
    s = Stepper(timeout_cycles=3)
    s.request(State.OPERATION_ENABLED)
    for _ in range(3):
        assert s.step(0x40) == CW_SHUTDOWN  # the drive never follows
    with pytest.raises(StateTimeout, match=r"not reached in 3 cycles.*SWITCH ON DISABLED"):
        s.step(0x40)


def test_waits_while_the_drive_moves_by_itself():
    s = Stepper()
    s.request(State.OPERATION_ENABLED)
    assert s.step(0x00) is None  # NOT READY TO SWITCH ON
    assert s.step(0x0F) is None  # FAULT REACTION ACTIVE
    assert not s.done


def test_fault_needs_permission_and_a_rising_edge():
    s = Stepper()
    s.request(State.OPERATION_ENABLED)
    with pytest.raises(DriveFaultState, match="FAULT"):
        s.step(0x08)
    r = Stepper(allow_fault_reset=True)
    r.request(State.OPERATION_ENABLED)
    assert r.step(0x08) == CW_FAULT_RESET
    assert r.step(0x08) == CW_DISABLE_VOLTAGE  # bit 7 low again: next cycle is a new edge
    assert r.step(0x08) == CW_FAULT_RESET
    assert r.step(0x40) == CW_SHUTDOWN


def test_bad_use_is_refused():
    with pytest.raises(ValueError, match="timeout_cycles"):
        Stepper(timeout_cycles=0)
    s = Stepper()
    with pytest.raises(StepperError, match="before request"):
        s.step(0x40)
    with pytest.raises(ValueError, match="target"):
        s.request(State.SWITCHED_ON)


@given(st.lists(st.integers(0, 0xFFFF), min_size=1, max_size=40), st.booleans())
def test_any_statusword_sequence_gives_a_known_command_or_a_stepper_error(sws, reset):
    s = Stepper(timeout_cycles=20, allow_fault_reset=reset)
    s.request(State.OPERATION_ENABLED)
    allowed = {
        None,
        CW_SHUTDOWN,
        CW_SWITCH_ON,
        CW_ENABLE_OPERATION,
        CW_DISABLE_VOLTAGE,
        CW_FAULT_RESET,
    }
    for sw in sws:
        try:
            assert s.step(sw) in allowed
        except StepperError:
            return

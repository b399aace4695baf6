"""ecp220-isa: both cards on one emulated port-I/O backend, coupled to a simulated axis."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from aicd.config import load_config
from drivers.base import DriverError, DriverFault, DriverInactiveError, DriverState
from drivers.ecp220_isa import ECP220ISADriver, ECP220ISAParams
from drivers.emulators.bus import EmulatedPortIO
from drivers.emulators.isa import EmulatorParams, attach_das08
from drivers.emulators.source import SimpleAxis

CONFIG = Path(__file__).resolve().parents[2] / "config"


def make(vclock, **over):
    params = {"portio": {"backend": "emulated"}, **over}
    return ECP220ISADriver(params, vclock)


def test_effort_moves_the_axis_and_current_is_sensed(vclock):
    drv = make(vclock)
    drv.configure()
    drv.activate()
    drv.write_effort(0.6)
    last = drv.read()
    for _ in range(200):  # 20 ms at 10 kHz
        vclock.advance_us(100)
        last = drv.read()
    assert last.load_counts > 100 and last.motor_counts > 100
    assert last.current_a > 0.5
    drv.write_effort(-0.6)
    for _ in range(400):
        vclock.advance_us(100)
        back = drv.read()
    assert back.load_counts < last.load_counts
    drv.close()
    assert drv.emulators["das08"].dac_codes[0] == 2048


def test_encoder_jump_faults_with_the_dac_at_mid_scale(vclock):
    drv = make(vclock)
    drv.configure()
    drv.activate()
    drv.write_effort(0.5)
    vclock.advance_us(100)
    drv.read()
    drv.source.pos += 1e6  # the axis "teleports": more than physically possible
    vclock.advance_us(100)
    with pytest.raises(DriverFault, match="jumped"):
        drv.read()
    assert drv.state is DriverState.FAULT
    assert drv.emulators["das08"].dac_codes[0] == 2048


def test_stuck_adc_faults_with_the_dac_at_mid_scale(vclock):
    drv = make(vclock)
    drv.configure()
    drv.activate()
    drv.write_effort(-0.7)
    drv.emulators["das08"].stuck = True
    with pytest.raises(DriverFault, match="stuck ADC"):
        drv.read()
    assert drv.emulators["das08"].dac_codes[0] == 2048


def test_reset_leaves_the_fault_once_the_adc_answers_again(vclock):
    drv = make(vclock)
    drv.configure()
    drv.activate()
    drv.write_effort(0.7)
    for _ in range(100):
        vclock.advance_us(100)
        before = drv.read().load_counts
    das08 = drv.emulators["das08"]
    das08.stuck = True
    with pytest.raises(DriverFault, match="stuck ADC"):
        drv.read()
    assert drv.state is DriverState.FAULT and das08.dac_codes[0] == 2048
    # the axis coasts to rest (output zero) before the resets: a stuck ADC is polled for a
    # wall-clock bound, so how much emulated bus time the polls take varies with the host,
    # and a still-moving load would cross a count between the counter's reset and its read
    vclock.advance_us(200_000)
    with pytest.raises(DriverError, match=r"reset \(configure\) failed: .*stuck ADC"):
        drv.reset()  # configure reads the ADC: still stuck, still FAULT
    assert drv.state is DriverState.FAULT and das08.dac_codes[0] == 2048
    das08.stuck = False
    drv.reset()
    assert drv.state is DriverState.INACTIVE and das08.dac_codes[0] == 2048
    assert drv.emulators["das08"] is das08  # the same (emulated) cards, as real ones stay
    # configure re-initialises the LS7166s: an incremental count restarts at 0, so whoever
    # resets must take the next reading as the new position (as at start-up)
    assert before > 0 and drv.read().load_counts == 0
    with pytest.raises(DriverInactiveError):
        drv.write_effort(0.3)
    drv.activate()
    drv.write_effort(0.3)
    assert das08.dac_codes[0] != 2048
    drv.close()
    assert das08.dac_codes[0] == 2048


@pytest.mark.parametrize("read_current", [True, False])
def test_abilities_follow_the_config(vclock, read_current):
    drv = make(vclock, daq={"read_current": read_current})
    assert drv.has_motor_encoder and drv.has_current_sense is read_current
    drv.configure()
    r = drv.read()
    assert math.isnan(r.current_a) is not read_current
    assert drv.probe()[0].endswith("current sense" if read_current else "(current = NaN)")
    drv.close()


def test_overlapping_cards_are_refused_by_config():
    with pytest.raises(ValueError, match="overlap"):
        ECP220ISAParams.model_validate({"encoder": {"base": 0x300}, "daq": {"base": 0x304}})


def test_missing_encoder_card_refused_and_dac_zeroed(vclock):
    io = EmulatedPortIO(vclock)  # only the DAQ card is present
    board, _ = attach_das08(
        io,
        0x310,
        SimpleAxis(),
        EmulatorParams(),
        dac_channel=0,
        adc_channel=0,
        adc_range_v=5.0,
        sense_ohms=0.245,
        current_sign=1,
        justification="right",
        update="individual",
        amp_gain_v_per_v=-5.08,
        amp_clamp_v=10.0,
    )
    board.dac_codes[0] = 0  # whatever it showed before
    drv = ECP220ISADriver({"portio": {"backend": "emulated"}}, vclock, portio=io)
    with pytest.raises(DriverError, match="no LS7166 answers"):
        drv.configure()
    assert drv.state is DriverState.FAULT
    assert board.dac_codes[0] == 2048


def test_probe_lists_both_cards(vclock):
    drv = make(vclock)
    drv.configure()
    text = "\n".join(drv.probe())
    assert "pc7166 at 0x0300" in text and "das08 at 0x0310" in text and "self-check ok" in text
    st = drv.status()
    assert st["encoder"]["self_check"] == {0: "ok", 1: "ok"} and st["daq"]["dac_code"] == 2048


@pytest.mark.parametrize("name", ["ecp220-isa-emulated.yaml", "ecp220-isa.yaml"])
def test_config_files_validate(name):
    loaded = load_config(CONFIG / name)
    assert loaded.config.driver.name == "ecp220-isa"


def test_emulated_config_runs_against_the_ecp220_plant(vclock):
    loaded = load_config(CONFIG / "ecp220-isa-emulated.yaml")
    drv = ECP220ISADriver(loaded.driver_params, vclock)
    drv.configure()
    drv.activate()
    drv.write_effort(1.0)
    for _ in range(300):
        vclock.advance_us(100)
        r = drv.read()
    drv.write_effort(0.0)
    assert r.load_counts > 10
    drv.close()


def test_emulated_conversion_longer_than_the_eoc_bound_is_refused():
    with pytest.raises(ValueError, match="adc_conversion_us 200 must be below"):
        ECP220ISAParams.model_validate(
            {"portio": {"backend": "emulated"}, "emulator": {"adc_conversion_us": 200}}
        )

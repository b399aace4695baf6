"""das08 driver against the DAS08/JR-AO register emulator, under the emulated port-I/O."""

from __future__ import annotations

import math

import pytest

from drivers.base import DriverFault, DriverInactiveError, DriverState
from drivers.das08 import DAS08Driver, DAS08Params, dac_bytes, emulate_das08
from drivers.emulators.bus import EmulatedPortIO
from drivers.emulators.das08 import dac_code_from_bytes
from drivers.emulators.isa import EmulatorParams
from drivers.emulators.source import ScriptedSource


class CurrentSource(ScriptedSource):
    def __init__(self, amps: float) -> None:
        super().__init__(lambda t: (0.0, 0.0))
        self.amps = amps

    def sample(self, t_ns):
        s = super().sample(t_ns)
        return s._replace(current_a=self.amps)


def rig(vclock, amps=0.0, emu=None, **params):
    p = DAS08Params.model_validate({"portio": {"backend": "emulated"}, **params})
    io = EmulatedPortIO(vclock)
    src = CurrentSource(amps)
    board = emulate_das08(io, p, src, emu or EmulatorParams())
    return DAS08Driver(p, vclock, portio=io), board, src


@pytest.mark.parametrize("just", ["right", "left"])
def test_dac_byte_layouts_round_trip(just):
    for code in (0, 1, 0x7FF, 0x800, 0xABC, 0xFFF):
        assert dac_code_from_bytes(*dac_bytes(code, just), just) == code
    assert dac_bytes(0xABC, "right") == (0xBC, 0x0A)
    assert dac_bytes(0xABC, "left") == (0xC0, 0xAB)


def test_effort_maps_through_the_inverting_amplifier_to_vsat(vclock):
    drv, board, src = rig(vclock)
    drv.configure()
    assert board.dac_codes[0] == 2048
    drv.activate()
    drv.write_effort(1.0)
    assert board.dac_volts(0) == pytest.approx(-10 / 5.08, abs=0.003)
    assert src.effort == pytest.approx(1.0, abs=0.002)  # +10 V at the motor
    drv.write_effort(-0.5)
    assert src.effort == pytest.approx(-0.5, abs=0.002)


@pytest.mark.parametrize("just", ["right", "left"])
@pytest.mark.parametrize("update", ["individual", "simultaneous"])
def test_emulator_follows_the_configured_justification_and_update(vclock, just, update):
    drv, board, _src = rig(vclock, dac_justification=just, dac_update=update)
    drv.configure()
    drv.activate()
    drv.write_effort(0.25)
    assert board.dac_codes[0] == drv.card.code_for(0.25) != 2048


def test_mismatched_justification_shows_up_as_a_wrong_output(vclock):
    p = DAS08Params.model_validate({"portio": {"backend": "emulated"}})
    io = EmulatedPortIO(vclock)
    emulate_das08(
        io, p.model_copy(update={"dac_justification": "left"}), CurrentSource(0), EmulatorParams()
    )
    drv = DAS08Driver(p, vclock, portio=io)
    drv.configure()
    board = io.devices()["das08"]
    assert board.dac_codes[0] != 2048  # why the option exists: wrong alignment = wrong volts


def test_current_sense_reads_through_the_adc(vclock):
    drv, board, _src = rig(vclock, amps=2.0)
    drv.configure()
    r = drv.read()
    assert r.current_a == pytest.approx(2.0, abs=10 / 4096 / 0.245)
    assert drv.card.last_polls >= 5  # busy for the 10 us conversion at 1 us per poll
    assert board.conversions == 2  # configure checks the ADC answers, then one read


def test_stuck_adc_faults_with_the_dac_at_mid_scale(vclock):
    drv, board, _src = rig(vclock, amps=1.0)
    drv.configure()
    drv.activate()
    drv.write_effort(0.8)
    assert board.dac_codes[0] != 2048
    board.stuck = True
    with pytest.raises(DriverFault, match="stuck ADC"):
        drv.read()
    assert drv.state is DriverState.FAULT
    assert board.dac_codes[0] == 2048 and board.dac_volts(0) == 0.0
    with pytest.raises(DriverInactiveError):
        drv.write_effort(0.5)
    drv.close()
    assert board.dac_codes[0] == 2048


def test_stuck_adc_at_configure_is_refused(vclock):
    drv, board, _src = rig(vclock, emu=EmulatorParams(adc_stuck=True))
    board.stuck = True
    with pytest.raises(Exception, match="stuck ADC or no card"):
        drv.configure()
    assert board.dac_codes[0] == 2048


def test_every_exit_path_zeroes_the_dac(vclock):
    drv, board, _src = rig(vclock)
    drv.configure()
    drv.activate()
    drv.write_effort(-1.0)
    drv.deactivate()
    assert board.dac_codes[0] == 2048
    drv.activate()
    drv.write_effort(1.0)
    drv.safe_stop()
    assert board.dac_codes[0] == 2048
    drv.write_effort(1.0)
    drv.close()
    assert board.dac_codes[0] == 2048


def test_power_on_code_is_replaced_by_zero_at_configure(vclock):
    drv, board, _src = rig(vclock, emu=EmulatorParams(dac_power_on_code=0))
    assert board.dac_codes[0] == 0  # -5 V at the DAC before the driver opens the card
    drv.configure()
    assert board.dac_codes[0] == 2048


def test_safe_stop_on_a_half_built_driver_never_raises(vclock):
    drv = DAS08Driver.__new__(DAS08Driver)
    drv.safe_stop()
    drv2, _board, _src = rig(vclock)
    drv2.safe_stop()  # unconfigured: nothing open, nothing raised


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ({"amp_gain_v_per_v": -1.0}, "beyond its"),
        ({"amp_gain_v_per_v": 0.0}, "must not be 0"),
        ({"dac_justification": "middle"}, "dac_justification"),
        ({"adc_channel": 8}, "adc_channel"),
        ({"dac_channel": 2}, "dac_channel"),
        ({"current_sign": 0}, "current_sign"),
        ({"unknown": 1}, "Extra inputs"),
    ],
)
def test_bad_params_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        DAS08Params.model_validate(bad)


@pytest.mark.parametrize("driver", ["das08", "ecp220-isa"])
def test_standalone_safe_stop_zeroes_the_dac_without_configure(tmp_path, driver):
    # a regular file stands in for /dev/port (offset = port): what `aicd safe-stop` does
    from drivers.ecp220_isa import ECP220ISADriver

    port = tmp_path / "port"
    port.write_bytes(b"\xee" * 0x400)
    pio = {"backend": "dev_port", "dev_port_path": str(port)}
    if driver == "das08":
        d = DAS08Driver({"portio": pio, "base": 0x310}, None)
    else:
        d = ECP220ISADriver({"portio": pio, "daq": {"base": 0x310}}, None)
    d.safe_stop()
    assert d.last_error is None
    data = port.read_bytes()
    assert (data[0x314], data[0x315]) == dac_bytes(2048, "right") == (0x00, 0x08)
    assert data[0x300] == 0xEE  # nothing else was touched


def test_standalone_safe_stop_reports_missing_dev_port(tmp_path):
    d = DAS08Driver({"portio": {"backend": "dev_port", "dev_port_path": str(tmp_path / "x")}}, None)
    d.safe_stop()
    assert "does not exist" in (d.last_error or "")


def test_output_updates_whichever_way_the_update_jumper_is_set(vclock):
    p = DAS08Params.model_validate({"portio": {"backend": "emulated"}})  # says individual
    io = EmulatedPortIO(vclock)
    jumpered = p.model_copy(update={"dac_update": "simultaneous"})  # the card is not
    emulate_das08(io, jumpered, CurrentSource(0), EmulatorParams(dac_power_on_code=0))
    drv = DAS08Driver(p, vclock, portio=io)
    drv.configure()
    board = io.devices()["das08"]
    assert board.dac_codes[0] == 2048  # the zero reached the output anyway
    drv.activate()
    drv.write_effort(0.5)
    assert board.dac_codes[0] == drv.card.code_for(0.5)
    drv.safe_stop()
    assert board.dac_codes[0] == 2048


@pytest.mark.parametrize("dac_channel", [0, 1])
def test_configure_zeroes_both_dacs_from_a_power_on_at_code_0(vclock, dac_channel):
    # code 0 = -5 V at the DAC = the +10 V clamp at the motor through the inverting amplifier
    drv, board, src = rig(vclock, emu=EmulatorParams(dac_power_on_code=0), dac_channel=dac_channel)
    assert board.dac_codes == [0, 0]
    drv.configure()
    assert board.dac_codes == [2048, 2048] and board.dac_volts(0) == board.dac_volts(1) == 0.0
    assert src.effort == 0.0


def test_the_card_claims_16_ports_as_comedi_does(vclock):
    drv, _board, _src = rig(vclock)
    drv.configure()
    claim = drv.card.claim
    assert claim is not None and (claim.base, claim.length) == (0x310, 16)
    with pytest.raises(Exception, match="overlap"):
        drv.io.claim(0x31F, 1, "another card")


def test_wrong_justification_reads_as_minus_4_69_v(vclock):
    # the driver writes 2048 right-justified (0x00, 0x08); a left-justified card reads 128
    low, high = dac_bytes(2048, "right")
    code = dac_code_from_bytes(low, high, "left")
    assert code == 128 and code / 4096 * 10 - 5 == pytest.approx(-4.6875)


def test_a_slow_adc_read_fits_the_bus_budget() -> None:
    from drivers.emulators.read_budget import bus_budget

    slow, fast = bus_budget(50.0), bus_budget(10.0)
    # 8 encoder accesses + trigger + one poll per 1 us bus cycle until EOC + 2 result reads
    assert slow["eoc_polls"] == pytest.approx(49, abs=1) and fast["eoc_polls"] < 10
    assert slow["accesses"] == slow["eoc_polls"] + 12 and slow["bus_us"] == slow["accesses"]
    assert slow["bus_us"] < 100  # the 10 kHz period, before syscall and Python costs


@pytest.mark.parametrize("read_current", [True, False])
def test_abilities_follow_read_current(vclock, read_current):
    drv, _board, _src = rig(vclock, amps=1.5, read_current=read_current)
    assert drv.has_current_sense is read_current and not drv.has_motor_encoder
    drv.configure()
    r = drv.read()
    assert r.motor_counts == r.load_counts == 0
    if read_current:
        assert r.current_a == pytest.approx(1.5, abs=0.05)
    else:
        assert math.isnan(r.current_a)
    drv.close()

"""CANopen CiA 402 servo drive over python-can: torque pulses out, position back.

canopen does SDO, PDO configuration, NMT and EMCY; the CiA 402 state machine is walked by
our own non-blocking :class:`~drivers.can_servo.cia402.Stepper` (one transition per cycle,
one cycle = one fresh statusword TPDO = one SYNC period), never by canopen's blocking
``BaseNode402.state`` setter. What is written to the drive, and what the EDS must offer for
it, is :mod:`drivers.can_servo.od_setup` and :mod:`drivers.can_servo.pdo_setup`.

configure (outputs stay off; inputs flow)
    connect python-can (``interface``/``channel``/``bitrate``); check the EDS (refusing, by
    object, what the configuration needs and it lacks); NMT reset communication and wait for
    the boot-up frame (``boot_timeout_ms``); read identity 0x1018, 0x1000 and what exists of
    0x6502, 0x6076, 0x6072; choose the mode; write the options, 0x6071 = 0, 0x6060, the
    SYNC period (0x1006, 0x60C2 in CST), the torque slope 0x6087 in PT, the host-loss stop
    (0x1016 heartbeat consumer, or node guarding 0x100C/0x100D); wait for 0x6061
    (``mode_timeout_ms``); map and verify TPDO1/RPDO1; start the host heartbeat (0x700 +
    host_node_id, ``host_heartbeat_ms``) or node guarding (RTR every ``guard_time_ms``),
    and SYNC (``sync_period_us``); NMT start; wait for the first TPDO.
activate   stepper to OPERATION ENABLED, sending RPDO1 = (controlword, torque 0) each cycle;
           a cycle ends with the next statusword TPDO, which must come within
           ``tpdo_timeout_ms``; a walk may take ``state_timeout_ms`` of wall time (and as
           many cycles as SYNC periods fit in it); statusword bit 9 (remote) must be set.
write      permille = round(effort * effort_full_scale_permille) (per-mille of 0x6076);
           RPDO1 = (0x000F, permille), sent when the value changes (a pulse = 2 frames);
           with ``rpdo_every_sync`` it is also repeated every SYNC period (type 1).
read       the last TPDO: counts = round(position * counts_per_position_unit) (negated with
           ``position_invert``); a DriverFault on any fault the drive's frames show, or
           their absence (:mod:`drivers.can_servo.inputs`), or when the bus refused a frame.
safe_stop  RPDO1 = (quick stop 0x0002, torque 0), written to the bus directly (not through
           canopen's send lock, so a signal handler cannot deadlock on it), and the every-SYNC
           repeat switched to that frame; or SDO 0x6071 = 0 and 0x6040 = 0x0002 if the RPDO
           is not mapped yet; on a driver never configured (``aicd safe-stop``) the same SDOs
           on a bus of its own; never raises.
deactivate stepper to SWITCH ON DISABLED. close: SYNC off, host-loss watch off (0x1016:1 = 0
           or 0x100C = 0: a clean exit is not a lost host), NMT pre-operational, host
           heartbeat or guarding off, disconnect.

UNCONFIRMED (vendor dependent) and therefore options: the 0x6007 values (default 3 = quick
stop; 1 fault, 2 disable voltage), the 0x605A quick-stop option (default 2), the position
unit (``counts_per_position_unit``).

``simulated_drive`` (with ``interface: virtual``) starts :class:`SimulatedDrive` in this
process on the same virtual channel with the same EDS, coupled to the emulator plant.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from typing import Any

import can

from drivers.base import (
    Driver,
    DriverError,
    DriverFault,
    DriverParams,
    DriverState,
    Reading,
    TimeSource,
)
from drivers.can_servo.cia402 import (
    CW_ENABLE_OPERATION,
    CW_QUICK_STOP,
    State,
    Stepper,
    StepperError,
    decode,
)
from drivers.can_servo.inputs import NMT_OPERATIONAL, DriveInputs
from drivers.can_servo.od_setup import OdSetup, Setup, has
from drivers.can_servo.params import CanServoParams, SimulatedDriveParams, device_keys, open_bus
from drivers.can_servo.pdo_setup import check_capacity, map_pdos
from drivers.can_servo.report import SW_REMOTE, emergency_quick_stop, probe_lines
from drivers.emulators.source import make_source

__all__ = ["CanServoDriver", "CanServoParams", "SimulatedDriveParams"]

_RPDO = struct.Struct("<Hh")  # controlword, target torque


class CanServoDriver(DriveInputs, Driver[CanServoParams]):
    """No motor encoder of its own (0x6064 is the one position; motor = load) and no
    current sense (the default abilities)."""

    name = "can-servo"
    params_model = CanServoParams

    # class-level defaults: what _zero_output needs exists even on a half-built object
    network: Any = None
    node: Any = None
    _rpdo_ready = False
    _rpdo_task: Any = None
    _hb_state: int | None = None

    def __init__(self, params: Any, clock: TimeSource) -> None:
        super().__init__(params, clock)
        self.p: CanServoParams = self.params
        self.sim: Any = None
        self._guarding = False
        self._tpdo_cv = threading.Condition()
        self._bootup = threading.Event()
        self._new_link()

    def _new_link(self) -> None:
        """What one connection to the drive learns, from nothing (configure; a reset's
        configure starts here again, so an old fault is not seen twice)."""
        self.setup = Setup()
        self.stepper = Stepper(self.p.state_timeout_cycles, self.p.auto_fault_reset)
        self._hb_task: Any = None
        self._rpdo_task = None
        self._rpdo_ready = False
        self._tpdo_seq = 0
        self._tpdo_ns = 0
        self._statusword = 0
        self._position = 0
        self._torque = 0
        self._hb_ns = 0
        self._hb_state = None
        self._nmt_operational = False
        self._problem: str | None = None
        self._emcy: list[str] = []
        self.emcy_warnings: list[str] = []
        self._last_permille: int | None = None
        self._cw = 0
        self.frames_sent = 0
        self.last_write_ns = 0

    @classmethod
    def device_keys(cls, params: DriverParams) -> list[str]:
        return device_keys(params) if isinstance(params, CanServoParams) else []

    @property
    def op_mode(self) -> int:
        return self.setup.op_mode

    # -- configure -----------------------------------------------------------------------
    def _on_configure(self) -> None:
        import canopen

        p = self.p
        self._new_link()
        net = canopen.Network()
        self.network = net
        nid = p.node_id
        # our validators first: canopen's own handlers raise on a malformed frame
        net.subscribe(0x700 + nid, self._check_heartbeat_frame)
        net.subscribe(0x80 + nid, self._check_emcy_frame)
        eds = p.eds
        if eds is None:
            from drivers.can_servo.sim_drive import EDS_PATH

            eds = EDS_PATH
        try:
            node = canopen.RemoteNode(nid, eds)
        except Exception as exc:
            raise DriverError(
                f"can-servo: cannot load the drive's EDS {eds!r}: {exc} (expected the "
                "vendor's EDS file; set 'eds')"
            ) from exc
        od = OdSetup(node, p)
        od.check_eds()  # before any frame: refuse what this EDS cannot do
        check_capacity(node.object_dictionary, has(node.object_dictionary, 0x6077), od.product)
        self.setup = od.s
        if p.simulated_drive is not None:
            from drivers.can_servo.sim_drive import SimulatedDrive

            sd = p.simulated_drive
            self.sim = SimulatedDrive(
                p.channel,
                nid,
                make_source(sd.plant),
                supports_cst=sd.supports_cst,
                full_scale_permille=sd.full_scale_permille,
                eds=eds,
                enable_delay_s=sd.enable_delay_ms / 1000,
                tpdo_map_slots=sd.tpdo_map_slots,
            )
        net.bus = self._open_bus()
        net.connect()  # the bus is given: this starts canopen's notifier
        net.add_node(node)
        self.node = node
        node.sdo.RESPONSE_TIMEOUT = p.sdo_timeout_s
        node.emcy.add_callback(self._on_emcy)
        self._boot()
        od.read_identity()
        od.choose_mode()
        od.write_parameters()
        self.setup.tpdo_has_torque = has(node.object_dictionary, 0x6077)
        map_pdos(node, nid, self.setup.tpdo_has_torque, p.rpdo_every_sync, self._on_tpdo)
        self._rpdo_ready = True
        if self.setup.host_loss == "node_guarding":
            node.nmt.start_node_guarding(p.guard_time_ms / 1000)
            self._guarding = True
        else:
            self._hb_task = net.send_periodic(
                0x700 + p.host_node_id, bytes([NMT_OPERATIONAL]), p.host_heartbeat_ms / 1000
            )
        net.sync.start(p.sync_period_us / 1e6)
        node.nmt.state = "OPERATIONAL"  # a command only: canopen does not wait here
        if not self._wait_tpdo(self._tpdo_seq, max(1.0, p.tpdo_timeout_ms / 1000)):
            raise DriverError(f"can-servo: no TPDO from node {nid} after NMT start")
        end = time.monotonic_ns() + p.drive_heartbeat_timeout_ms * 1_000_000
        while self._hb_state != NMT_OPERATIONAL:  # its heartbeat must say OPERATIONAL
            if time.monotonic_ns() > end:
                raise DriverError(
                    f"can-servo: drive heartbeat shows NMT state {self._hb_state}, not "
                    f"OPERATIONAL, {p.drive_heartbeat_timeout_ms} ms after NMT start"
                )
            time.sleep(0.001)
        self._nmt_operational = True
        self._check_faults(active=False)

    def _open_bus(self) -> can.BusABC:
        return open_bus(self.p)

    def _boot(self) -> None:
        p, node = self.p, self.node
        if p.reset_node:
            self._bootup.clear()
            node.nmt.send_command(0x82)  # reset communication
            if not self._bootup.wait(p.boot_timeout_ms / 1000):
                raise DriverError(
                    f"can-servo: no boot-up frame from node {p.node_id} on {p.interface}:"
                    f"{p.channel} within {p.boot_timeout_ms} ms (is the drive powered and "
                    "the node id, bitrate and termination right?)"
                )

    # -- cycles --------------------------------------------------------------------------
    def _send(self, cw: int, permille: int) -> None:
        rpdo = self.node.rpdo[1]
        rpdo.data = bytearray(_RPDO.pack(cw, permille))
        rpdo.transmit()
        if self._rpdo_task is not None:
            self._rpdo_task.modify_data(self._rpdo_frame(cw, permille))
        self._cw = cw
        self.frames_sent += 1

    def _rpdo_frame(self, cw: int, permille: int) -> can.Message:
        return can.Message(
            arbitration_id=self.node.rpdo[1].cob_id,
            data=_RPDO.pack(cw, permille),
            is_extended_id=False,
        )

    def _walk(self, target: State) -> None:
        st = self.stepper
        st.request(target)
        cycle_s = self.p.tpdo_timeout_ms / 1000  # one cycle = one fresh statusword TPDO
        # cycles count SYNC periods; late TPDOs stretch them, so the wall clock bounds too
        deadline = time.monotonic() + self.p.state_timeout_ms / 1000
        while True:
            self._check_faults(active=False)
            if time.monotonic() > deadline and decode(self._statusword) is not target:
                shown = decode(self._statusword)
                raise DriverError(
                    f"can-servo: CiA 402: {target.value} not reached in "
                    f"{self.p.state_timeout_ms} ms; the drive shows "
                    f"{shown.value if shown else hex(self._statusword)} (path: "
                    f"{' -> '.join(st.path)})"
                )
            seq = self._tpdo_seq
            if not self._statusword & SW_REMOTE:
                raise DriverError(
                    f"can-servo: statusword 0x{self._statusword:04X} has bit 9 (remote) clear: "
                    "the drive is under local control and ignores the controlword; switch it "
                    "to fieldbus (remote) control"
                )
            try:
                cw = st.step(self._statusword)
            except StepperError as exc:
                raise DriverError(f"can-servo: {exc} ({self.p.state_timeout_ms} ms)") from None
            if cw is None:
                return
            self._send(cw, 0)
            if not self._wait_tpdo(seq, cycle_s):
                raise DriverFault(f"can-servo: no statusword TPDO within {cycle_s:.3f} s")

    def _on_activate(self) -> None:
        self._last_permille = 0
        if self.p.rpdo_every_sync and self._rpdo_task is None:
            # type 1: the drive takes the last RPDO at each SYNC and may watch for a missing
            # one (set-point deadline): repeat the current frame every SYNC period
            self._rpdo_task = self.network.bus.send_periodic(
                self._rpdo_frame(CW_QUICK_STOP, 0), self.p.sync_period_us / 1e6
            )
        self._walk(State.OPERATION_ENABLED)
        self._send(CW_ENABLE_OPERATION, 0)

    def _on_deactivate(self) -> None:
        self._walk(State.SWITCH_ON_DISABLED)

    # -- I/O -----------------------------------------------------------------------------
    def _read(self) -> Reading:
        self._check_faults(active=self.state is DriverState.ACTIVE)
        pos = self._position * self.p.counts_per_position_unit
        counts = -round(pos) if self.p.position_invert else round(pos)
        return Reading(counts, counts, math.nan)

    def _write(self, effort: float) -> None:
        permille = round(effort * self.p.effort_full_scale_permille)
        if permille == self._last_permille:
            return
        self.last_write_ns = time.monotonic_ns()
        try:
            self._send(CW_ENABLE_OPERATION, permille)
        except Exception as exc:
            raise DriverFault(f"can-servo: bus refused the RPDO: {exc}") from exc
        self._last_permille = permille

    def _zero_output(self) -> None:
        node = self.node
        if node is None:
            if self.network is None and (p := self._built_params()) is not None:
                emergency_quick_stop(p)
            return
        self._last_permille = 0
        if self._rpdo_ready:
            # straight to the bus, not through canopen's send lock: safe_stop may run in a
            # signal handler that interrupted a send holding that lock
            frame = self._rpdo_frame(CW_QUICK_STOP, 0)
            task = self._rpdo_task
            if task is not None:
                task.modify_data(frame)  # the every-SYNC repeat must not resend the torque
            self.network.bus.send(frame, timeout=0.01)
            self.frames_sent += 1
            return
        if self._hb_state is None:
            return  # nothing ever answered: no one to tell
        node.sdo[0x6071].raw = 0
        node.sdo[0x6040].raw = CW_QUICK_STOP

    @staticmethod
    def _stop_task(task: Any) -> None:
        """Stop a canopen/python-can periodic task and wait for its thread (python-can's
        stop() does not, and a last send on a shut-down bus raises in that thread)."""
        if task is None:
            return
        task.stop()
        inner = getattr(task, "_task", task)  # canopen wraps python-can's task
        thread = getattr(inner, "thread", None)
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=1.0)

    def _stop_watch(self, node: Any) -> None:
        """A clean exit is not a lost host: switch off the drive's watch first."""
        if self.setup.host_loss == "heartbeat":
            node.sdo[0x1016][1].raw = 0
        elif self.setup.host_loss == "node_guarding":
            node.sdo[0x100C].raw = 0

    def _on_close(self) -> None:
        net, node = self.network, self.node
        try:
            if net is not None:
                self._stop_task(net.sync._task)
            self._nmt_operational = False
            if node is not None and self._problem is None and self._hb_state is not None:
                try:
                    self._stop_watch(node)
                    node.nmt.state = "PRE-OPERATIONAL"
                except Exception as exc:
                    self.last_error = f"can-servo: close: {exc}"
        finally:
            self._stop_task(self._rpdo_task)
            self._rpdo_task = None
            self._stop_task(self._hb_task)
            self._hb_task = None
            if self._guarding and node is not None:
                # canopen's stop does not wait for the sender thread: stop and join it here
                self._stop_task(getattr(node.nmt, "_node_guarding_producer", None))
                node.nmt.stop_node_guarding()
                self._guarding = False
            if net is not None:
                net.disconnect()
            if self.sim is not None:
                self.sim.close()
            self._rpdo_ready = False
            self.node = None
            self.network = None

    # -- probe / status ------------------------------------------------------------------
    def probe(self) -> list[str]:
        od = self.node.object_dictionary if self.node is not None else {}
        return probe_lines(self.p, self.setup, od, self._statusword, self._hb_state, self.sim)

    def status(self) -> dict[str, Any]:
        st = super().status()
        s = self.setup
        st.update(
            {
                "node_id": self.p.node_id,
                "mode": s.op_mode,
                "host_loss_stop": s.host_loss,
                "torque_slope": s.torque_slope,
                "statusword": self._statusword,
                "cia402": self.stepper.status(),
                "position": self._position,
                "torque_actual_permille": self._torque,
                "last_permille": self._last_permille,
                "frames_sent": self.frames_sent,
                "problem": self._problem,
                "emcy": list(self._emcy),
                "emcy_warnings": list(self.emcy_warnings),
                "drive_nmt": self._hb_state,
            }
        )
        return st

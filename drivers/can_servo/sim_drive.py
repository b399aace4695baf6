"""A simulated CiA 402 servo drive: a canopen LocalNode on python-can, running a plant.

Object dictionary: ``sim_drive.eds`` beside this file. canopen's LocalNode serves SDO and
NMT and produces the heartbeat (0x1017) and EMCY, but its PDOs are not wired to its object
dictionary (canopen issues #145/#166/#558), so this module does the rest itself:

* NMT: on reset node/communication it sends the boot-up frame, reloads defaults and enters
  PRE-OPERATIONAL (heartbeat starts at the 0x1017 period); PDO maps are re-read from the OD
  on every NMT start, so a host's PDO configuration by SDO takes effect then.
* RPDO: ``rpdo[n].add_callback``; a frame shorter than its mapping is not processed and
  raises EMCY 0x8210 (PDO length error); otherwise each mapped value is written into the
  OD with ``set_data``, which runs the same handlers as an SDO write.
* CiA 402 state machine (controlword 0x6040 -> statusword 0x6041) with quick stop per
  0x605A (2: quick stop, then SWITCH ON DISABLED; 5/6: stay in QUICK STOP ACTIVE) and fault
  reset on a rising bit 7. Outside OPERATION ENABLED the applied torque is 0.
* Torque: in mode 4 (profile torque) a new 0x6071 applies on reception; in mode 10
  (cyclic synchronous torque) at the next SYNC. ``applied`` logs (t_received_ns,
  t_applied_ns, per-mille) for the pulse-edge timing measurement. Applied torque drives the
  plant: effort = torque_permille / ``full_scale_permille``.
* TPDO: on each SYNC (0x80) while OPERATIONAL, every valid TPDO with transmission type
  1..240 is filled from the live values (0x6041, 0x6061, 0x6064 = round(load counts),
  0x606C, 0x6077) and transmitted.
* Heartbeat consumer 0x1016 (node << 16 | ms): once the producer's first heartbeat arrived,
  a gap longer than ms raises EMCY 0x8130 and acts per 0x6007 (1 fault, 2 disable voltage,
  3 quick stop; 0 nothing).
* Fault drills: ``inject_fault(code)`` (EMCY + FAULT), ``pull_cable()`` (the drive neither
  sends nor receives: it drops off the bus), ``set_garbage_tpdo(True)`` (3-byte TPDOs).
"""

from __future__ import annotations

import contextlib
import struct
import threading
import time
from pathlib import Path
from typing import Any

import can
import canopen
from can.interfaces.virtual import VirtualBus

from drivers.can_servo.cia402 import STATUSWORD, State
from drivers.emulators.source import AxisSource, SimpleAxis

EDS_PATH = str(Path(__file__).with_name("sim_drive.eds"))

MODE_PT = 4
MODE_CST = 10
EMCY_HEARTBEAT = 0x8130
EMCY_PDO_LENGTH = 0x8210
SW_VOLTAGE = 0x0010
SW_REMOTE = 0x0200


class CableBus(VirtualBus):
    """A virtual bus whose cable can be pulled: then nothing is sent or received."""

    pulled = False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        # a pulled cable sends nothing; neither does a drive whose bus was shut down (a
        # python-can cyclic task may fire once more after its stop())
        if not self.pulled and self._open:
            super().send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg, filtered = super()._recv_internal(timeout)
        if self.pulled:
            return None, filtered
        return msg, filtered


class SimulatedDrive:
    """A CiA 402 drive on the virtual bus ``channel`` (node ``node_id``)."""

    def __init__(
        self,
        channel: str,
        node_id: int = 1,
        source: AxisSource | None = None,
        *,
        supports_cst: bool = True,
        full_scale_permille: int = 1000,
        eds: str = EDS_PATH,
        watchdog_period_s: float = 0.002,
    ) -> None:
        self.node_id = node_id
        self.source: AxisSource = source if source is not None else SimpleAxis()
        self.full_scale_permille = full_scale_permille
        self.supports_cst = supports_cst
        self._lock = threading.RLock()
        self.bus = CableBus(channel=channel)
        self.network: Any = canopen.Network(self.bus)
        self.node: Any = self.network.create_node(node_id, eds)
        self.state = State.SWITCH_ON_DISABLED
        self.controlword = 0
        self.target_permille = 0
        self.applied_permille = 0
        self.mode = 0
        self.fault_code = 0
        self.emcy_sent: list[int] = []
        self.applied: list[tuple[int, int, int]] = []  # (t_rx_ns, t_applied_ns, permille)
        self.received: list[tuple[int, int]] = []  # every 0x6071 write: (t_rx_ns, permille)
        self._pending: tuple[int, int] | None = None  # CST: (t_rx_ns, permille) for next SYNC
        self.syncs = 0
        self.garbage_tpdo = False
        self._hb_producer: int | None = None
        self._hb_ms = 0
        self._hb_last_ns: int | None = None
        self._hb_tripped = False
        self._pdo_callbacks_added: set[int] = set()
        node: Any = self.node
        node.add_write_callback(self._on_write)
        node.add_read_callback(self._on_read)
        if not supports_cst:
            self.node.data_store.setdefault(0x6502, {})[0] = struct.pack("<I", 0x08)
        self.network.connect()  # a given bus: starts the notifier only
        self.network.subscribe(0x000, self._on_nmt)
        self.network.subscribe(0x080, self._on_sync)
        self._stop = threading.Event()
        self._watchdog = threading.Thread(
            target=self._watch, args=(watchdog_period_s,), name="sim-drive", daemon=True
        )
        self._watchdog.start()
        self.boot()

    # -- NMT ---------------------------------------------------------------------------
    def boot(self, application: bool = True) -> None:
        """Power-on / reset node (``application``) or reset communication: boot-up frame,
        defaults (all, or the communication objects 0x1000-0x1FFF only), PRE-OPERATIONAL,
        heartbeat per 0x1017. A CiA 402 FAULT survives a communication reset."""
        with self._lock:
            self.node.nmt.send_command(0x81)  # state 0: sends the boot-up frame
            self._reset_communication()
            if application:
                self._reset_application()
            self.node.nmt.send_command(0x80)  # -> PRE-OPERATIONAL, starts 0x1017 heartbeat

    def _reset_communication(self) -> None:
        for index in [i for i in self.node.data_store if i < 0x2000]:
            del self.node.data_store[index]
        self.node.nmt.stop_heartbeat()
        self._hb_producer = None
        self._hb_ms = 0
        self._hb_last_ns = None
        self._hb_tripped = False

    def _reset_application(self) -> None:
        self.node.data_store.clear()
        if not self.supports_cst:
            self.node.data_store.setdefault(0x6502, {})[0] = struct.pack("<I", 0x08)
        self.state = State.SWITCH_ON_DISABLED
        self.controlword = 0
        self.target_permille = 0
        self._apply(0, time.monotonic_ns(), time.monotonic_ns())
        self.mode = 0
        self.fault_code = 0

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id):
            return
        cmd = data[0]
        if cmd in (0x81, 0x82):
            self.boot(application=cmd == 0x81)
        elif cmd == 0x01:
            with self._lock:
                self._load_pdos()

    def _load_pdos(self) -> None:
        self.node.rpdo.read()
        self.node.tpdo.read()
        for n, pdo in self.node.rpdo.map.items():
            if n not in self._pdo_callbacks_added:
                pdo.add_callback(self._on_rpdo)
                self._pdo_callbacks_added.add(n)

    # -- OD access -----------------------------------------------------------------------
    def _live(self, index: int) -> int | None:
        if index == 0x6041:
            sw = STATUSWORD[self.state] | SW_REMOTE
            if self.state in (
                State.READY_TO_SWITCH_ON,
                State.SWITCHED_ON,
                State.OPERATION_ENABLED,
                State.QUICK_STOP_ACTIVE,
            ):
                sw |= SW_VOLTAGE
            return sw
        if index == 0x6061:
            return self.mode
        if index in (0x6064, 0x606C):
            s = self.source.sample(time.monotonic_ns())
            if index == 0x6064:
                return round(s.load_counts)
            return 0
        if index == 0x6077:
            return self.applied_permille
        if index == 0x603F:
            return self.fault_code
        if index == 0x1001:
            return 0x01 if self.state in (State.FAULT, State.FAULT_REACTION_ACTIVE) else 0
        return None

    def _on_read(self, index: int, subindex: int, od: Any) -> int | None:
        with self._lock:
            return self._live(index)

    def _on_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        with self._lock:
            value = od.decode_raw(data)
            t = time.monotonic_ns()
            if index == 0x6040:
                self._on_controlword(int(value), t)
            elif index == 0x6071:
                self.target_permille = int(value)
                self.received.append((t, self.target_permille))
                if self.state is State.OPERATION_ENABLED:
                    if self.mode == MODE_PT:
                        self._apply(self.target_permille, t, t)
                    elif self.mode == MODE_CST:
                        self._pending = (t, self.target_permille)
            elif index == 0x6060:
                self.mode = int(value)
            elif index == 0x1016 and subindex == 1:
                v = int(value)
                self._hb_producer = (v >> 16) & 0x7F or None
                self._hb_ms = v & 0xFFFF
                self._hb_last_ns = None
                self._hb_tripped = False
                if self._hb_producer is not None:
                    self.network.subscribe(0x700 + self._hb_producer, self._on_heartbeat)

    def _od_int(self, index: int) -> int:
        return int(self.node.sdo[index].raw)

    # -- CiA 402 ---------------------------------------------------------------------------
    def _on_controlword(self, cw: int, t: int) -> None:
        old_cw, self.controlword = self.controlword, cw
        s = self.state
        if s is State.FAULT:
            if cw & 0x80 and not old_cw & 0x80:
                self.fault_code = 0
                self.state = State.SWITCH_ON_DISABLED
            return
        if s is State.FAULT_REACTION_ACTIVE:
            return
        if cw & 0x80:
            return  # fault reset outside FAULT: no transition
        if not cw & 0x02:  # disable voltage
            self.state = State.SWITCH_ON_DISABLED
        elif not cw & 0x04:  # quick stop
            if s is State.OPERATION_ENABLED:
                self._quick_stop()
            elif s in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON):
                self.state = State.SWITCH_ON_DISABLED
        elif cw & 0x07 == 0x06:  # shutdown (bit 3: either)
            if s in (State.SWITCH_ON_DISABLED, State.SWITCHED_ON, State.OPERATION_ENABLED):
                self.state = State.READY_TO_SWITCH_ON
        elif cw & 0x0F == 0x07:  # switch on / disable operation
            if s in (State.READY_TO_SWITCH_ON, State.OPERATION_ENABLED):
                self.state = State.SWITCHED_ON
        elif cw & 0x0F == 0x0F:  # enable operation (from QSA only with 0x605A 5..8)
            qs_back = s is State.QUICK_STOP_ACTIVE and self._od_int(0x605A) in (5, 6, 7, 8)
            if s is State.SWITCHED_ON or qs_back:
                self.state = State.OPERATION_ENABLED
        if self.state is not State.OPERATION_ENABLED:
            self._apply(0, t, t)

    def _quick_stop(self) -> None:
        self.state = State.QUICK_STOP_ACTIVE
        t = time.monotonic_ns()
        self._apply(0, t, t)
        if self._od_int(0x605A) not in (5, 6, 7, 8):
            self.state = State.SWITCH_ON_DISABLED  # ramp done at once; then disabled

    def _apply(self, permille: int, t_rx: int, t_applied: int) -> None:
        self._pending = None
        if permille != self.applied_permille:
            self.applied.append((t_rx, t_applied, permille))
        self.applied_permille = permille
        effort = max(-1.0, min(1.0, permille / self.full_scale_permille))
        self.source.set_effort(t_applied, effort)

    def _emcy(self, code: int) -> None:
        self.emcy_sent.append(code)
        with contextlib.suppress(Exception):  # a pulled cable has no bus to send on
            self.node.emcy.send(code, 0x01)

    def inject_fault(self, code: int = 0x2310) -> None:
        """An internal fault: EMCY ``code``, FAULT, torque off."""
        with self._lock:
            self.fault_code = code
            self.state = State.FAULT
            t = time.monotonic_ns()
            self._apply(0, t, t)
            self._emcy(code)

    def _connection_lost(self) -> None:
        option = self._od_int(0x6007)
        self._emcy(EMCY_HEARTBEAT)
        if option == 1:
            self.fault_code = EMCY_HEARTBEAT
            self.state = State.FAULT
        elif option == 2:
            self.state = State.SWITCH_ON_DISABLED
        elif option == 3:
            if self.state is State.OPERATION_ENABLED:
                self._quick_stop()
            elif self.state in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON):
                self.state = State.SWITCH_ON_DISABLED
        if self.state is not State.OPERATION_ENABLED:
            t = time.monotonic_ns()
            self._apply(0, t, t)

    # -- bus events ----------------------------------------------------------------------
    def _on_rpdo(self, pdo: Any) -> None:
        with self._lock:
            if len(pdo.data) * 8 < pdo.length:
                self._emcy(EMCY_PDO_LENGTH)
                return
            for var in pdo.map:
                if var.length:
                    self.node.set_data(var.index, var.subindex, var.get_data())

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self._hb_producer is not None and can_id == 0x700 + self._hb_producer:
            self._hb_last_ns = time.monotonic_ns()

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self._lock:
            self.syncs += 1
            t = time.monotonic_ns()
            if self._pending is not None:
                t_rx, permille = self._pending
                self._apply(permille, t_rx, t)
            if self.node.nmt.state != "OPERATIONAL":
                return
            for pdo in self.node.tpdo.map.values():
                if not pdo.enabled or pdo.trans_type is None or not 1 <= pdo.trans_type <= 240:
                    continue
                if self.syncs % pdo.trans_type:
                    continue
                for var in pdo.map:
                    if var.length:
                        value = self._live(var.index)
                        var.raw = value if value is not None else var.od.default or 0
                if self.garbage_tpdo:
                    self.network.send_message(pdo.cob_id, bytes(pdo.data[:3]))
                else:
                    pdo.transmit()

    def _watch(self, period_s: float) -> None:
        while not self._stop.wait(period_s):
            with self._lock:
                self.source.sample(time.monotonic_ns())  # keep the plant moving
                last = self._hb_last_ns
                late = last is not None and time.monotonic_ns() - last > self._hb_ms * 1_000_000
                if self._hb_ms and late and not self._hb_tripped:
                    self._hb_tripped = True
                    self._connection_lost()

    # -- drills and teardown -------------------------------------------------------------
    def pull_cable(self) -> None:
        self.bus.pulled = True

    def set_garbage_tpdo(self, on: bool) -> None:
        self.garbage_tpdo = on

    def close(self) -> None:
        self._stop.set()
        self._watchdog.join(timeout=1.0)
        self.node.nmt.stop_heartbeat()
        self.network.disconnect()

    def status(self) -> dict[str, Any]:
        with self._lock:
            return {
                "state": self.state.value,
                "nmt": self.node.nmt.state,
                "mode": self.mode,
                "target_permille": self.target_permille,
                "applied_permille": self.applied_permille,
                "fault_code": self.fault_code,
                "syncs": self.syncs,
                "emcy_sent": list(self.emcy_sent),
                "heartbeat_consumer": (self._hb_producer, self._hb_ms, self._hb_tripped),
            }

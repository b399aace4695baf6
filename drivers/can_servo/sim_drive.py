"""A simulated CiA 402 servo drive: a canopen LocalNode on python-can, running a plant.

Object dictionary: ``sim_drive.eds`` beside this file, or any CiA 402 EDS (``eds``): objects
optional in CiA 301/402 that the EDS lacks take the defaults noted below. canopen's LocalNode
serves SDO and
NMT and produces the heartbeat (0x1017) and EMCY, but its PDOs are not wired to its object
dictionary (canopen issues #145/#166/#558), so this module does the rest itself:

* NMT: on reset node/communication it sends the boot-up frame, reloads defaults and enters
  PRE-OPERATIONAL (heartbeat starts at the 0x1017 period); PDO maps are re-read from the OD
  on every NMT start, so a host's PDO configuration by SDO takes effect then.
* RPDO: ``rpdo[n].add_callback``; a frame shorter than its mapping is not processed and
  raises EMCY 0x8210 (PDO length error); otherwise each mapped value is written into the
  OD with ``set_data``, which runs the same handlers as an SDO write: on reception for
  transmission type 254/255, at the next SYNC for types 1..240 (the last frame received).
* CiA 402 state machine (controlword 0x6040 -> statusword 0x6041) with quick stop per
  0x605A (2: quick stop, then SWITCH ON DISABLED; 5/6: stay in QUICK STOP ACTIVE) and fault
  reset on a rising bit 7. Outside OPERATION ENABLED the applied torque is 0. Without
  0x605A the quick stop acts as option 2. ``enable_delay_s`` holds SWITCHED ON that long
  after "enable operation" (a real drive closing its current loop). Statusword bit 9
  (remote) is ``remote``.
* Torque: in mode 4 (profile torque) a new 0x6071 starts, on reception, a ramp at the
  torque slope 0x6087 (per-mille/s; :mod:`~drivers.can_servo.sim_torque`; a drive's
  profile-torque ramp, which the host must set); in mode 10 (cyclic synchronous torque) it
  steps at the next SYNC. |torque| is clamped at 0x6072 (max torque) silently, as a drive
  does. ``applied`` logs (t_received_ns, t_change_starts_ns, per-mille) and ``ramp`` holds
  every torque segment, for the pulse-edge timing measurement. Applied torque drives the
  plant (effort = torque_permille / ``full_scale_permille``), updated on every SYNC and
  watchdog tick while a ramp runs.
* TPDO: on each SYNC (0x80) while OPERATIONAL, every valid TPDO with transmission type
  1..240 is filled from the live values (0x6041, 0x6061, 0x6064 = round(load counts),
  0x606C, 0x6077) and transmitted, unless its inhibit time (sub 3, 100 us units) has not
  passed since its last transmission (some drives, iPOS among them, apply it to
  synchronous PDOs too; the host must set it to 0).
* Heartbeat consumer 0x1016 (node << 16 | ms): once the producer's first heartbeat arrived,
  a gap longer than ms raises EMCY 0x8130 and acts per 0x6007 (1 fault, 2 disable voltage,
  3 quick stop; 0 nothing; without 0x6007: 1, the CiA 402 default).
* Node guarding (0x100C guard time ms, 0x100D life time factor): a remote frame on 0x700 +
  node is answered with the NMT state and a toggle bit 7; once the first came, a gap longer
  than guard time x factor (both non-zero) acts as a lost heartbeat.
* Fault drills: ``inject_fault(code)`` (EMCY + FAULT, register 0x01), ``send_warning(code)``
  (EMCY with register 0: no state change), ``tpdo_map_slots`` (a firmware that accepts a
  longer TPDO map but reports and keeps only that many entries), ``pull_cable()`` (the
  drive neither
  sends nor receives: it drops off the bus), ``set_garbage_tpdo(True)`` (3-byte TPDOs).
"""

from __future__ import annotations

import contextlib
import struct
import threading
import time
from pathlib import Path
from typing import Any

import canopen

from drivers.can_servo.cia402 import State
from drivers.can_servo.sim_od import DriveObjectDictionary
from drivers.can_servo.sim_torque import TorqueRamp
from drivers.can_servo.sim_watch import CableBus, GuardListener, HostWatch
from drivers.emulators.source import AxisSource, SimpleAxis

EDS_PATH = str(Path(__file__).with_name("sim_drive.eds"))

EMCY_HEARTBEAT = 0x8130
EMCY_PDO_LENGTH = 0x8210


class SimulatedDrive(DriveObjectDictionary):
    """A CiA 402 drive on the virtual bus ``channel`` (node ``node_id``)."""

    def __init__(
        self,
        channel: str,
        node_id: int = 1,
        source: AxisSource | None = None,
        *,
        supports_cst: bool | None = None,
        full_scale_permille: int = 1000,
        eds: str = EDS_PATH,
        watchdog_period_s: float = 0.002,
        enable_delay_s: float = 0.0,
        tpdo_map_slots: int | None = None,
    ) -> None:
        self.node_id = node_id
        self.source: AxisSource = source if source is not None else SimpleAxis()
        self.full_scale_permille = full_scale_permille
        self.supports_cst = supports_cst
        self.enable_delay_s = enable_delay_s
        self.tpdo_map_slots = tpdo_map_slots
        self.remote = True
        self.ramp = TorqueRamp()
        self._enable_at_ns: int | None = None
        self.watch = HostWatch()
        self._tpdo_last_ns: dict[int, int] = {}
        self._tpdo_inhibit_ns: dict[int, int] = {}
        self._rpdo_sync: dict[int, bytes] = {}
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
        self._pdo_callbacks_added: set[int] = set()
        node: Any = self.node
        node.add_write_callback(self._on_write)
        node.add_read_callback(self._on_read)
        self._restrict_modes()
        self.network.connect()  # a given bus: starts the notifier only
        assert self.network.notifier is not None  # connect() made it
        self.network.notifier.add_listener(GuardListener(0x700 + node_id, self.on_guard_request))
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
        self.watch.reset()

    def _restrict_modes(self) -> None:
        if self.supports_cst is False and 0x6502 in self.node.object_dictionary:
            self.node.data_store.setdefault(0x6502, {})[0] = struct.pack("<I", 0x08)

    def _reset_application(self) -> None:
        self.node.data_store.clear()
        self._restrict_modes()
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
        self._rpdo_sync.clear()
        for n, pdo in self.node.tpdo.map.items():
            comm = self.node.object_dictionary[pdo.com_record.od.index]
            inhibit = int(self.node.sdo[comm.index][3].raw) if 3 in comm.subindices else 0
            self._tpdo_inhibit_ns[n] = inhibit * 100_000
        for n, pdo in self.node.rpdo.map.items():
            if n not in self._pdo_callbacks_added:
                pdo.add_callback(self._on_rpdo)
                self._pdo_callbacks_added.add(n)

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
            qs_back = s is State.QUICK_STOP_ACTIVE and self._od_int(0x605A, 2) in (5, 6, 7, 8)
            if s is State.SWITCHED_ON and self.enable_delay_s > 0:
                if self._enable_at_ns is None:
                    self._enable_at_ns = t + round(self.enable_delay_s * 1e9)
            elif s is State.SWITCHED_ON or qs_back:
                self.state = State.OPERATION_ENABLED
        if cw & 0x0F != 0x0F:
            self._enable_at_ns = None
        if self.state is not State.OPERATION_ENABLED:
            self._apply(0, t, t)

    def _quick_stop(self) -> None:
        self.state = State.QUICK_STOP_ACTIVE
        t = time.monotonic_ns()
        self._apply(0, t, t)
        if self._od_int(0x605A, 2) not in (5, 6, 7, 8):
            self.state = State.SWITCH_ON_DISABLED  # ramp done at once; then disabled

    def _apply(self, permille: int, t_rx: int, t_applied: int, ramped: bool = False) -> None:
        """Torque ``permille`` from ``t_applied``: a ramp at 0x6087 (``ramped``) or a step."""
        self._pending = None
        limit = self._od_int(0x6072, 32767)
        permille = max(-limit, min(limit, permille))
        if permille != self.applied_permille:
            self.applied.append((t_rx, t_applied, permille))
        self.applied_permille = permille
        if ramped:
            self.ramp.set(t_applied, permille, self._od_int(0x6087))
        else:
            self.ramp.set(t_applied, permille, 0)
        self._drive_plant(t_applied)

    def _drive_plant(self, t: int) -> None:
        effort = max(-1.0, min(1.0, self.ramp.at(t) / self.full_scale_permille))
        self.source.set_effort(t, effort)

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

    def send_warning(self, code: int = 0x4210) -> None:
        """A warning EMCY (error register 0): no state change."""
        with self._lock:
            self.emcy_sent.append(code)
            with contextlib.suppress(Exception):
                self.node.emcy.send(code, 0x00)

    def _connection_lost(self) -> None:
        option = self._od_int(0x6007, 1)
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
            if pdo.trans_type is not None and 1 <= pdo.trans_type <= 240:
                self._rpdo_sync[id(pdo)] = bytes(pdo.data)  # taken at the next SYNC
                return
            self._rpdo_take(pdo)

    def _rpdo_take(self, pdo: Any) -> None:
        for var in pdo.map:
            if var.length:
                self.node.set_data(var.index, var.subindex, var.get_data())

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        self.watch.heartbeat(can_id)

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self._lock:
            self.syncs += 1
            t = time.monotonic_ns()
            for pdo in self.node.rpdo.map.values():
                frame = self._rpdo_sync.pop(id(pdo), b"")
                if frame:
                    pdo.data = bytearray(frame)
                    self._rpdo_take(pdo)
            self._tick(t)
            if self._pending is not None:
                t_rx, permille = self._pending
                self._apply(permille, t_rx, t)
            if self.node.nmt.state != "OPERATIONAL":
                return
            for n, pdo in self.node.tpdo.map.items():
                if not pdo.enabled or pdo.trans_type is None or not 1 <= pdo.trans_type <= 240:
                    continue
                if self.syncs % pdo.trans_type:
                    continue
                inhibit = self._tpdo_inhibit_ns.get(n, 0)
                if inhibit and t - self._tpdo_last_ns.get(n, 0) < inhibit:
                    continue
                self._tpdo_last_ns[n] = t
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
                now = time.monotonic_ns()
                self._tick(now)
                self.source.sample(now)  # keep the plant moving
                life_ns = self._od_int(0x100C) * self._od_int(0x100D) * 1_000_000
                if self.watch.lost(now, life_ns):
                    self._connection_lost()

    def _tick(self, t: int) -> None:
        """Time-driven changes: the enable delay ending, a torque ramp moving."""
        if self._enable_at_ns is not None and t >= self._enable_at_ns:
            self._enable_at_ns = None
            if self.state is State.SWITCHED_ON:
                self.state = State.OPERATION_ENABLED
        if self.ramp.segments[-1].slope:
            self._drive_plant(t)

    def on_guard_request(self) -> None:
        """A node-guarding remote frame: answer with the NMT state and the toggle bit."""
        with self._lock:
            reply = self.watch.guard(self.node.nmt._state)
        with contextlib.suppress(Exception):
            self.network.send_message(0x700 + self.node_id, reply)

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
        w = self.watch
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
                "heartbeat_consumer": (w.producer, w.consumer_ms, w.tripped),
                "guarded": w.guard_last_ns is not None,
            }

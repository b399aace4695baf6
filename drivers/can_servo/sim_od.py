"""The simulated drive's object dictionary as the host sees it (a part of SimulatedDrive).

canopen's LocalNode calls ``_on_read`` before an SDO upload and ``_on_write`` on every SDO
download or RPDO value written into the OD. Reads of the live objects come from the drive's
state, not the data store:
    0x6041  statusword = STATUSWORD[state] | bit 9 if remote | bit 4 (voltage) in READY TO
            SWITCH ON, SWITCHED ON, OPERATION ENABLED, QUICK STOP ACTIVE
    0x6061  the mode in force; 0x6064 round(load counts) of the plant; 0x606C 0;
    0x6077  the torque ramp's value now (per-mille); 0x603F the fault code;
    0x1001  0x01 in FAULT or FAULT REACTION ACTIVE, else 0
A TPDO map count (0x1A0n:0) reads at most ``tpdo_map_slots`` (a truncating firmware); a
number the EDS gives no value reads 0. Writes act: 0x6040 runs the CiA 402 state machine,
0x6071 starts a PT ramp now or (CST) waits for the next SYNC, 0x6060 sets the mode, 0x1016:1
starts watching the producer's heartbeat.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from drivers.can_servo.cia402 import STATUSWORD, State
from drivers.can_servo.sim_torque import TorqueRamp
from drivers.can_servo.sim_watch import HostWatch
from drivers.emulators.source import AxisSource

MODE_PT = 4
MODE_CST = 10
SW_VOLTAGE = 0x0010
SW_REMOTE = 0x0200


class DriveObjectDictionary:
    """The OD-access half of :class:`~drivers.can_servo.sim_drive.SimulatedDrive`."""

    state: State
    remote: bool
    mode: int
    fault_code: int
    target_permille: int
    tpdo_map_slots: int | None
    source: AxisSource
    ramp: TorqueRamp
    watch: HostWatch
    node: Any
    network: Any
    received: list[tuple[int, int]]
    _pending: tuple[int, int] | None
    _lock: threading.RLock

    def _on_controlword(self, cw: int, t: int) -> None:
        raise NotImplementedError  # SimulatedDrive's CiA 402 state machine

    def _apply(self, permille: int, t_rx: int, t_applied: int, ramped: bool = False) -> None:
        raise NotImplementedError  # SimulatedDrive's torque

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        raise NotImplementedError  # SimulatedDrive's heartbeat consumer

    # -- OD access -----------------------------------------------------------------------
    def _live(self, index: int) -> int | None:
        if index == 0x6041:
            sw = STATUSWORD[self.state] | (SW_REMOTE if self.remote else 0)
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
            return round(self.ramp.at(time.monotonic_ns()))
        if index == 0x603F:
            return self.fault_code
        if index == 0x1001:
            return 0x01 if self.state in (State.FAULT, State.FAULT_REACTION_ACTIVE) else 0
        return None

    def _on_read(self, index: int, subindex: int, od: Any) -> int | None:
        with self._lock:
            live = self._live(index)
            if live is not None:
                return live
            if 0x1A00 <= index <= 0x1A03 and subindex == 0 and self.tpdo_map_slots is not None:
                kept = self.node.data_store.get(index, {}).get(0, od.encode_raw(od.default or 0))
                return min(int(od.decode_raw(kept)), self.tpdo_map_slots)  # firmware truncates
            stored = subindex in self.node.data_store.get(index, {})
            if not stored and od.default is None and od.value is None and od.data_type < 9:
                return 0  # a number the EDS gives no value (a serial, a measurement)
            return None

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
                        self._apply(self.target_permille, t, t, ramped=True)
                    elif self.mode == MODE_CST:
                        self._pending = (t, self.target_permille)
            elif index == 0x6060:
                self.mode = int(value)
            elif index == 0x1016 and subindex == 1:
                producer = self.watch.consume(int(value))
                if producer is not None:
                    self.network.subscribe(0x700 + producer, self._on_heartbeat)

    def _od_int(self, index: int, absent: int = 0) -> int:
        if index not in self.node.object_dictionary:
            return absent
        return int(self.node.sdo[index].raw)

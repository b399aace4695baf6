"""What the drive tells the host, and the faults read from it (a part of CanServoDriver).

Bus callbacks run in canopen's notifier thread: they record, never raise.
    TPDO1      (statusword u16, position i32[, torque actual i16]) little-endian; any other
               length is a problem (malformed); each one bumps ``_tpdo_seq`` and wakes
               ``_wait_tpdo``
    0x700+id   one byte: heartbeat / boot-up (state 0) / node-guarding reply (bit 7 toggles)
    EMCY       8 bytes; error register bit 0 (generic) set: an error, a fault here;
               register 0 with a code: a warning (kept, the last 16); code 0: error reset
``_check_faults(active)`` raises :class:`DriverFault` on the first of: a recorded problem, an
EMCY error, canopen's receive thread gone, the drive's heartbeat or guard reply older than
``drive_heartbeat_timeout_ms``, NMT not OPERATIONAL after start, no TPDO for
``tpdo_timeout_ms``, and (``active``) the statusword in FAULT, bit 9 (remote) clear, or a
state other than OPERATION ENABLED.
"""

from __future__ import annotations

import struct
import threading
import time
from typing import Any

from drivers.base import DriverFault
from drivers.can_servo.cia402 import SW_FAULT, State, decode
from drivers.can_servo.od_setup import Setup
from drivers.can_servo.params import CanServoParams
from drivers.can_servo.report import SW_REMOTE

NMT_OPERATIONAL = 5
ERR_REG_GENERIC = 0x01
_TPDO = struct.Struct("<Hih")  # statusword, position, torque actual
_TPDO_NO_TORQUE = struct.Struct("<Hi")  # a drive without 0x6077


class DriveInputs:
    """The receiving half of :class:`~drivers.can_servo.driver.CanServoDriver`."""

    p: CanServoParams
    setup: Setup
    network: Any
    _tpdo_cv: threading.Condition
    _bootup: threading.Event
    _tpdo_seq: int
    _tpdo_ns: int
    _statusword: int
    _position: int
    _torque: int
    _hb_ns: int
    _hb_state: int | None
    _nmt_operational: bool
    _problem: str | None
    _emcy: list[str]
    emcy_warnings: list[str]

    # -- bus callbacks (notifier thread): record, never raise ---------------------------
    def _flag(self, problem: str) -> None:
        if self._problem is None:
            self._problem = problem

    def _on_tpdo(self, pdo: Any) -> None:
        data = bytes(pdo.data)
        size = _TPDO.size if self.setup.tpdo_has_torque else _TPDO_NO_TORQUE.size
        if len(data) != size:
            self._flag(f"malformed TPDO 0x{pdo.cob_id:X}: {len(data)} bytes (expected {size})")
            return
        if self.setup.tpdo_has_torque:
            sw, pos, torque = _TPDO.unpack(data)
        else:
            (sw, pos), torque = _TPDO_NO_TORQUE.unpack(data), 0
        with self._tpdo_cv:
            self._statusword, self._position, self._torque = sw, pos, torque
            self._tpdo_ns = time.monotonic_ns()
            self._tpdo_seq += 1
            self._tpdo_cv.notify_all()

    def _check_heartbeat_frame(self, can_id: int, data: bytearray, ts: float) -> None:
        """A heartbeat, a boot-up, or a node-guarding reply (bit 7 toggles): one byte."""
        if len(data) != 1:
            self._flag(f"malformed heartbeat 0x{can_id:X}: {len(data)} bytes (expected 1)")
            return
        self._hb_ns = time.monotonic_ns()
        self._hb_state = data[0] & 0x7F
        if self._hb_state == 0:
            self._bootup.set()

    def _check_emcy_frame(self, can_id: int, data: bytearray, ts: float) -> None:
        if len(data) != 8:
            self._flag(f"malformed EMCY 0x{can_id:X}: {len(data)} bytes (expected 8)")

    def _on_emcy(self, entry: Any) -> None:
        """Error register bit 0 (generic error) set: an error, a fault here. Register 0 with
        a code: a warning (kept, not a fault; a real fault also shows in the statusword).
        Code 0: error reset."""
        if entry.code == 0:
            return
        desc = entry.get_desc() or "vendor"
        text = f"0x{entry.code:04X} ({desc}, register 0x{entry.register:02X})"
        if entry.register & ERR_REG_GENERIC:
            self._emcy.append(text)
        else:
            self.emcy_warnings.append(text)
            del self.emcy_warnings[:-16]

    def _wait_tpdo(self, seq: int, timeout_s: float) -> bool:
        with self._tpdo_cv:
            return self._tpdo_cv.wait_for(lambda: self._tpdo_seq > seq, timeout_s)

    def _check_faults(self, active: bool) -> None:
        p, now = self.p, time.monotonic_ns()
        if self._problem is not None:
            raise DriverFault(f"can-servo: {self._problem}")
        if self._emcy:
            raise DriverFault(f"can-servo: drive EMCY {', '.join(self._emcy)}")
        if self.network is not None:
            try:
                self.network.check()
            except Exception as exc:
                raise DriverFault(f"can-servo: CAN receive thread died: {exc}") from exc
        if self._hb_ns and now - self._hb_ns > p.drive_heartbeat_timeout_ms * 1_000_000:
            raise DriverFault(
                f"can-servo: drive heartbeat lost ({(now - self._hb_ns) / 1e6:.0f} ms > "
                f"{p.drive_heartbeat_timeout_ms} ms): the drive dropped off the bus"
            )
        if self._nmt_operational and self._hb_state != NMT_OPERATIONAL:
            raise DriverFault(
                f"can-servo: drive NMT state {self._hb_state} (expected 5, OPERATIONAL): "
                "it rebooted or was stopped"
            )
        if self._tpdo_ns and now - self._tpdo_ns > p.tpdo_timeout_ms * 1_000_000:
            raise DriverFault(f"can-servo: no TPDO for {(now - self._tpdo_ns) / 1e6:.0f} ms")
        if self._statusword & SW_FAULT and decode(self._statusword) is State.FAULT and active:
            raise DriverFault(f"can-servo: drive FAULT (statusword 0x{self._statusword:04X})")
        if active and not self._statusword & SW_REMOTE:
            raise DriverFault(
                f"can-servo: drive left remote control (statusword 0x{self._statusword:04X}, "
                "bit 9 clear): it no longer obeys the controlword"
            )
        if active:
            st = decode(self._statusword)
            if st is not State.OPERATION_ENABLED:
                shown = st.value if st else f"0x{self._statusword:04X}"
                raise DriverFault(f"can-servo: drive left OPERATION ENABLED ({shown})")

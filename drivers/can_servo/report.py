"""What can-servo tells outside the control loop: ``aicd probe`` lines, and the quick stop of
``aicd safe-stop`` (a driver that never configured, the daemon dead).

emergency_quick_stop: on a bus of its own, SDO 0x6071 = 0 and 0x6040 = 0x0002 (expedited,
any PDO mapping) and RPDO1 = (0x0002, 0); DriverError if no SDO answer arrives within
``sdo_timeout_s`` (the drive's own host-loss reaction is then what is left).
"""

from __future__ import annotations

import struct
import time
from typing import Any

import can

from drivers.base import DriverError
from drivers.can_servo.cia402 import CW_QUICK_STOP, decode
from drivers.can_servo.od_setup import MODE_BITS, OPTIONAL, Setup, has
from drivers.can_servo.params import CanServoParams, open_bus

SW_REMOTE = 0x0200
_RPDO = struct.Struct("<Hh")  # controlword, target torque


def probe_lines(
    p: CanServoParams, s: Setup, od: Any, statusword: int, hb_state: int | None, sim: Any
) -> list[str]:
    ident = s.identity
    st = decode(statusword)
    sm = s.supported_modes
    modes = ", ".join(n for bit, n in MODE_BITS if sm is not None and sm & bit) or "-"
    offered = [f"0x{i:04X}" for i in OPTIONAL if has(od, i)]
    absent = [f"0x{i:04X} {n}" for i, n in OPTIONAL.items() if not has(od, i)]
    labels = (
        ("vendor_id", "vendor"),
        ("product_code", "product"),
        ("revision", "revision"),
        ("serial", "serial"),
        ("device_type", "device type"),
    )
    ident_txt = ", ".join(f"{n} 0x{ident[k]:08X}" for k, n in labels if k in ident)
    rise = (
        f"; a 0->1000 per-mille edge takes {1e3 * 1000 / s.torque_slope:.3g} ms"
        if s.torque_slope
        else ""
    )
    lines = [
        f"CAN {p.interface}:{p.channel}, node {p.node_id}"
        + (" (simulated drive)" if sim is not None else ""),
        f"identity 0x1018: {ident_txt}",
        "supported modes 0x6502: "
        + (f"0x{sm:08X} ({modes})" if sm is not None else "absent")
        + f"; using mode {s.op_mode}",
        f"optional objects offered: {', '.join(offered) or '-'}; absent: "
        f"{', '.join(absent) or '-'}",
        f"host-loss stop: {s.host_loss}"
        + (
            f" (drive stops {p.guard_time_ms * p.life_time_factor} ms after our last guard)"
            if s.host_loss == "node_guarding"
            else f" (drive stops {p.drive_consumer_timeout_ms} ms after our last heartbeat)"
            if s.host_loss == "heartbeat"
            else " (THE DRIVE KEEPS ITS LAST TORQUE IF THIS HOST DIES)"
        ),
        f"rated torque 0x6076: {s.rated_torque_mnm} mNm; max torque 0x6072: "
        f"{s.max_torque_permille} per-mille; torque slope 0x6087: {s.torque_slope}{rise}; "
        f"interpolation 0x60C2: {s.interpolation}",
        f"state {st.value if st else '?'} (statusword 0x{statusword:04X}, remote "
        f"{'yes' if statusword & SW_REMOTE else 'NO'}); NMT {hb_state}",
    ]
    return lines + [f"note: {n}" for n in s.notes]


def emergency_quick_stop(p: CanServoParams) -> None:
    """Quick stop from a driver that never configured (``aicd safe-stop`` after the
    daemon died): on a bus of its own, SDO 0x6071 = 0 and 0x6040 = 0x0002 (expedited,
    any PDO mapping) and RPDO1 = (0x0002, 0); DriverError if no SDO answer arrives
    within ``sdo_timeout_s`` (the drive's own 0x6007 reaction is then what is left)."""
    if p.simulated_drive is not None:
        return  # the simulated drive lived in the process that died
    nid = p.node_id
    with open_bus(p) as bus:
        for index, value in ((0x6071, 0), (0x6040, CW_QUICK_STOP)):
            req = struct.pack("<BHBH2x", 0x2B, index, 0, value & 0xFFFF)
            bus.send(can.Message(arbitration_id=0x600 + nid, data=req, is_extended_id=False))
        rpdo = _RPDO.pack(CW_QUICK_STOP, 0)
        bus.send(can.Message(arbitration_id=0x200 + nid, data=rpdo, is_extended_id=False))
        answers = 0
        end = time.monotonic() + p.sdo_timeout_s
        while answers < 2 and time.monotonic() < end:
            msg = bus.recv(timeout=max(0.0, end - time.monotonic()))
            if msg is not None and msg.arbitration_id == 0x580 + nid:
                answers += 1
    if answers < 2:
        raise DriverError(
            f"can-servo: node {nid} did not answer the quick-stop SDOs on "
            f"{p.interface}:{p.channel} (off the bus? it stops itself when the host's "
            "heartbeat is lost, 0x6007)"
        )

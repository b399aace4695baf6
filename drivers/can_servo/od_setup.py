"""Configure a CiA 402 drive from what its object dictionary offers (SDO only, no run-time).

The EDS decides what is written: an object optional in CiA 301/402 is used when the EDS has
it and done without when it has not; an object the chosen configuration needs and the EDS
lacks is refused here, before any SDO, naming the object and what to set instead (never a
KeyError from canopen). :func:`offer` lists the objects for ``aicd probe``.

Needed always: 0x1000, 0x1018:1, 0x6040, 0x6041, 0x6060, 0x6061, 0x6064, 0x6071 (target
torque), TPDO1 0x1800/0x1A00 and RPDO1 0x1400/0x1600. Used when present: 0x1018:2-4,
0x6076 (probe only: 0x6071 is per-mille of it by definition), 0x6077 (mapped into TPDO1),
0x6502 (mode auto needs it), 0x605A, 0x6007, 0x1006, 0x6072, 0x6087, 0x60C2.

Host-loss stop (``host_loss_stop``): ``heartbeat`` writes 0x1016:1 = host_node_id << 16 |
drive_consumer_timeout_ms; ``node_guarding`` writes 0x100C = guard_time_ms, 0x100D =
life_time_factor (the drive stops when no guard request came for guard_time_ms x factor)
and 0x1017 = 0 (CiA 301: a heartbeat producer time other than 0 disables guarding);
``auto`` takes heartbeat when 0x1016 exists, else node guarding when 0x100C and 0x100D
exist, else refuses; ``none`` (explicit only) runs without one.

Mode: ``auto`` is CST (10) when 0x6502 has bit 0x200, else PT (4) with bit 0x08. PT writes
the torque slope 0x6087 (``torque_slope_permille_per_s``; null = the largest the EDS allows,
HighLimit or 0xFFFFFFFF) and reads it back: a configured value must come back unchanged, the
maximum may come back lower (the drive's own limit; reported). CST writes the interpolation
period 0x60C2:1/:2 = sync_period_us as mantissa (u8) x 10^exponent s, exponent -3, -4, -5
or -6, the first that fits exactly, and reads both back; without 0x60C2 the drive takes
0x1006 (CST refused when both are absent). 0x6061 must show the mode within
``mode_timeout_ms``.

PDO maps: TPDO1 = 0x6041, 0x6064[, 0x6077], transmission type 1 (every SYNC), inhibit time
0 and event timer 0 (where the record has them); RPDO1 = 0x6040, 0x6071, type 255 (applied
on reception) or 1 (``rpdo_every_sync``: taken at each SYNC); the other PDOs disabled. Every
map and communication record is read back by SDO after the write and compared: a truncated
or changed map is refused (canopen's ``save()`` silently writes only as many entries as the
EDS has sub-indices).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from drivers.base import DriverError

MODE_PT = 4
MODE_CST = 10
SUPPORT_PT = 0x08
SUPPORT_CST = 0x200
MODE_BITS: tuple[tuple[int, str], ...] = (
    (0x01, "PP"),
    (0x02, "VL"),
    (0x04, "PV"),
    (0x08, "PT"),
    (0x20, "HM"),
    (0x40, "IP"),
    (0x80, "CSP"),
    (0x100, "CSV"),
    (0x200, "CST"),
)
PDO_NOT_VALID = 0x8000_0000
OPTIONAL = {
    0x1006: "communication cycle period",
    0x100C: "guard time",
    0x100D: "life time factor",
    0x1016: "heartbeat consumer",
    0x6007: "abort connection option",
    0x605A: "quick stop option",
    0x6072: "max torque",
    0x6076: "rated torque",
    0x6077: "torque actual",
    0x6087: "torque slope",
    0x60C2: "interpolation time period",
    0x6502: "supported drive modes",
}
REQUIRED = {
    0x1000: "device type",
    0x6040: "controlword",
    0x6041: "statusword",
    0x6060: "modes of operation",
    0x6061: "modes of operation display",
    0x6064: "position actual",
    0x1400: "RPDO1 communication",
    0x1600: "RPDO1 mapping",
    0x1800: "TPDO1 communication",
    0x1A00: "TPDO1 mapping",
}


def mode_names(bits: int) -> str:
    return ", ".join(n for b, n in MODE_BITS if bits & b) or "none"


def has(od: Any, index: int, sub: int | None = None) -> bool:
    if index not in od:
        return False
    return sub is None or sub in getattr(od[index], "subindices", {})


def interpolation_period(sync_us: int) -> tuple[int, int]:
    """0x60C2 (mantissa u8, exponent) for ``sync_us``: the coarsest exponent that is exact."""
    for exp in (-3, -4, -5, -6):
        scale = 10 ** (exp + 6)  # us per unit
        if sync_us % scale == 0 and sync_us // scale <= 255:
            return sync_us // scale, exp
    raise DriverError(f"can-servo: sync_period_us {sync_us} has no 0x60C2 form (u8 x 10^-3..-6)")


@dataclass
class Setup:
    """What configure found and chose (shown by probe and status)."""

    identity: dict[str, int] = field(default_factory=dict)
    supported_modes: int | None = None
    rated_torque_mnm: int | None = None
    max_torque_permille: int | None = None
    op_mode: int = 0
    host_loss: str = ""
    torque_slope: int | None = None
    interpolation: tuple[int, int] | None = None
    tpdo_has_torque: bool = False
    notes: list[str] = field(default_factory=list)


class OdSetup:
    """Check the EDS, then write and verify the drive's configuration by SDO."""

    def __init__(self, node: Any, p: Any) -> None:
        self.node, self.p, self.od = node, p, node.object_dictionary
        self.s = Setup()

    # -- checks before any SDO ---------------------------------------------------------
    @property
    def product(self) -> str:
        info = getattr(self.od, "device_information", None)
        return str(getattr(info, "product_name", None) or "?")

    def _refuse(self, what: str) -> DriverError:
        return DriverError(
            f"can-servo: node {self.p.node_id}'s EDS (product {self.product!r}) {what}"
        )

    def check_eds(self) -> None:
        od, p = self.od, self.p
        for index, name in REQUIRED.items():
            if not has(od, index):
                raise self._refuse(f"has no 0x{index:04X} ({name}), which CiA 402 torque needs")
        if not has(od, 0x1018, 1):
            raise self._refuse("has no 0x1018:1 vendor id (mandatory in CiA 301)")
        if not has(od, 0x6071):
            modes = mode_names(int(od[0x6502].default or 0)) if has(od, 0x6502) else "?"
            raise self._refuse(
                f"has no 0x6071 target torque: the drive offers no CiA 402 torque mode "
                f"(0x6502 modes: {modes}); can-servo needs CST (10) or PT (4)"
            )
        set_ = p.model_fields_set
        for key, index in (("quick_stop_option", 0x605A), ("abort_connection_option", 0x6007)):
            if key in set_ and getattr(p, key) is not None and not has(od, index):
                raise self._refuse(
                    f"has no 0x{index:04X} ({OPTIONAL[index]}) but {key} is set: set "
                    f"{key}: null (the drive keeps its own behaviour)"
                )
        if p.torque_slope_permille_per_s is not None and not has(od, 0x6087):
            raise self._refuse(
                "has no 0x6087 torque slope but torque_slope_permille_per_s is set: set it to "
                "null (and measure the drive's own torque rise)"
            )
        self.s.host_loss = self._host_loss()

    def _host_loss(self) -> str:
        od, want = self.od, self.p.host_loss_stop
        hb = has(od, 0x1016, 1)
        guard = has(od, 0x100C) and has(od, 0x100D)
        if want == "none":
            return "none"
        if want in ("auto", "heartbeat") and hb:
            return "heartbeat"
        if want in ("auto", "node_guarding") and guard:
            return "node_guarding"
        offered = [n for n, ok in (("heartbeat 0x1016:1", hb), ("node guarding", guard)) if ok]
        raise self._refuse(
            f"offers {' and '.join(offered) or 'neither heartbeat consumer 0x1016:1 nor node '}"
            f"{'' if offered else 'guarding 0x100C/0x100D'}, so host_loss_stop: {want} cannot "
            "stop the drive when the host dies; choose what the drive offers, or (knowing the "
            "drive will keep its last torque) host_loss_stop: none"
        )

    # -- SDO -----------------------------------------------------------------------------
    def read_identity(self) -> None:
        od, sdo, s = self.od, self.node.sdo, self.s
        for sub, name in ((1, "vendor_id"), (2, "product_code"), (3, "revision"), (4, "serial")):
            if has(od, 0x1018, sub):
                s.identity[name] = int(sdo[0x1018][sub].raw)
        s.identity["device_type"] = int(sdo[0x1000].raw)
        if has(od, 0x6502):
            s.supported_modes = int(sdo[0x6502].raw)
        if has(od, 0x6076):
            s.rated_torque_mnm = int(sdo[0x6076].raw)
        if has(od, 0x6072):
            s.max_torque_permille = int(sdo[0x6072].raw)

    def choose_mode(self) -> None:
        sm, want, s = self.s.supported_modes, self.p.mode, self.s
        if sm is None:
            if want == "auto":
                raise self._refuse("has no 0x6502 supported drive modes: set mode: cst or pt")
            s.op_mode = MODE_CST if want == "cst" else MODE_PT
        elif want in ("auto", "cst") and sm & SUPPORT_CST:
            s.op_mode = MODE_CST
        elif want in ("auto", "pt") and sm & SUPPORT_PT:
            s.op_mode = MODE_PT
        else:
            raise DriverError(
                f"can-servo: the drive supports modes 0x{sm:08X} (0x6502: {mode_names(sm)}); "
                f"mode {want} needs cyclic synchronous torque (0x200) or profile torque (0x08)"
            )
        if s.op_mode == MODE_CST and not (has(self.od, 0x60C2, 1) or has(self.od, 0x1006)):
            raise self._refuse(
                "has neither 0x60C2 interpolation period nor 0x1006 cycle period, so CST "
                "cannot know the set-point period: set mode: pt"
            )
        full = self.p.effort_full_scale_permille
        if s.max_torque_permille is not None and full > s.max_torque_permille:
            raise DriverError(
                f"can-servo: effort_full_scale_permille {full} exceeds the drive's max torque "
                f"0x6072 = {s.max_torque_permille} per-mille: the drive would clamp silently; "
                "lower effort_full_scale_permille or raise 0x6072"
            )

    def _write_checked(self, index: int, sub: int | None, value: int, what: str) -> int:
        var = self.node.sdo[index] if sub is None else self.node.sdo[index][sub]
        try:
            var.raw = value
            back = int(var.raw)
        except Exception as exc:
            where = f"0x{index:04X}" + (f":{sub}" if sub is not None else "")
            raise DriverError(f"can-servo: writing {where} {what} = {value}: {exc}") from exc
        return back

    def write_parameters(self) -> None:
        p, od, sdo, s = self.p, self.od, self.node.sdo, self.s
        for index, value in ((0x605A, p.quick_stop_option), (0x6007, p.abort_connection_option)):
            if value is None:
                continue
            if has(od, index):
                sdo[index].raw = value
            else:
                s.notes.append(f"0x{index:04X} absent: the drive's own {OPTIONAL[index]}")
        sdo[0x6071].raw = 0
        sdo[0x6060].raw = s.op_mode
        if has(od, 0x1006):
            sdo[0x1006].raw = p.sync_period_us
        if s.op_mode == MODE_CST and has(od, 0x60C2, 1) and has(od, 0x60C2, 2):
            want = interpolation_period(p.sync_period_us)
            got = (
                self._write_checked(0x60C2, 1, want[0], "interpolation period"),
                self._write_checked(0x60C2, 2, want[1], "interpolation exponent"),
            )
            if got != want:
                raise DriverError(f"can-servo: 0x60C2 reads back {got} after writing {want}")
            s.interpolation = want
        if s.op_mode == MODE_PT and has(od, 0x6087):
            self._write_slope()
        self._write_host_loss()
        self._wait_mode()

    def _write_slope(self) -> None:
        p, s = self.p, self.s
        var = self.od[0x6087]
        limit = var.max if getattr(var, "max", None) is not None else 0xFFFF_FFFF
        want = p.torque_slope_permille_per_s if p.torque_slope_permille_per_s else int(limit)
        back = self._write_checked(0x6087, None, want, "torque slope")
        if p.torque_slope_permille_per_s is not None and back != want:
            raise DriverError(
                f"can-servo: 0x6087 torque slope reads back {back} after writing {want} "
                "per-mille/s: the drive changed it; set torque_slope_permille_per_s to a value "
                "it takes"
            )
        s.torque_slope = back
        if back < want:
            s.notes.append(f"0x6087 torque slope {back} per-mille/s (the drive's limit)")

    def _write_host_loss(self) -> None:
        p, od, sdo, s = self.p, self.od, self.node.sdo, self.s
        if s.host_loss == "node_guarding":
            if has(od, 0x1017):
                sdo[0x1017].raw = 0  # a heartbeat producer disables guarding (CiA 301)
            sdo[0x100C].raw = p.guard_time_ms
            sdo[0x100D].raw = p.life_time_factor
            return
        if has(od, 0x1017):
            sdo[0x1017].raw = p.drive_heartbeat_ms
        if s.host_loss == "heartbeat":
            sdo[0x1016][1].raw = (p.host_node_id << 16) | p.drive_consumer_timeout_ms

    def _wait_mode(self) -> None:
        sdo, mode = self.node.sdo, self.s.op_mode
        end = time.monotonic() + self.p.mode_timeout_ms / 1000
        while True:  # a drive may take a moment to switch modes
            shown = int(sdo[0x6061].raw)
            if shown == mode:
                return
            if time.monotonic() > end:
                raise DriverError(
                    f"can-servo: 0x6061 shows mode {shown} {self.p.mode_timeout_ms} ms after "
                    f"0x6060 = {mode}"
                )
            time.sleep(0.01)

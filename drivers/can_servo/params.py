"""Parameters of the can-servo driver (``driver.params``) and its bus opening.

Timeouts, in the order a configure meets them: ``boot_timeout_ms`` (boot-up frame after NMT
reset communication), ``sdo_timeout_s`` (each SDO), ``mode_timeout_ms`` (0x6061 shows the
mode; at least 0.5 s), ``tpdo_timeout_ms`` (a statusword TPDO; also the run-time stream
watch), ``state_timeout_ms`` (one CiA 402 state walk, 2 s by default: canopen waits 0.8 s,
ros2_canopen 5 s; counted in SYNC periods by the stepper).
"""

from __future__ import annotations

import math
import re
from typing import Any, Literal

import can
from pydantic import Field, model_validator

from drivers.base import DriverError, DriverParams
from drivers.emulators.source import SourceParams


class SimulatedDriveParams(DriverParams):
    """A simulated drive on the same virtual bus (``simulated_drive`` section)."""

    plant: SourceParams = Field(default_factory=SourceParams)
    supports_cst: bool | None = Field(None, description="false: PT only; null: as the EDS")
    full_scale_permille: int = Field(1000, ge=1, le=32767, description="torque = effort 1")
    enable_delay_ms: float = Field(0.0, ge=0, description="SWITCHED ON -> OPERATION ENABLED")
    tpdo_map_slots: int | None = Field(
        None, ge=0, le=8, description="a drive that keeps only this many TPDO map entries"
    )


class CanServoParams(DriverParams):
    interface: str = Field("socketcan", min_length=1, description="python-can interface")
    channel: str = Field("can0", min_length=1, description="python-can channel")
    bitrate: int | None = Field(None, ge=10_000, le=1_000_000, description="null = as set")
    node_id: int = Field(1, ge=1, le=127, description="the drive's CANopen node id")
    host_node_id: int = Field(127, ge=1, le=127, description="our id (heartbeat 0x700+id)")
    eds: str | None = Field(None, description="the drive's EDS; null = the simulated drive's")
    mode: Literal["auto", "cst", "pt"] = Field("auto", description="CST (10) or PT (4)")
    sync_period_us: int = Field(1000, ge=250, le=100_000, description="SYNC period")
    host_loss_stop: Literal["auto", "heartbeat", "node_guarding", "none"] = Field(
        "auto", description="how the drive notices a dead host; none only if you mean it"
    )
    host_heartbeat_ms: int = Field(20, ge=1, le=10_000, description="our heartbeat period")
    drive_consumer_timeout_ms: int = Field(
        100, ge=1, le=65_535, description="0x1016: the drive stops when ours is this late"
    )
    guard_time_ms: int = Field(20, ge=1, le=65_535, description="0x100C: guarding period")
    life_time_factor: int = Field(
        5, ge=1, le=255, description="0x100D: the drive stops after guard_time x this"
    )
    drive_heartbeat_ms: int = Field(20, ge=1, le=65_535, description="0x1017 of the drive")
    drive_heartbeat_timeout_ms: int = Field(100, ge=1, description="we fault when it is late")
    tpdo_timeout_ms: float = Field(50.0, gt=0, description="no position TPDO this long: fault")
    abort_connection_option: Literal[1, 2, 3] | None = Field(
        3, description="0x6007 (UNCONFIRMED values): 1 fault, 2 disable voltage, 3 quick stop"
    )
    quick_stop_option: int | None = Field(2, ge=-32768, le=32767, description="0x605A")
    torque_slope_permille_per_s: int | None = Field(
        None, ge=1, le=0xFFFF_FFFF, description="0x6087 in PT; null = the largest allowed"
    )
    rpdo_every_sync: bool = Field(False, description="RPDO type 1, repeated every SYNC")
    effort_full_scale_permille: int = Field(
        1000, ge=1, le=32767, description="per-mille of rated torque 0x6076 at effort 1"
    )
    counts_per_position_unit: float = Field(1.0, gt=0, description="load counts per 0x6064")
    position_invert: bool = Field(False)
    boot_timeout_ms: int = Field(2000, ge=10, description="wait for the boot-up frame")
    reset_node: bool = Field(True, description="NMT reset communication at configure")
    state_timeout_ms: int = Field(2000, ge=10, le=600_000, description="per state walk")
    mode_timeout_ms: int = Field(1000, ge=500, le=60_000, description="0x6061 shows the mode")
    sdo_timeout_s: float = Field(0.3, gt=0, le=10)
    auto_fault_reset: bool = Field(False, description="reset a drive FAULT at activate")
    simulated_drive: SimulatedDriveParams | None = Field(None, description="virtual bus only")

    @model_validator(mode="after")
    def _check(self) -> CanServoParams:
        if self.simulated_drive is not None and self.interface != "virtual":
            raise ValueError("simulated_drive needs interface: virtual")
        if self.host_node_id == self.node_id:
            raise ValueError("host_node_id must differ from node_id")
        if self.drive_consumer_timeout_ms <= self.host_heartbeat_ms:
            raise ValueError("drive_consumer_timeout_ms must exceed host_heartbeat_ms")
        if self.drive_heartbeat_timeout_ms <= self.drive_heartbeat_ms:
            raise ValueError("drive_heartbeat_timeout_ms must exceed drive_heartbeat_ms")
        if self.host_loss_stop == "node_guarding" and self.life_time_factor < 2:
            raise ValueError("life_time_factor must be >= 2 (one late guard is not a lost host)")
        return self

    @property
    def state_timeout_cycles(self) -> int:
        """``state_timeout_ms`` in SYNC periods (one stepper cycle per statusword TPDO)."""
        return max(2, math.ceil(self.state_timeout_ms * 1000 / self.sync_period_us))


def open_bus(p: CanServoParams) -> can.BusABC:
    """The python-can bus of ``p``; DriverError saying what to check when it cannot open."""
    kwargs: dict[str, Any] = {"interface": p.interface, "channel": p.channel}
    if p.bitrate is not None:
        kwargs["bitrate"] = p.bitrate
    try:
        return can.Bus(**kwargs)
    except (OSError, can.CanError, ValueError, ImportError) as exc:
        hint = (
            " (does this kernel have SocketCAN, and is the interface up: 'ip link set "
            f"{p.channel} up type can bitrate 1000000'?)"
            if p.interface == "socketcan"
            else ""
        )
        raise DriverError(
            f"can-servo: cannot open python-can interface {p.interface!r} channel "
            f"{p.channel!r}: {exc}{hint}"
        ) from exc


def device_keys(p: CanServoParams) -> list[str]:
    """``can-INTERFACE-CHANNEL-nodeN`` (characters outside ``[A-Za-z0-9._-]`` become ``_``);
    none on python-can's ``virtual`` bus, which lives inside one process."""
    if p.interface == "virtual":
        return []
    iface, channel = (re.sub(r"[^A-Za-z0-9._-]", "_", str(v)) for v in (p.interface, p.channel))
    return [f"can-{iface}-{channel}-node{p.node_id}"]

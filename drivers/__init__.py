"""Drivers for aicd: hardware, emulators and the simulated plant, behind one interface."""

from drivers.base import (
    Driver,
    DriverError,
    DriverFault,
    DriverInactiveError,
    DriverParams,
    DriverState,
    Reading,
    TimeSource,
)

__all__ = [
    "Driver",
    "DriverError",
    "DriverFault",
    "DriverInactiveError",
    "DriverParams",
    "DriverState",
    "Reading",
    "TimeSource",
]

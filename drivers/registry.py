"""Driver registry: plug-ins found through the entry-point group ``aicd.drivers``.

Modelled on python-can's interface registry: a driver is named in config by its
registered name only, and its module is imported on first use, so a broken or
missing optional dependency of one driver never affects another.
"""

from __future__ import annotations

from importlib.metadata import EntryPoint, entry_points

from drivers.base import Driver

ENTRY_POINT_GROUP = "aicd.drivers"


class DriverLoadError(ImportError):
    """A configured driver could not be found or imported; the message names it."""


def _entry_points() -> dict[str, EntryPoint]:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available() -> list[str]:
    """Registered driver names, sorted. Nothing is imported."""
    return sorted(_entry_points())


def load(name: str) -> type[Driver]:
    """Import and return the driver class registered as ``name``."""
    eps = _entry_points()
    if name not in eps:
        known = ", ".join(sorted(eps)) or "none"
        raise DriverLoadError(f"driver {name!r} is not registered (known drivers: {known})")
    try:
        cls = eps[name].load()
    except Exception as exc:
        raise DriverLoadError(
            f"driver {name!r} ({eps[name].value}) failed to import: {type(exc).__name__}: {exc}"
        ) from exc
    if not (isinstance(cls, type) and issubclass(cls, Driver)):
        raise DriverLoadError(
            f"driver {name!r} ({eps[name].value}) is not a drivers.base.Driver subclass"
        )
    return cls

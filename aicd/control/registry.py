"""The law registry: every control law is an entry point in the group ``aicd.laws``.

An entry point names a :class:`LawPlugin` (``name = "package.module:PLUGIN"``). It is
imported only when that law is listed in detail or built, like ``aicd.drivers``. Every
method list in aicd (config, engine, supervisor, client, study, evolution) comes from
:func:`law_names`.

Contract used across aicd (kept stable; details of the plug-in object may grow):

* :func:`law_names` -- the installed laws' names, in registry order;
* :func:`build_law` -- a fresh law for ``name`` from the controller config section;
* :class:`UnknownLawError` -- a ``ValueError`` that names the known laws.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from aicd.control.config import ControllerConfig

GROUP = "aicd.laws"


class UnknownLawError(ValueError):
    pass


@dataclass(frozen=True)
class LawPlugin:
    """What an ``aicd.laws`` entry point points at.

    ``build(controller_cfg)`` returns a new law (an ImpulseLaw, TrainableLaw, SampleLaw
    or HybridLaw of :mod:`aicd.control.protocols`); it raises ValueError naming the
    parameter when the config cannot make one.
    """

    name: str
    summary: str
    build: Callable[[ControllerConfig], Any]


@functools.cache
def _entry_points() -> dict[str, EntryPoint]:
    found: dict[str, EntryPoint] = {}
    for ep in entry_points(group=GROUP):
        found.setdefault(ep.name, ep)
    return found


def law_names() -> tuple[str, ...]:
    """Every installed law's name (the built-in six first, then plug-ins by name)."""
    builtin = ("aic", "yt-output", "yt-input", "yt-mrac", "fixed", "pid")
    eps = _entry_points()
    return tuple(n for n in builtin if n in eps) + tuple(sorted(n for n in eps if n not in builtin))


def plugin(name: str) -> LawPlugin:
    eps = _entry_points()
    if name not in eps:
        known = ", ".join(law_names())
        raise UnknownLawError(f"unknown method {name!r}; expected one of {known}")
    obj = eps[name].load()
    if not isinstance(obj, LawPlugin):
        raise TypeError(f"entry point {GROUP}:{name} = {eps[name].value} is not a LawPlugin")
    return obj


def build_law(name: str, cfg: ControllerConfig) -> Any:
    """A new law ``name`` with its parameters from ``cfg`` (see :class:`LawPlugin`)."""
    return plugin(name).build(cfg)

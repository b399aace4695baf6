"""The law registry: every control law is an entry point in the group ``aicd.laws``.

An entry point names a :class:`LawPlugin` (``name = "package.module:PLUGIN"``). It is
imported only when that law is listed in detail or built, like ``aicd.drivers``. Every
method list in aicd (config, engine, supervisor, client, study, evolution) comes from
:func:`law_names`.

Contract used across aicd (kept stable; details of the plug-in object may grow):

* :func:`law_names` -- the installed laws' names, in registry order;
* :func:`build_law` -- a fresh law for ``name`` from the controller config section;
* :class:`UnknownLawError` -- a ``ValueError`` that names the known laws.

A plug-in law is written like this (its package's ``pyproject.toml`` carries
``[project.entry-points."aicd.laws"] bang = "mypkg.bang:PLUGIN"``)::

    class BangParams(BaseModel):
        model_config = ConfigDict(extra="forbid", frozen=True)
        p_us: float = 100.0

    PLUGIN = LawPlugin.from_params("bang", "fixed-length pulses", "impulse", BangParams,
                                   lambda params: BangLaw(params.p_us))

and its parameters are the config's ``controller.laws.bang: {p_us: 50}``, validated by
``BangParams`` (unknown keys are errors).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from pydantic import BaseModel

    from aicd.control.config import ControllerConfig

GROUP = "aicd.laws"
BUILTIN = ("aic", "yt-output", "yt-input", "yt-mrac", "fixed", "pid")
#: which protocol of :mod:`aicd.control.protocols` the law's objects implement
LawKind = Literal["impulse", "trainable", "sample", "hybrid"]
LAW_KINDS: tuple[LawKind, ...] = ("impulse", "trainable", "sample", "hybrid")


class UnknownLawError(ValueError):
    pass


@dataclass(frozen=True)
class LawPlugin:
    """What an ``aicd.laws`` entry point points at.

    ``build(controller_cfg)`` returns a new law (an ImpulseLaw, TrainableLaw, SampleLaw
    or HybridLaw of :mod:`aicd.control.protocols`, as ``kind`` says); it raises
    ValueError naming the parameter when the config cannot make one. ``params_model``
    (a pydantic model, ``extra="forbid"``) is the law's parameters; ``section`` the
    config key they are read from (``controller.aic`` for the built-in AIC,
    ``controller.laws.<name>`` for a plug-in).
    """

    name: str
    summary: str
    build: Callable[[ControllerConfig], Any]
    kind: LawKind = "impulse"
    params_model: type[BaseModel] | None = None
    section: str = ""

    def __post_init__(self) -> None:
        if self.kind not in LAW_KINDS:
            raise ValueError(f"law {self.name!r}: kind {self.kind!r}; expected one of {LAW_KINDS}")
        if self.params_model is not None and self.params_model.model_config.get("extra") != (
            "forbid"
        ):
            raise ValueError(f"law {self.name!r}: its params model must forbid extra keys")

    @classmethod
    def from_params(
        cls,
        name: str,
        summary: str,
        kind: LawKind,
        params_model: type[BaseModel],
        make: Callable[[Any], Any],
    ) -> LawPlugin:
        """A plug-in whose law is ``make(params)``, params from ``controller.laws.<name>``."""

        def build(cfg: ControllerConfig) -> Any:
            return make(params_model.model_validate(cfg.laws.get(name, {})))

        return cls(name, summary, build, kind, params_model, f"controller.laws.{name}")


@dataclass(frozen=True)
class LawOrigin:
    """Where a law comes from: its distribution and entry point."""

    name: str
    distribution: str
    version: str
    entry_point: str  # "module:attribute"


@functools.cache
def _entry_points() -> dict[str, EntryPoint]:
    found: dict[str, EntryPoint] = {}
    for ep in entry_points(group=GROUP):
        found.setdefault(ep.name, ep)
    return found


def law_names() -> tuple[str, ...]:
    """Every installed law's name (the built-in six first, then plug-ins by name)."""
    eps = _entry_points()
    return tuple(n for n in BUILTIN if n in eps) + tuple(sorted(n for n in eps if n not in BUILTIN))


def unknown_law_message(name: object) -> str:
    return f"unknown method {name!r}; expected one of {', '.join(law_names())}"


def origin(name: str) -> LawOrigin:
    """The distribution (name, version) and entry point that register ``name``."""
    eps = _entry_points()
    if name not in eps:
        raise UnknownLawError(unknown_law_message(name))
    ep = eps[name]
    dist = ep.dist
    return LawOrigin(
        name,
        dist.name if dist is not None else "?",
        dist.version if dist is not None else "?",
        ep.value,
    )


def plugin(name: str) -> LawPlugin:
    eps = _entry_points()
    if name not in eps:
        raise UnknownLawError(unknown_law_message(name))
    obj = eps[name].load()
    if not isinstance(obj, LawPlugin):
        raise TypeError(f"entry point {GROUP}:{name} = {eps[name].value} is not a LawPlugin")
    if obj.name != name:
        raise TypeError(f"entry point {GROUP}:{name} = {eps[name].value} is named {obj.name!r}")
    return obj


def build_law(name: str, cfg: ControllerConfig) -> Any:
    """A new law ``name`` with its parameters from ``cfg`` (see :class:`LawPlugin`)."""
    return plugin(name).build(cfg)


def impulse_law_names() -> tuple[str, ...]:
    """The laws that decide pulses (kind impulse or trainable); imports every law."""
    return tuple(n for n in law_names() if plugin(n).kind in ("impulse", "trainable"))

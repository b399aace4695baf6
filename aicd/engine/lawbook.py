"""The engine's laws by method name: built through the law registry, told apart by the
protocols of :mod:`aicd.control.protocols` (``isinstance``, never ``hasattr``).

A method name is a registry name (:func:`aicd.control.registry.law_names`) or any
non-empty name a law was given under (``Engine(laws=...)``, ``Engine.set_law``: the study
runs AIC variants under their own names). A law is built the first time its method is
used, from the ``controller`` config section. What the engine does with a law follows
from what it is:

* :class:`SampleLaw` -- runs in the kernel at the sample rate (PID);
* :class:`HybridLaw` -- its sample phase first, then its impulse phase, switched by its
  :class:`HandOver` rule in the kernel;
* :class:`ImpulseLaw` -- one pulse per decision (figure 17); a :class:`TrainableLaw` can
  also be trained open loop;
* :class:`StatefulLaw` (any of the above as well) -- its learned state is published
  (``law_state`` events) and can be set (``law.set_state``);
* an impulse law (or a hybrid's impulse phase) that is a :class:`PlanningLaw` runs each
  event as a plan (a move, then a brake), one that is a :class:`HoldingLaw` holds an
  effort between its pulses.

What a law is, is found once, when it is put, into one :class:`LawEntry` per method (a
runtime-checkable protocol's ``isinstance`` walks its attributes: too slow for every
pulse).

"The map" is AIC's learned state under its older names (``map``, ``map.set``,
``map.train``): :class:`AICMapLaw` is what those aliases need of the law named ``aic``.
``fixed`` with no ``controller.fixed.b`` takes ``b`` from that map when first built.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from aicd.control import registry
from aicd.control.protocols import (
    HandOver,
    HoldingLaw,
    HybridLaw,
    ImpulseLaw,
    PlanningLaw,
    SampleLaw,
    StatefulLaw,
    TrainableLaw,
)

if TYPE_CHECKING:
    from aicd.control.aicmap import AICMap
    from aicd.control.config import ControllerConfig

Law = ImpulseLaw | SampleLaw | HybridLaw
AIC = "aic"
FIXED = "fixed"


@runtime_checkable
class AICMapLaw(Protocol):
    """A law whose learned state is an AIC map (AIC, and wrappers that forward to it)."""

    map: AICMap | None


def law_kind(law: object) -> str:
    """``hybrid``, ``sample`` or ``impulse`` (the engine's three ways to run a law)."""
    if isinstance(law, HybridLaw):
        return "hybrid"
    if isinstance(law, SampleLaw):
        return "sample"
    if isinstance(law, ImpulseLaw):
        return "impulse"
    raise TypeError(
        f"{type(law).__name__} is not a control law: expected an ImpulseLaw, SampleLaw or "
        "HybridLaw (aicd.control.protocols)"
    )


@dataclass(frozen=True, slots=True)
class LawEntry:
    """One method's law and what it is (None: it is not that)."""

    law: Law
    kind: str  # law_kind: "hybrid", "sample" or "impulse"
    impulse: ImpulseLaw | None  # the law, or a hybrid's impulse phase
    trainable: TrainableLaw | None
    stateful: StatefulLaw | None
    planning: PlanningLaw | None  # the impulse law, when its events are plans
    holding: HoldingLaw | None  # the impulse law, when it holds an effort between pulses

    @classmethod
    def of(cls, law: Any) -> LawEntry:
        kind = law_kind(law)
        phase = law.impulse_phase() if isinstance(law, HybridLaw) else law
        impulse = phase if isinstance(phase, ImpulseLaw) else None
        return cls(
            law=law,
            kind=kind,
            impulse=impulse,
            trainable=impulse if isinstance(impulse, TrainableLaw) else None,
            stateful=law if isinstance(law, StatefulLaw) else None,
            planning=impulse if isinstance(impulse, PlanningLaw) else None,
            holding=impulse if isinstance(impulse, HoldingLaw) else None,
        )


class LawBook:
    """Laws by method name; see the module docstring."""

    def __init__(
        self,
        controller: ControllerConfig,
        laws: dict[str, Any] | None = None,
        factory: Callable[[str], Any] | None = None,
    ) -> None:
        self._controller = controller
        self._build = factory or (lambda name: registry.build_law(name, controller))
        self._entries: dict[str, LawEntry] = {}
        for name, law in (laws or {}).items():
            self.put(name, law)

    def names(self) -> tuple[str, ...]:
        """Every method name this engine can run: the registry's, then those given."""
        known = registry.law_names()
        return known + tuple(n for n in self._entries if n not in known)

    def known(self, name: str) -> bool:
        return name in self._entries or name in registry.law_names()

    def unknown_message(self, name: object) -> str:
        return f"unknown method {name!r}; expected one of {', '.join(self.names())}"

    def put(self, name: str, law: Any) -> None:
        """Use ``law`` (already built) for ``name``; TypeError if it is not a law."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"a law's method name must be a non-empty string, got {name!r}")
        self._entries[name] = LawEntry.of(law)

    def _forget(self, name: str) -> None:
        self._entries.pop(name, None)

    def entry(self, name: str) -> LawEntry:
        """The law for ``name`` and what it is, built now if it was not yet (raises what
        the build raises: UnknownLawError, ValueError naming the parameter)."""
        if name not in self._entries:
            if name == FIXED and self._controller.fixed.b is None:
                self.put(name, self._fixed_from_map())
            else:
                self.put(name, self._build(name))
        return self._entries[name]

    def get(self, name: str) -> Law:
        """The law for ``name`` (see :meth:`entry`)."""
        return self.entry(name).law

    def kind(self, name: str) -> str:
        return self.entry(name).kind

    def built(self, name: str) -> Law | None:
        """The law for ``name`` if it was built, else None (builds nothing)."""
        entry = self._entries.get(name)
        return None if entry is None else entry.law

    def impulse(self, name: str) -> ImpulseLaw:
        """The impulse law of ``name`` (a hybrid's impulse phase)."""
        entry = self.entry(name)
        if entry.impulse is None:
            raise TypeError(f"method {name} ({type(entry.law).__name__}) decides no pulses")
        return entry.impulse

    def sample(self, name: str) -> SampleLaw:
        """The sample-rate law of ``name`` (a hybrid's sample phase)."""
        law = self.get(name)
        if isinstance(law, HybridLaw):
            return law.sample_phase()
        if isinstance(law, SampleLaw):
            return law
        raise TypeError(f"method {name} ({type(law).__name__}) has no sample-rate phase")

    def hand_over(self, name: str) -> HandOver:
        law = self.get(name)
        if not isinstance(law, HybridLaw):
            raise TypeError(f"method {name} ({type(law).__name__}) has no hand-over")
        return law.hand_over()

    def trainable(self, name: str) -> TrainableLaw | None:
        self.impulse(name)
        return self._entries[name].trainable

    def stateful(self, name: str) -> StatefulLaw | None:
        """The law of ``name`` if it is built and a StatefulLaw, else None."""
        entry = self._entries.get(name)
        return None if entry is None else entry.stateful

    def stateful_names(self) -> list[str]:
        return [n for n, entry in self._entries.items() if entry.stateful is not None]

    # ---- AIC's map (the older names of AIC's state) ---------------------------------
    def aic_map(self) -> AICMap | None:
        law = self.built(AIC)
        return law.map if isinstance(law, AICMapLaw) else None

    def set_aic_map(self, data: dict[str, Any] | None, current_method: str) -> None:
        """Import (``data``, an AICMap dict) or reset (None) AIC's map; a fixed law whose
        ``b`` came from the old map is derived again when next used."""
        from aicd.control.aicmap import AICMap
        from aicd.control.fixed_law import FixedLaw

        law = self.get(AIC)
        if not isinstance(law, AICMapLaw):
            raise TypeError(f"method aic ({type(law).__name__}) has no AIC map")
        if data is not None and not isinstance(data, dict):
            raise ValueError("map must be an AICMap dict or null")
        law.map = None if data is None else AICMap.from_dict(data)
        fixed = self.built(FIXED)
        if isinstance(fixed, FixedLaw) and fixed.b_source == "aic map" and current_method != FIXED:
            self._forget(FIXED)

    def _fixed_from_map(self) -> Law:
        """The fixed law with ``b`` from the AIC map in force (fixed_law.fixed_b_from_map)."""
        from aicd.control.fixed_law import FixedLaw, fixed_b_from_map

        law = FixedLaw(fixed_b_from_map(self.aic_map()))
        law.b_source = "aic map"
        return law

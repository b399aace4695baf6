"""Control laws: pure math, no I/O, no clock (see :mod:`aicd.control.protocols`).

AIC (:class:`AICMap`, :class:`AICController`), Yang & Tomizuka's output STR, input
STR and MRAC, the fixed law, and PID; :func:`make_controller` builds any by name;
:func:`build_law` builds any registered law (plug-ins too) from the controller config.

The names below are imported when first used (PEP 562), so that ``import
aicd.control.registry`` (aicctl's method list) or ``aicd.control.config`` does not load
numpy, numba and every law.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from aicd.control.aic import AICController
    from aicd.control.aicmap import AICMap, MapUpdateError, UpdateResult
    from aicd.control.factory import LAWS, controller_from_config, make_controller
    from aicd.control.fixed_law import FixedInit, FixedLaw, fixed_b_from_output_str
    from aicd.control.pid import PID, pid_reset, pid_step
    from aicd.control.protocols import ImpulseLaw, LawContext, SampleLaw, StatefulLaw, TrainableLaw
    from aicd.control.registry import LawPlugin, UnknownLawError, build_law, law_names
    from aicd.control.stability import envelope_us, stability_b
    from aicd.control.yang_tomizuka import MRAC, InputSTR, OutputSTR

_EXPORTS: dict[str, str] = {
    "AICController": "aicd.control.aic",
    "AICMap": "aicd.control.aicmap",
    "MapUpdateError": "aicd.control.aicmap",
    "UpdateResult": "aicd.control.aicmap",
    "LAWS": "aicd.control.factory",
    "controller_from_config": "aicd.control.factory",
    "make_controller": "aicd.control.factory",
    "FixedInit": "aicd.control.fixed_law",
    "FixedLaw": "aicd.control.fixed_law",
    "fixed_b_from_output_str": "aicd.control.fixed_law",
    "PID": "aicd.control.pid",
    "pid_reset": "aicd.control.pid",
    "pid_step": "aicd.control.pid",
    "ImpulseLaw": "aicd.control.protocols",
    "LawContext": "aicd.control.protocols",
    "SampleLaw": "aicd.control.protocols",
    "StatefulLaw": "aicd.control.protocols",
    "TrainableLaw": "aicd.control.protocols",
    "LawPlugin": "aicd.control.registry",
    "UnknownLawError": "aicd.control.registry",
    "build_law": "aicd.control.registry",
    "law_names": "aicd.control.registry",
    "envelope_us": "aicd.control.stability",
    "stability_b": "aicd.control.stability",
    "MRAC": "aicd.control.yang_tomizuka",
    "InputSTR": "aicd.control.yang_tomizuka",
    "OutputSTR": "aicd.control.yang_tomizuka",
}

__all__ = [
    "LAWS",
    "MRAC",
    "PID",
    "AICController",
    "AICMap",
    "FixedInit",
    "FixedLaw",
    "ImpulseLaw",
    "InputSTR",
    "LawContext",
    "LawPlugin",
    "MapUpdateError",
    "OutputSTR",
    "SampleLaw",
    "StatefulLaw",
    "TrainableLaw",
    "UnknownLawError",
    "UpdateResult",
    "build_law",
    "controller_from_config",
    "envelope_us",
    "fixed_b_from_output_str",
    "law_names",
    "make_controller",
    "pid_reset",
    "pid_step",
    "stability_b",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'aicd.control' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)

"""Control laws: pure math, no I/O, no clock (see :mod:`aicd.control.protocols`).

AIC (:class:`AICMap`, :class:`AICController`), Yang & Tomizuka's output STR, input
STR and MRAC, the fixed law, and PID; :func:`make_controller` builds any by name;
:func:`build_law` builds any registered law (plug-ins too) from the controller config.
"""

from aicd.control.aic import AICController
from aicd.control.aicmap import AICMap, MapUpdateError, UpdateResult
from aicd.control.factory import LAWS, controller_from_config, make_controller
from aicd.control.fixed_law import FixedInit, FixedLaw, fixed_b_from_output_str
from aicd.control.pid import PID, pid_reset, pid_step
from aicd.control.protocols import ImpulseLaw, LawContext, SampleLaw, StatefulLaw, TrainableLaw
from aicd.control.registry import LawPlugin, UnknownLawError, build_law, law_names
from aicd.control.stability import envelope_us, stability_b
from aicd.control.yang_tomizuka import MRAC, InputSTR, OutputSTR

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

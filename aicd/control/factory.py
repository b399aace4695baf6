"""``make_controller(name, **params)``: build any of the six laws by its config name.

``params`` are the law's constructor keywords (checked by name first: an unknown one is
a ``TypeError`` listing the accepted ones; values are checked by the law itself,
``ValueError``). :func:`controller_from_config` maps a :class:`ControllerConfig`
section onto those keywords; a method that is not one of the six (a plug-in law) is
built through :func:`aicd.control.registry.build_law` from ``controller.laws.<name>``.

==============  ==================================  =========================
name            class                               config section
==============  ==================================  =========================
``aic``         :class:`~aicd.control.aic.AICController`      ``aic``
``yt-output``   :class:`~aicd.control.yang_tomizuka.OutputSTR`  ``yt``
``yt-input``    :class:`~aicd.control.yang_tomizuka.InputSTR`   ``yt``
``yt-mrac``     :class:`~aicd.control.yang_tomizuka.MRAC`       ``yt``
``fixed``       :class:`~aicd.control.fixed_law.FixedLaw`       ``fixed`` (needs ``b``)
``pid``         :class:`~aicd.control.pid.PID`                  ``pid``
==============  ==================================  =========================
"""

from __future__ import annotations

import inspect
from typing import Any

from aicd.control.aic import AICController
from aicd.control.config import ControllerConfig
from aicd.control.fixed_law import FixedLaw
from aicd.control.pid import PID
from aicd.control.protocols import ImpulseLaw, SampleLaw
from aicd.control.yang_tomizuka import MRAC, InputSTR, OutputSTR

LAWS: dict[str, type[Any]] = {
    "aic": AICController,
    "yt-output": OutputSTR,
    "yt-input": InputSTR,
    "yt-mrac": MRAC,
    "fixed": FixedLaw,
    "pid": PID,
}


def make_controller(name: str, **params: Any) -> ImpulseLaw | SampleLaw:
    """The law called ``name`` built with ``params`` (see module doc)."""
    if name not in LAWS:
        raise ValueError(f"unknown controller {name!r}; expected one of {', '.join(LAWS)}")
    cls = LAWS[name]
    accepted = [n for n in inspect.signature(cls).parameters if n not in ("self",)]
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise TypeError(
            f"{name}: unknown parameter(s) {', '.join(unknown)}; "
            f"expected some of {', '.join(accepted)}"
        )
    try:
        inspect.signature(cls).bind(**params)
    except TypeError as exc:
        raise TypeError(f"{name}: {exc}; parameters are {', '.join(accepted)}") from None
    law: ImpulseLaw | SampleLaw = cls(**params)
    return law


def controller_params(cfg: ControllerConfig) -> dict[str, Any]:
    """The keywords :func:`make_controller` gets for ``cfg.method`` from its section."""
    m = cfg.method
    if m == "aic":
        return cfg.aic.law_kwargs()
    if m in ("yt-output", "yt-input"):
        return cfg.yt.model_dump(exclude={"mrac_f_gain", "mrac_k_gain"})
    if m == "yt-mrac":
        y = cfg.yt
        return {"b0": y.b0, "kc": y.kc, "f_gain": y.mrac_f_gain, "k_gain": y.mrac_k_gain}
    if m == "fixed":
        if cfg.fixed.b is None:
            raise ValueError(
                "controller.fixed.b is null: initialise it first with "
                "aicd.control.fixed_b_from_output_str (1000 output-STR iterations)"
            )
        return {"b": cfg.fixed.b}
    return cfg.pid.model_dump()


def controller_from_config(cfg: ControllerConfig) -> Any:
    """The law ``cfg.method`` from its section; a plug-in law through the registry."""
    if cfg.method not in LAWS:
        from aicd.control.registry import build_law

        return build_law(cfg.method, cfg)
    return make_controller(cfg.method, **controller_params(cfg))

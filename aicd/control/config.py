"""Controller configuration: which law runs and each law's parameters.

One section per law family; every field's default is the SPEC's (source study's)
value or, where the source gives none, ours (marked). Clamps use 0 = off.
Pure data: importing this module does not import the laws.
"""

from __future__ import annotations

import itertools
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from aicd.control import registry

DEFAULT_D_GRID: tuple[float, ...] = (
    -1e5, -1e4, -1e3, -100.0, -10.0, -1.0, 0.0, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5,
)  # fmt: skip
DEFAULT_TRAINING_PULSES_US: tuple[float, ...] = (  # the order of eq. 22
    -100.0, 100.0, 1e3, -1e3, 1e4, -1e4, 1e5, -1e5, 1e6, -1e6,
)  # fmt: skip


class AICConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    interp: Literal["loglog", "linear", "nearest", "pchip"] = "loglog"
    distribution: Literal[
        "enhanced", "simple", "one-point", "global", "enhanced-log", "enhanced-lookup-xi"
    ] = "enhanced"
    lam: float = Field(0.1, ge=0.0, le=1.0, description="learning rate λ; 0 = no learning")
    alpha: float = Field(1.0, ge=0.0, le=1.0, description="sensitivity filter α; 1 = unfiltered")
    stability_b: float = Field(
        0.0, ge=0.0, description="stability clamp B [counts/µs²] (eq. 27/116); 0 = off"
    )
    update_guard: Literal["limit", "skip", "raise"] = Field(
        "limit", description="an update that would make the map non-monotone (ours)"
    )
    d_grid: tuple[float, ...] = Field(DEFAULT_D_GRID, min_length=2, description="counts")
    training_pulses_us: tuple[float, ...] = Field(DEFAULT_TRAINING_PULSES_US, min_length=2)
    training: Literal["source", "extended"] = Field(
        "source",
        description="the cold start: the source's training vector only, or extended by longer"
        " pulses until each d_grid point is bracketed by what moved (training_plan.py)",
    )

    def law_kwargs(self) -> dict[str, Any]:
        """The keywords of :class:`~aicd.control.aic.AICController` (``training`` is the
        engine's cold-start plan, not the law's)."""
        return self.model_dump(exclude={"training"})

    @field_validator("d_grid")
    @classmethod
    def _increasing(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(b <= a for a, b in itertools.pairwise(v)):
            raise ValueError("d_grid must be strictly increasing")
        return v

    @field_validator("training_pulses_us")
    @classmethod
    def _nonzero(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(x == 0.0 for x in v):
            raise ValueError("training pulses must be nonzero")
        return v


class YTConfig(BaseModel):
    """Shared by ``yt-output``, ``yt-input`` (``lambda*``, ``f_inv0``) and ``yt-mrac``."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    b0: float = Field(1e-7, gt=0.0, description="cold-start b [counts/µs²]")
    kc: float = Field(1.0, gt=0.0, le=2.0, description="loop gain Kc")
    lambda1: float = Field(0.95, gt=0.0, le=1.0, description="forgetting λ1 (ours)")
    lambda2: float = Field(1.0, ge=0.0, lt=2.0, description="λ2")
    f_inv0: float = Field(0.0, ge=0.0, description="F⁻¹(0) [1/µs⁴ or count⁻²]; 0 = no prior")
    mrac_f_gain: float = Field(2.5e5, gt=0.0, description="MRAC F [µs²/count³] (ours)")
    mrac_k_gain: float = Field(1.0, ge=0.0, description="MRAC K [1/count²] (ours)")


class FixedConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    b: float | None = Field(
        None, gt=0.0, description="b [counts/µs²]; null = initialise with the output STR"
    )
    init_iterations: int = Field(1000, ge=1, le=100_000)
    init_mean_last: int = Field(100, ge=1, le=100_000)

    @model_validator(mode="after")
    def _tail_fits(self) -> FixedConfig:
        if self.init_mean_last > self.init_iterations:
            raise ValueError("init_mean_last must be <= init_iterations")
        return self


#: effort 1 in the volts the source's gains are written in: DAC volts, the ECP 220's amplifier
#: input (10 V at the motor / 5.08 V/V; docs/plant.md, "Volts at the DAC"). Read as motor
#: volts, the source's gains are 5.08x too small and its PID hunts at hundreds of counts.
DAC_VOLTS_FULL_SCALE = 10.0 / 5.08


class PIDConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    k_v_per_count: float = Field(0.024, ge=0.0, description="K [V/count]")
    ti_s: float = Field(0.014, ge=0.0, description="Ti [s]; 0 = no integral action")
    td_s: float = Field(0.0038, ge=0.0, description="Td [s]; 0 = no derivative action")
    volts_full_scale: float = Field(
        DAC_VOLTS_FULL_SCALE, gt=0.0, description="volts meaning effort 1 (DAC volts)"
    )
    integrator_deadband_counts: float = Field(0.0, ge=0.0, description="0 = off")
    derivative_filter_s: float = Field(0.0, ge=0.0, description="0 = off")
    integrator_limit_v: float = Field(0.0, ge=0.0, description="0 = off")
    anti_windup: bool = True
    derivative_on_measurement: bool = True


def _params_problem(name: str, exc: ValidationError) -> str:
    first = exc.errors()[0]
    key = ".".join(str(p) for p in first["loc"])
    what = "unknown key" if first["type"] == "extra_forbidden" else first["msg"]
    return f"laws.{name}.{key}: {what} ({exc.error_count()} problem(s) in laws.{name})"


class ControllerConfig(BaseModel):
    """``method``: a law of the registry (:func:`registry.law_names`). The built-in laws
    read their sections (``aic``, ``yt``, ``fixed``, ``pid``); a plug-in law reads
    ``laws.<name>``, validated by that law's params model (see :mod:`registry`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    method: str = "aic"
    n_max: int = Field(50, ge=20, le=200, description="give up after this many pulses")
    aic: AICConfig = Field(default_factory=AICConfig)
    yt: YTConfig = Field(default_factory=YTConfig)
    fixed: FixedConfig = Field(default_factory=FixedConfig)
    pid: PIDConfig = Field(default_factory=PIDConfig)
    laws: dict[str, dict[str, Any]] = Field(
        default_factory=dict, description="a plug-in law's params, by law name"
    )

    @field_validator("method")
    @classmethod
    def _registered(cls, v: str) -> str:
        if v not in registry.law_names():
            raise ValueError(registry.unknown_law_message(v))
        return v

    @field_validator("laws")
    @classmethod
    def _plugin_params(cls, v: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for name, params in v.items():
            if name in registry.BUILTIN:
                section = "yt" if name.startswith("yt-") else name
                raise ValueError(f"laws.{name}: a built-in law; its params are in {section}")
            law = registry.plugin(name)  # UnknownLawError names the known laws
            if law.params_model is None:
                if params:
                    raise ValueError(f"laws.{name}: this law takes no params (got {params})")
                out[name] = {}
                continue
            try:
                out[name] = law.params_model.model_validate(params).model_dump()
            except ValidationError as exc:
                raise ValueError(_params_problem(name, exc)) from None
        return out

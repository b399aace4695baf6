"""ECP 220 plant presets: every physical parameter named, in SI units, validated.

A preset is ``drivers/sim/preset_files/NAME.yaml`` (package data: it ships in the wheel,
so a non-editable install finds it too) or an explicit path to a YAML file. Keys carry their unit
(``jm_kgm2``, ``kt_nm_per_a``, ...). Load-side quantities are in the load (wheel) frame;
motor-side quantities in the motor frame; the belt joins them through the pulley radii.
Unknown keys are errors (``extra="forbid"``); errors read ``FILE:LINE: key.path: message``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from aicd.configfile import load_yaml_file, validate

#: the presets shipped with the package (``[tool.setuptools.package-data]``)
PRESET_DIR = Path(__file__).resolve().parent / "preset_files"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MotorParams(_Strict):
    """Clifton Precision JDTH 2250 PM DC motor (chapter 3.1.4) and its rotor+pulley."""

    kt_nm_per_a: float = Field(0.061, gt=0)
    ke_v_s_per_rad: float = Field(0.061, gt=0)
    r_ohm: float = Field(1.896, gt=0)
    l_h: float = Field(2.660e-3, gt=0)
    jm_kgm2: float = Field(gt=0)


class AmplifierParams(_Strict):
    """LM12CL linear amplifier, inverting: v_motor = clamp(gain * v_dac, +-vsat)."""

    gain_v_per_v: float = Field(-5.08, lt=0, description="inverting voltage gain")
    vsat_v: float = Field(10.0, gt=0)
    zero_command_current_gain_v_per_a: float = Field(
        0.0,
        ge=0.0,
        le=1000.0,
        description="at DAC code 0 the output is v = clamp(-k i, +-vsat): the amplifier"
        " drives the winding current to zero (k [V/A]; 0 = off: it holds 0 V)",
    )
    hold_after_cut: bool = Field(
        False,
        description="with k > 0: once the pulse's current has been driven to zero (its first"
        " zero crossing after the pulse), the output holds 0 V until the next pulse (the"
        " winding shorted: dynamic braking); false: the current loop stays on",
    )


class ConverterParams(_Strict):
    """DAS08/JR-AO DAC and ADC, and the current-sense resistor."""

    dac_bits: int = Field(12, ge=8, le=16)
    dac_range_v: float = Field(5.0, gt=0)
    adc_bits: int = Field(12, ge=8, le=16)
    adc_range_v: float = Field(5.0, gt=0)
    r_sense_ohm: float = Field(0.245, gt=0)


class EncoderParams(_Strict):
    load_counts_per_rev: int = Field(16000, gt=0)
    motor_counts_per_rev: int = Field(4000, gt=0)
    counter_bits: int = Field(24, ge=8, le=32)


class BeltParams(_Strict):
    """Cogged belt (eq. 10-13): T1 - T2 = 2 kb (rw th_w - rm th_m) + 2 cb d/dt(...)."""

    rm_m: float = Field(gt=0)
    rw_m: float = Field(gt=0)
    kb_n_per_m: float = Field(gt=0)
    cb_n_s_per_m: float = Field(0.0, ge=0)
    pretension_std: float = Field(
        0.0, ge=0, description="run-to-run relative std of belt pre-tension (seeded)"
    )
    pretension_friction_gain: float = Field(
        0.0, ge=0, description="relative change of motor friction per relative pre-tension"
    )


class FrictionParams(_Strict):
    """LuGre parameters (eq. 14-16) in this element's frame (N·m, rad, rad/s)."""

    tc_nm: float = Field(gt=0, description="Coulomb torque")
    ts_nm: float = Field(gt=0, description="static (break-away) torque")
    ws_rad_per_s: float = Field(gt=0, description="Stribeck velocity")
    sigma0_nm_per_rad: float = Field(gt=0)
    sigma1_nm_s_per_rad: float = Field(ge=0)
    sigma2_nm_s_per_rad: float = Field(ge=0)
    negative_scale: float = Field(
        1.0, gt=0, description="g(v) multiplier for v < 0 (direction asymmetry)"
    )


class LoadFrictionParams(FrictionParams):
    """The brake on the load wheel: LuGre times a position factor over one revolution.

    factor(th) = (1 + a1 cos(th - phi1) + a2 cos(2 th - phi2)) * (1 + texture(th)),
    texture: seeded, smooth, relative std ``texture_std`` with ``texture_bins`` per rev.
    """

    a1: float = 0.0
    phi1_rad: float = 0.0
    a2: float = 0.0
    phi2_rad: float = 0.0
    texture_std: float = Field(0.0, ge=0)
    texture_bins: int = Field(64, ge=4, le=1024)
    noise_std: float = Field(0.0, ge=0, description="relative std of time-varying friction")
    noise_tau_s: float = Field(0.005, gt=0, description="correlation time of that noise")

    @model_validator(mode="after")
    def _positive_factor(self) -> LoadFrictionParams:
        if abs(self.a1) + abs(self.a2) >= 0.95:
            raise ValueError(
                f"position factor can reach zero: |a1| + |a2| = {abs(self.a1) + abs(self.a2)}"
                " (expected < 0.95)"
            )
        return self


class LoadSpringParams(_Strict):
    """A return spring on the load wheel: torque -k (th_w - th_rest) in the load frame.

    A steady load (issue 14): where k |th_w - th_rest| exceeds the brake's static torque the
    load cannot rest without a holding effort. ``rest_counts`` is the load position (counts)
    at which the spring is relaxed. k = 0 (the default) is no spring.
    """

    k_nm_per_rad: float = Field(0.0, ge=0.0, le=100.0, description="spring rate (0 = off)")
    rest_counts: float = Field(0.0, ge=-1e7, le=1e7, description="relaxed at this load count")


class IntegratorParams(_Strict):
    max_step_s: float = Field(1e-5, gt=0, le=1e-4)


class Preset(_Strict):
    """One ECP 220 configuration (brake setting, inertias, friction)."""

    name: str
    description: str = ""
    motor: MotorParams
    amplifier: AmplifierParams = AmplifierParams()
    converters: ConverterParams = ConverterParams()
    encoders: EncoderParams = EncoderParams()
    belt: BeltParams
    jw_kgm2: float = Field(gt=0, description="load wheel inertia (load frame)")
    motor_friction: FrictionParams
    load_friction: LoadFrictionParams
    load_spring: LoadSpringParams = LoadSpringParams()
    integrator: IntegratorParams = IntegratorParams()

    @model_validator(mode="after")
    def _stable_step(self) -> Preset:
        h = self.integrator.max_step_s
        checks = {
            "motor bristles": math.sqrt(self.motor_friction.sigma0_nm_per_rad / self.motor.jm_kgm2),
            "load bristles": math.sqrt(self.load_friction.sigma0_nm_per_rad / self.jw_kgm2),
            "motor damping": self.motor_friction.sigma1_nm_s_per_rad / self.motor.jm_kgm2,
            "load damping": self.load_friction.sigma1_nm_s_per_rad / self.jw_kgm2,
        }
        for what, rate in checks.items():
            if h * rate > 0.5:
                raise ValueError(
                    f"integrator.max_step_s {h} too long for the {what} (rate {rate:.4g} 1/s):"
                    f" expected max_step_s <= {0.5 / rate:.3g}"
                )
        return self

    def motor_referred_inertia_kgm2(self) -> float:
        n = self.belt.rw_m / self.belt.rm_m
        return self.motor.jm_kgm2 + self.jw_kgm2 / (n * n)


def preset_path(name_or_path: str | Path) -> Path:
    """``preset_files/NAME.yaml`` for a bare name, else the path itself."""
    s = str(name_or_path)
    p = Path(s) if s.endswith((".yaml", ".yml")) or "/" in s else PRESET_DIR / f"{s}.yaml"
    if not p.is_file():
        known = sorted(q.stem for q in PRESET_DIR.glob("*.yaml")) if PRESET_DIR.is_dir() else []
        raise FileNotFoundError(
            f"plant preset {s!r}: no file {p} (expected a preset name among {known} or a path)"
        )
    return p


def load_preset(name_or_path: str | Path) -> Preset:
    """Load and validate a preset by name or path."""
    data, smap = load_yaml_file(preset_path(name_or_path))
    return validate(Preset, data, smap)


def preset_from_dict(data: dict[str, Any]) -> Preset:
    return Preset.model_validate(data)

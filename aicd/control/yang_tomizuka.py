"""Yang & Tomizuka's adaptive pulse-width laws (appendix A, eq. 131–153).

Plant model: ``δ = b·u`` with ``u = t_p²·sgn(p) = p·|p|`` [µs²] (eq. 135, 141), ``δ``
the displacement [counts], ``b`` [counts/µs²]; ``a = 1/b`` [µs²/count]. A pulse is
``p = sgn(u)·sqrt|u|`` [µs] (eq. 142). In ``observe(e_i, p_us, e_f)`` the law takes
``u_{k-1} = p_us·|p_us|`` (the pulse delivered) and ``δ_k = e_i − e_f`` (eq. 78: no
disturbance between pulses). Cold start ``b0 = 1e-7`` counts/µs² (``a0 = 1/b0``).

Output-error STR (eq. 137–140)::

    ε_k   = δ_k − b_{k-1}·u_{k-1}
    F_k⁻¹ = λ1·F_{k-1}⁻¹ + λ2·u_{k-1}²              0 < λ1 ≤ 1, 0 ≤ λ2 < 2
    b_k   = b_{k-1} + F_k·u_{k-1}·ε_k
    u_k   = Kc·e_{i,k}/b_k

Input-error STR (eq. 145–148; the printed eq. 147 has ``δ_{k-1}``, but the regressor of
``u_{k-1} = a·δ_k`` is ``δ_k``, as eq. 146 uses, so ``δ_k`` it is)::

    ε_k   = u_{k-1} − a_{k-1}·δ_k
    F_k⁻¹ = λ1·F_{k-1}⁻¹ + λ2·δ_k²
    a_k   = a_{k-1} + F_k·δ_k·ε_k
    u_k   = Kc·a_k·e_{i,k}

MRAC (eq. 149–153; reference model ``δ* = Kc·q⁻¹·e``)::

    ε⁰_k  = Kc·e_{i,k-1} − δ_k
    ε_k   = ε⁰_k/(1 + K·e_{i,k-1}²)
    a_k   = a_{k-1} + F·e_{i,k-1}·ε_k                 F [µs²/count³], K [1/count²]
    u_k   = Kc·a_k·e_{i,k}
    stable update if (K − F·Kc/(2a))·e² + 1 > 0 (eq. 152); status() reports the left
    side for the last step, with the current estimate standing in for ``a``.

``F⁻¹(0) = f_inv0`` (STRs); ``0`` = no prior (``F(0) = ∞``: with λ2 = 1 the first
informative pulse sets ``b = δ/u`` outright). A step without information is skipped
and counted (``u = 0`` for the output STR, ``δ = 0`` for the input STR; the input STR
therefore cannot learn while pulses are too short to move the axis). An update that
would make the estimate ≤ 0 is rejected (estimate kept) and counted. λ1 = 0.95 is
our default (the source gives only the ranges); F = 2.5e5, K = 1 likewise: for
``K·e² ≫ 1`` an MRAC step maps the error of ``a`` by ``1 − F/(K·a_true)``, which lies
in [0, 1) when ``F/K ≤ a_true`` (any ``b ≤ 4e-6``), so ``a`` approaches its value from
the cold start without crossing zero (eq. 152 needs only ``F/K < 2a/Kc``).

State (:class:`~aicd.control.protocols.StatefulLaw`): the estimate and the counters,
``{"law": name, "version": 1, "theta", "f_inv", "eps", "steps", "skipped", "rejected"}``
for the STRs (``theta`` = b for the output STR, a for the input STR), ``"a", "eps0",
"eps", "margin_152"`` + counters for MRAC; None before the first step (``load_state(None)``
= the cold start from ``b0``). Fingerprint ``<name>/state-v1``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

from aicd.control import lawstate
from aicd.control.interpolation import check_finite
from aicd.control.protocols import LawContext


def pulse_from_u(u: float) -> float:
    """Eq. 142: ``p = sgn(u)·sqrt|u|`` [µs] from ``u`` [µs²]."""
    return math.copysign(math.sqrt(abs(u)), u) if u != 0.0 else 0.0


def _positive(name: str, value: float) -> float:
    v = check_finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def _lambdas(lambda1: float, lambda2: float, f_inv0: float) -> tuple[float, float, float]:
    l1 = check_finite("lambda1", lambda1)
    l2 = check_finite("lambda2", lambda2)
    f0 = check_finite("f_inv0", f_inv0)
    if not (0.0 < l1 <= 1.0):
        raise ValueError(f"lambda1 must be in (0, 1], got {lambda1!r}")
    if not (0.0 <= l2 < 2.0):
        raise ValueError(f"lambda2 must be in [0, 2), got {lambda2!r}")
    if f0 < 0.0:
        raise ValueError(f"f_inv0 must be >= 0 (0 = no prior), got {f_inv0!r}")
    if l2 == 0.0 and f0 == 0.0:
        raise ValueError("lambda2 = 0 needs f_inv0 > 0 (else F⁻¹ stays 0)")
    return l1, l2, f0


_COUNTERS: dict[str, lawstate.Rule] = {
    "steps": lawstate.count,
    "skipped": lawstate.count,
    "rejected": lawstate.count,
}


class _YTBase:
    name = "yt"
    STATE_VERSION = 1
    #: the state's fields (attributes of the same name) and their rules
    _STATE_RULES: ClassVar[Mapping[str, lawstate.Rule]] = _COUNTERS

    def __init__(self, b0: float, kc: float) -> None:
        self.b0 = _positive("b0", b0)
        self.kc = _positive("kc", kc)
        self.steps = 0
        self.skipped = 0
        self.rejected = 0
        self.last: dict[str, float] = {}

    def _cold(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any] | None:
        if self.steps == 0:
            return None
        fields = {k: getattr(self, k) for k in self._STATE_RULES}
        return lawstate.make_state(self.name, self.STATE_VERSION, **fields)

    def load_state(self, state: dict[str, Any] | None) -> None:
        if state is None:
            self._cold()
            self.steps = self.skipped = self.rejected = 0
            self.last = {}
            return
        values = lawstate.read_state(state, self.name, self.STATE_VERSION, self._STATE_RULES)
        for key, value in values.items():
            setattr(self, key, value)
        self.last = {}

    def state_fingerprint(self) -> str:
        return lawstate.fingerprint(self.name, self.STATE_VERSION)

    @property
    def b(self) -> float:  # pragma: no cover - overridden
        raise NotImplementedError

    def _u(self, e_i: float) -> float:
        return self.kc * e_i / self.b

    def next_pulse(self, ctx: LawContext) -> float:
        e = check_finite("e_i", ctx.e_i_counts)
        return pulse_from_u(self._u(e))

    def _learn(self, e_i: float, u: float, delta: float) -> None:  # pragma: no cover
        raise NotImplementedError

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        ei = check_finite("e_i", ctx.e_i_counts)
        p = check_finite("p_us", p_us)
        ef = check_finite("e_f", e_f)
        u = p * abs(p)
        delta = ei - ef
        self.steps += 1
        self.last = {"e_i": ei, "p_us": p, "e_f": ef, "u_us2": u, "delta_counts": delta}
        self._learn(ei, u, delta)

    def status(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "b0": self.b0,
            "kc": self.kc,
            "b": self.b,
            "a": 1.0 / self.b,
            "steps": self.steps,
            "skipped": self.skipped,
            "rejected": self.rejected,
            "last": dict(self.last),
        }


class _STR(_YTBase):
    """Scalar recursive least squares ``y = θ·x`` shared by the two STRs."""

    def __init__(
        self,
        b0: float = 1e-7,
        kc: float = 1.0,
        lambda1: float = 0.95,
        lambda2: float = 1.0,
        f_inv0: float = 0.0,
    ) -> None:
        super().__init__(b0, kc)
        self.lambda1, self.lambda2, self.f_inv0 = _lambdas(lambda1, lambda2, f_inv0)
        self._cold()

    _STATE_RULES: ClassVar[Mapping[str, lawstate.Rule]] = {
        "theta": lawstate.positive,
        "f_inv": lawstate.non_negative,
        "eps": lawstate.finite,
        **_COUNTERS,
    }

    def _cold(self) -> None:
        self.theta = self._theta_of_b(self.b0)
        self.f_inv = self.f_inv0
        self.eps = 0.0

    def _theta_of_b(self, b: float) -> float:  # pragma: no cover - overridden
        raise NotImplementedError

    def _pair(self, u: float, delta: float) -> tuple[float, float]:  # pragma: no cover
        raise NotImplementedError

    def _learn(self, e_i: float, u: float, delta: float) -> None:
        x, y = self._pair(u, delta)
        if x == 0.0:
            self.skipped += 1
            return
        eps = y - self.theta * x
        f_inv = self.lambda1 * self.f_inv + self.lambda2 * x * x
        theta = self.theta + x * eps / f_inv
        self.eps, self.f_inv = eps, f_inv
        if theta > 0.0 and math.isfinite(theta):
            self.theta = theta
        else:
            self.rejected += 1

    def status(self) -> dict[str, Any]:
        st = super().status()
        st.update(lambda1=self.lambda1, lambda2=self.lambda2, f_inv=self.f_inv, eps=self.eps)
        return st


class OutputSTR(_STR):
    """Self-tuning regulator referred to output error, estimating ``b`` (eq. 137–144)."""

    name = "yt-output"

    def _theta_of_b(self, b: float) -> float:
        return b

    def _pair(self, u: float, delta: float) -> tuple[float, float]:
        return u, delta  # δ = b·u

    @property
    def b(self) -> float:
        return self.theta


class InputSTR(_STR):
    """Self-tuning regulator referred to input error, estimating ``a = 1/b`` (eq. 145–148)."""

    name = "yt-input"

    def _theta_of_b(self, b: float) -> float:
        return 1.0 / b

    def _pair(self, u: float, delta: float) -> tuple[float, float]:
        return delta, u  # u = a·δ

    @property
    def b(self) -> float:
        return 1.0 / self.theta

    def _u(self, e_i: float) -> float:
        return self.kc * self.theta * e_i


class MRAC(_YTBase):
    """Model-reference adaptive pulse control, estimating ``a = 1/b`` (eq. 149–153)."""

    name = "yt-mrac"

    def __init__(
        self,
        b0: float = 1e-7,
        kc: float = 1.0,
        f_gain: float = 2.5e5,
        k_gain: float = 1.0,
    ) -> None:
        super().__init__(b0, kc)
        self.f_gain = _positive("f_gain", f_gain)
        self.k_gain = check_finite("k_gain", k_gain)
        if self.k_gain < 0.0:
            raise ValueError(f"k_gain must be >= 0, got {k_gain!r}")
        self._cold()

    _STATE_RULES: ClassVar[Mapping[str, lawstate.Rule]] = {
        "a": lawstate.positive,
        "eps0": lawstate.finite,
        "eps": lawstate.finite,
        "margin_152": lawstate.optional(lawstate.finite),
        **_COUNTERS,
    }

    def _cold(self) -> None:
        self.a = 1.0 / self.b0
        self.eps0 = 0.0
        self.eps = 0.0
        self.margin_152: float | None = None  # None until the first update

    @property
    def b(self) -> float:
        return 1.0 / self.a

    def _u(self, e_i: float) -> float:
        return self.kc * self.a * e_i

    def _learn(self, e_i: float, u: float, delta: float) -> None:
        eps0 = self.kc * e_i - delta
        eps = eps0 / (1.0 + self.k_gain * e_i * e_i)
        a_new = self.a + self.f_gain * e_i * eps
        self.eps0, self.eps = eps0, eps
        if a_new > 0.0 and math.isfinite(a_new):
            self.a = a_new
        else:
            self.rejected += 1
        self.margin_152 = (self.k_gain - self.f_gain * self.kc / (2.0 * self.a)) * e_i**2 + 1.0

    def status(self) -> dict[str, Any]:
        st = super().status()
        st.update(
            f_gain=self.f_gain,
            k_gain=self.k_gain,
            eps0=self.eps0,
            eps=self.eps,
            margin_152=self.margin_152,
        )
        return st

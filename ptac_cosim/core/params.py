"""Controller parameters: one frozen dataclass, validated once, up front.

Two kinds of checks (SPEC, conditions under Theorems 1 and 2):

* **Hard rules** — the value makes the law meaningless (non-finite numbers, T ≤ 0, ε ≤ 0,
  Γ not symmetric positive definite, wrong lengths, γ_ρ < 0, b_lower ≤ 0, k_i ≤ 0 for an
  adaptive law ...). Always a :class:`~ptac_cosim.core.errors.ParameterError`.
* **Theorem conditions** — sufficient conditions of the theorems: k_i > n − i + 1,
  k_n > 1/(b_lower·ρ̂(0)), sgn(ρ̂(0)) = sgn(b), γ_ρ > 0. A :class:`ParameterError` as well, unless the
  caller opts out with ``check_conditions=False``, in which case a
  :class:`~ptac_cosim.core.errors.ConditionWarning` is issued instead.

This module is numpy-only: the controller FMU uses it to refuse bad parameters.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

import numpy as np

from .errors import ConditionWarning, ParameterError
from .gains import GainFunction, check_finite

__all__ = ["ControllerParams", "FORMS"]

#: Controller forms: Theorem 1 (strict feedback), Theorem 2 (normal form), and the two comparison
#: controllers: Hua et al.'s reduction of Theorem 1 (the paper's remark after [dVntau_mid]) and a
#: linear state feedback u = −Σ k_i x_i (the LQR baseline; k holds the gain row K).
FORMS = ("strict-feedback", "normal", "hua", "linear")


def _vector(name: str, value: object) -> tuple[float, ...]:
    arr = np.atleast_1d(np.asarray(value, dtype=object))
    if arr.ndim != 1 or arr.size == 0:
        raise ParameterError(name, value, "must be a non-empty 1-D sequence of numbers")
    return tuple(check_finite(f"{name}[{i}]", v) for i, v in enumerate(arr, start=1))


def _gamma_matrix(value: object, q: int) -> tuple[tuple[float, ...], ...]:
    """Γ from a scalar (γ I), a length-q vector (diagonal) or a q×q matrix."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("Gamma", value, "must be a number, a vector or a matrix") from None
    if arr.ndim == 0:
        arr = arr * np.eye(q)
    elif arr.ndim == 1:
        if arr.size != q:
            raise ParameterError("Gamma", value, f"diagonal must have q = {q} entries")
        arr = np.diag(arr)
    if arr.shape != (q, q):
        raise ParameterError("Gamma", value, f"must be a {q}x{q} matrix (q = len(theta_hat0))")
    if not np.all(np.isfinite(arr)):
        raise ParameterError("Gamma", value, "must be finite")
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=0.0):
        raise ParameterError("Gamma", value, "must be symmetric")
    if np.min(np.linalg.eigvalsh(arr)) <= 0:
        raise ParameterError("Gamma", value, "must be positive definite (Γ ≻ 0)")
    return tuple(tuple(float(v) for v in row) for row in arr)


@dataclass(frozen=True)
class ControllerParams:
    """Design parameters of the controllers of Theorems 1 and 2 (SPEC, TABLE I, [u-normal]).

    Parameters
    ----------
    k : sequence of float
        Gains k_1..k_n. For the normal form (Theorem 2), k_1..k_{n−1} are the filter gains of
        s_n (Lemma [lemma-s]) and k_n is the gain k of [u-normal]. For the linear baseline
        (form ``"linear"``), the state-feedback row K of u = −K x (any finite signs); every
        adaptive form needs k_i > 0 (checked by :meth:`check_theorem`).
    theta_hat0 : sequence of float
        θ̂(0), length q (its length defines q).
    Gamma : float, sequence or matrix
        Adaptation gain Γ ≻ 0 of θ̂: γ (→ γI), a diagonal, or a q×q matrix.
    gamma_delta : float
        γ_δ ≥ 0, adaptation gain of δ̂ ([update law of delta]).
    gamma_rho : float
        γ_ρ ≥ 0, adaptation gain of ρ̂ ([d_rho]); the theorems need γ_ρ > 0 (a theorem
        condition: γ_ρ = 0, a fixed ρ̂, is allowed only with ``check_conditions=False``).
    delta_hat0, rho_hat0 : float
        δ̂(0) ≥ 0 and ρ̂(0) ≠ 0 with sgn(ρ̂(0)) = sgn(b).
    b_lower : float
        Known lower bound b_lower > 0 of |b(t)| (Assumption 2).
    b_upper : float
        Known upper bound of |b(t)| (≥ b_lower), or 0 for the default 2·b_lower. The continuous
        law needs none; the step-aware discretisation is made robust to |b(t)| up to it
        (:mod:`~ptac_cosim.core.sampled`).
    b_sign : {1, -1}
        Known sign of b(t).
    mode, T, rate, eps0, eps_decay
        The gain function, see :class:`~ptac_cosim.core.gains.GainFunction`.
    check_conditions : bool
        If False, violated theorem conditions warn instead of raising.
    """

    k: tuple[float, ...]
    theta_hat0: tuple[float, ...]
    Gamma: tuple[tuple[float, ...], ...] = 1.0  # type: ignore[assignment]
    gamma_delta: float = 0.01
    gamma_rho: float = 0.01
    delta_hat0: float = 0.0
    rho_hat0: float = 1.0
    b_lower: float = 1.0
    b_upper: float = 0.0
    b_sign: int = 1
    mode: str = "prescribed"
    T: float = 1.0
    rate: float | None = None
    eps0: float = 0.1
    eps_decay: float = 0.0
    check_conditions: bool = True
    gain: GainFunction = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "k", _vector("k", self.k))
        set_(self, "theta_hat0", _vector("theta_hat0", self.theta_hat0))
        set_(self, "Gamma", _gamma_matrix(self.Gamma, len(self.theta_hat0)))
        for name in ("gamma_delta", "gamma_rho", "delta_hat0", "rho_hat0", "b_lower", "b_upper"):
            set_(self, name, check_finite(name, getattr(self, name)))
        if self.gamma_delta < 0:
            raise ParameterError("gamma_delta", self.gamma_delta, "must be >= 0 (γ_δ ≥ 0)")
        if self.gamma_rho < 0:
            raise ParameterError("gamma_rho", self.gamma_rho, "must be >= 0 (the theorems need γ_ρ > 0)")
        if self.delta_hat0 < 0:
            raise ParameterError("delta_hat0", self.delta_hat0, "must be >= 0 (δ̂(0) ≥ 0)")
        if self.rho_hat0 == 0:
            raise ParameterError("rho_hat0", self.rho_hat0, "must be non-zero")
        if self.b_lower <= 0:
            raise ParameterError("b_lower", self.b_lower, "must be > 0 (|b(t)| ≥ b_lower > 0)")
        if self.b_upper != 0 and not self.b_upper >= self.b_lower:
            raise ParameterError(
                "b_upper", self.b_upper, f"must be >= b_lower = {self.b_lower!r} (or 0 for 2 b_lower)"
            )
        if self.b_sign not in (1, -1) or isinstance(self.b_sign, bool):
            raise ParameterError("b_sign", self.b_sign, "must be +1 or -1")
        set_(self, "b_sign", int(self.b_sign))
        set_(self, "check_conditions", bool(self.check_conditions))
        gain = GainFunction(mode=self.mode, T=self.T, rate=self.rate, eps0=self.eps0, eps_decay=self.eps_decay)
        set_(self, "T", gain.T)
        set_(self, "rate", gain.rate)
        set_(self, "eps0", gain.eps0)
        set_(self, "eps_decay", gain.eps_decay)
        set_(self, "gain", gain)

    # ------------------------------------------------------------------ derived values
    @property
    def n(self) -> int:
        """System order n (number of gains)."""
        return len(self.k)

    @property
    def b_ratio(self) -> float:
        """max|b(t)|/b_lower as the controller knows it: b_upper/b_lower, 2 when b_upper = 0."""
        return self.b_upper / self.b_lower if self.b_upper else 2.0

    @property
    def q(self) -> int:
        """Number of unknown parameters q (length of θ̂)."""
        return len(self.theta_hat0)

    @property
    def gamma_matrix(self) -> np.ndarray:
        """Γ as a q×q array."""
        return np.array(self.Gamma, dtype=float)

    @property
    def initial_estimates(self) -> np.ndarray:
        """Initial estimator state [θ̂(0), δ̂(0), ρ̂(0)], length q + 2."""
        return np.array([*self.theta_hat0, self.delta_hat0, self.rho_hat0])

    def replace(self, **changes: object) -> ControllerParams:
        """A copy with some fields changed, validated again."""
        values = {f.name: getattr(self, f.name) for f in fields(self) if f.init}
        values.update(changes)
        return ControllerParams(**values)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ theorem conditions
    def theorem_violations(self, form: str) -> list[ParameterError]:
        """The sufficient conditions these parameters violate (empty list when all hold).

        ``"strict-feedback"`` (Theorem 1) and ``"normal"`` (Theorem 2): k_i > n − i + 1 (all
        i, resp. i < n), γ_ρ > 0, sgn(ρ̂(0)) = sgn(b), k_n > 1/(b_lower·|ρ̂(0)|).
        ``"hua"`` (Hua et al., Theorem 2, as the paper's remark after [dVntau_mid] restates it):
        k_i > n − i + 1 for i < n, k_n > n and sgn(ρ̂(0)) = sgn(b); ρ̂(0) is the known 1/b.
        ``"linear"``: none (stability of A − BK is the designer's, see
        :mod:`ptac_cosim.compare.baselines`).
        """
        if form not in FORMS:
            raise ParameterError("form", form, f"must be one of {', '.join(FORMS)}")
        n = self.n
        out: list[ParameterError] = []
        if form == "linear":
            return out
        last = {"strict-feedback": n, "normal": n - 1, "hua": n - 1}[form]
        for i in range(1, last + 1):
            if not self.k[i - 1] > n - i + 1:
                out.append(
                    ParameterError(
                        f"k[{i}]", self.k[i - 1], f"Theorem condition k_{i} > {n - i + 1} violated"
                    )
                )
        if form == "hua" and not self.k[-1] > n:
            out.append(ParameterError(f"k[{n}]", self.k[-1], f"Hua et al. condition k_n > n = {n} violated"))
        if form != "hua" and not self.gamma_rho > 0:
            out.append(ParameterError("gamma_rho", self.gamma_rho, "Theorem condition gamma_rho > 0 violated"))
        if self.rho_hat0 * self.b_sign <= 0:
            out.append(
                ParameterError(
                    "rho_hat0", self.rho_hat0, f"Theorem condition sgn(rho_hat0) = sgn(b) = {self.b_sign:+d} violated"
                )
            )
        scale = self.b_lower * abs(self.rho_hat0)  # may underflow to 0 (b_lower = rho_hat0 = 1e-200)
        bound = 1.0 / scale if scale > 0 else math.inf
        if form != "hua" and not self.k[-1] > bound:
            out.append(
                ParameterError(
                    f"k[{n}]", self.k[-1], f"Theorem condition k_n > 1/(b_lower*|rho_hat0|) = {bound:.6g} violated"
                )
            )
        return out

    def check_theorem(self, form: str, n: int, q: int) -> None:
        """Check lengths against the law (n, q) and the theorem conditions.

        Raises
        ------
        ParameterError
            On a length mismatch, a gain k_i <= 0 for an adaptive form (a hard rule), or on the
            first violated condition when ``check_conditions`` is True (otherwise each
            violation is a ConditionWarning).
        """
        if self.n != n:
            raise ParameterError("k", self.k, f"must have n = {n} entries (one gain per state)")
        if self.q != q:
            raise ParameterError("theta_hat0", self.theta_hat0, f"must have q = {q} entries (regressor size)")
        if form != "linear" and any(ki <= 0 for ki in self.k):
            bad = next(i for i, ki in enumerate(self.k) if ki <= 0)
            raise ParameterError(f"k[{bad + 1}]", self.k[bad], f"must be > 0 (form {form!r})")
        for err in self.theorem_violations(form):
            if self.check_conditions:
                raise err
            warnings.warn(str(err), ConditionWarning, stacklevel=3)

    @classmethod
    def from_mapping(cls, values: dict, *, check_conditions: bool | None = None) -> ControllerParams:
        """Build from a mapping (e.g. a scenario's ``[controller.params]`` table).

        Unknown keys raise :class:`ParameterError` naming the key.
        """
        names = {f.name for f in fields(cls) if f.init}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ParameterError(
                unknown[0], values[unknown[0]], f"unknown controller parameter (known: {', '.join(sorted(names))})"
            )
        required = [f.name for f in fields(cls) if f.init and f.default is MISSING and f.default_factory is MISSING]
        missing = [name for name in required if name not in values]
        if missing:
            raise ParameterError(missing[0], None, "is required (it has no default): give it in [controller.params]")
        kwargs = dict(values)
        if check_conditions is not None:
            kwargs["check_conditions"] = check_conditions
        return cls(**kwargs)

    @classmethod
    def from_fmu_values(cls, values: Mapping[str, Any]) -> ControllerParams:
        """Build from the controller FMU's parameter values (its FMI variables).

        The one map from the FMU's parameters to the law's, used by the controller FMU
        (``fmu_src/ptac_controller.py``) and by the tests that mirror it. The FMU declares Γ by
        its diagonal and the gain rate twice, once per mode that has one, so:

        * ``k[i]``, ``theta_hat0[j]``, ``Gamma[j]`` (i = 1..n, j = 1..q, consecutive from 1) give
          k, θ̂(0) and diag Γ; a vector may also be given whole under its own name (``"k"``: a
          sequence);
        * ``rate`` is ``rate_exponential`` in the exponential mode, ``rate_super_exponential`` in
          the super-exponential one, and the mode's default otherwise;
        * ``gamma_delta``, ``gamma_rho``, ``delta_hat0``, ``rho_hat0``, ``b_lower``, ``b_upper``,
          ``b_sign``, ``mode``, ``T``, ``eps0``, ``eps_decay`` and ``check_conditions`` are taken
          as they are.

        Every other key (the sampling parameters, :class:`~ptac_cosim.core.sampling.SamplingParams`)
        is ignored.

        Parameters
        ----------
        values : mapping
            Parameter values by FMI name (the variables of
            :func:`ptac_cosim.fmus.variables.controller_table`).

        Returns
        -------
        ControllerParams
            Validated as the constructor validates (hard rules; the theorem conditions are
            checked against a law by :meth:`check_theorem`).

        Raises
        ------
        ParameterError
            A value breaks a hard rule (the message names the parameter, its value and the rule).
        KeyError
            A scalar parameter is missing.
        """

        def vector(name: str) -> tuple:
            if name in values:
                return tuple(values[name])
            out, i = [], 1
            while f"{name}[{i}]" in values:
                out.append(values[f"{name}[{i}]"])
                i += 1
            return tuple(out)

        mode = values["mode"]
        rate = {"exponential": values["rate_exponential"], "super-exponential": values["rate_super_exponential"]}
        return cls(
            k=vector("k"),
            theta_hat0=vector("theta_hat0"),
            Gamma=list(vector("Gamma")),
            gamma_delta=values["gamma_delta"],
            gamma_rho=values["gamma_rho"],
            delta_hat0=values["delta_hat0"],
            rho_hat0=values["rho_hat0"],
            b_lower=values["b_lower"],
            b_upper=values["b_upper"],
            b_sign=values["b_sign"],
            mode=mode,
            T=values["T"],
            rate=rate.get(mode),
            eps0=values["eps0"],
            eps_decay=values["eps_decay"],
            check_conditions=values["check_conditions"],
        )

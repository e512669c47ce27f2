"""The paper's two plants as pure functions ``f(t, x, u, params)`` (section SIMULATIONS).

Example 1 — benchmark (strict feedback, n = 3, q = 1; adapted from Krstić et al.)::

    ẋ₁ = x₂ + θ(t, x) x₁
    ẋ₂ = x₃
    ẋ₃ = b(t) u
    θ(t, x) = θ₀ + a_c cos(ω_c x₁ t) + a_s sin(x₃² t) + a_q sgn(sin(ω_q t))
    b(t)    = b₀ + a_b cos(ω_b t)

with θ₀ = 1, a_c = 0.6, ω_c = 40, a_s = 0.2, a_q = 0.2, ω_q = 20, b₀ = 1.4, a_b = 0.2,
ω_b = 10 (so b_lower = 1.2 and δ_θ = 1, both unknown to the controller but b_lower).

Example 2 — wing rock (normal form, n = 2, q = 2; x₁ roll angle φ, x₂ roll rate p,
u = C_δA)::

    ẋ₁ = x₂
    ẋ₂ = b(t) u + θ₁(t) x₁ + θ₂(t) x₂
    θ_i(t) = θ_i⁰ (1 + a_θ sgn(sin(ω t)))
    b(t)   = b₀ + a_b sgn(sin(ω t)) cos(t)

with θ⁰ = [−26.6667, 0.67485] (wind-tunnel data at α = 30°), a_θ = 0.2, ω = 3, b₀ = 2,
a_b = 0.2 (b_lower = 1.8).

The sgn(·) terms switch at known instants t = mπ/ω. Each plant lists them
(:meth:`PlantModel.switching_times`) and takes the sign in force on an interval as the
``branch`` argument, so an integrator can step exactly onto the switches and integrate each
smooth piece with the sign frozen, instead of smearing the discontinuity. With
``branch=None`` the sign is computed from t (sgn(0) = 0 at the instants themselves).

This module is numpy-only: the plant FMUs bundle it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

from .errors import ParameterError
from .gains import check_finite

__all__ = ["PlantModel", "Benchmark", "WingRock", "PLANTS", "get_plant"]


def _sgn_sin(omega: float, t: np.ndarray | float, branch: float | None) -> np.ndarray:
    return np.sign(np.sin(omega * np.asarray(t, dtype=float))) if branch is None else np.asarray(branch, float)


def _sgn_point(omega: float, t: float, branch: float | None) -> float:
    if branch is not None:
        return float(branch)
    v = math.sin(omega * t)
    return float((v > 0) - (v < 0))


def _switches(omega: float, t0: float, t1: float) -> np.ndarray:
    """Instants mπ/ω strictly inside (t0, t1)."""
    if omega == 0 or t1 <= t0:
        return np.empty(0)
    period = math.pi / abs(omega)
    m0 = math.floor(t0 / period) + 1
    m1 = math.ceil(t1 / period) - 1
    ts = np.arange(m0, m1 + 1) * period
    return ts[(ts > t0) & (ts < t1)]


@dataclass(frozen=True)
class PlantModel:
    """Base of the paper's plants: data fields are validated finite; subclasses add the model."""

    #: Registry name, state count, default initial state.
    name: ClassVar[str] = ""
    n: ClassVar[int] = 0
    x0_default: ClassVar[tuple[float, ...]] = ()
    #: Known lower bound of |b(t)| and sign of b (what the controller may know).
    b_lower: ClassVar[float] = 0.0
    b_sign: ClassVar[int] = 1

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                object.__setattr__(
                    self, f.name, tuple(check_finite(f"{f.name}[{i}]", v) for i, v in enumerate(value, start=1))
                )
            else:
                object.__setattr__(self, f.name, check_finite(f.name, value))

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(f"x{i + 1}" for i in range(self.n))

    @property
    def switch_omega(self) -> float:
        """ω of the switching function sgn(sin(ω t))."""
        raise NotImplementedError

    def switching_times(self, t0: float, t1: float) -> np.ndarray:
        """Switching instants of the sgn(·) terms strictly inside (t0, t1), ascending."""
        return _switches(self.switch_omega, t0, t1)

    def branch(self, t0: float, t1: float) -> float:
        """The sign sgn(sin(ω t)) in force on an interval (t0, t1) free of switches."""
        return float(np.sign(np.sin(self.switch_omega * 0.5 * (t0 + t1))))

    def dynamics(self, t, x, u, branch: float | None = None) -> np.ndarray:
        """ẋ = f(t, x, u) — vectorised over trailing axes of x (shape ``(n,) + S``)."""
        raise NotImplementedError

    def dynamics_point(self, t: float, x, u: float, branch: float | None = None) -> list[float]:
        """:meth:`dynamics` at one point, in Python floats (what the plant FMUs integrate).

        This default goes through :meth:`dynamics`; the paper's plants override it.
        """
        return [float(v) for v in self.dynamics(t, np.asarray(x, dtype=float), u, branch)]

    @property
    def nominal_theta(self) -> tuple[float, ...]:
        """The nominal θ a designer would take from the data (the time-average of θ(t))."""
        raise NotImplementedError

    @property
    def nominal_b(self) -> float:
        """The nominal control gain (the time-average of b(t))."""
        raise NotImplementedError

    def theta(self, t, x, branch: float | None = None) -> np.ndarray:
        """θ(t) (shape ``(q,) + S``), for tests and plots."""
        raise NotImplementedError

    def b(self, t, branch: float | None = None) -> np.ndarray:
        """b(t)."""
        raise NotImplementedError

    @classmethod
    def from_mapping(cls, values: dict) -> PlantModel:
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ParameterError(
                unknown[0],
                values[unknown[0]],
                f"unknown {cls.name} plant parameter (known: {', '.join(sorted(names))})",
            )
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


@dataclass(frozen=True)
class Benchmark(PlantModel):
    """Example 1, the benchmark plant (see the module docstring for the equations)."""

    name = "benchmark"
    n = 3
    x0_default = (0.2, 0.0, -0.2)
    b_lower = 1.2
    b_sign = 1

    theta0: float = 1.0
    a_cos: float = 0.6
    w_cos: float = 40.0
    a_sin: float = 0.2
    a_sgn: float = 0.2
    w_sgn: float = 20.0
    b0: float = 1.4
    b_amp: float = 0.2
    b_omega: float = 10.0

    @property
    def switch_omega(self) -> float:
        return self.w_sgn

    @property
    def nominal_theta(self) -> tuple[float, ...]:
        return (self.theta0,)  # the cos, sin and sgn terms average to zero

    @property
    def nominal_b(self) -> float:
        return self.b0

    def theta(self, t, x, branch=None):
        t = np.asarray(t, dtype=float)
        x = np.asarray(x, dtype=float)
        th = (
            self.theta0
            + self.a_cos * np.cos(self.w_cos * x[0] * t)
            + self.a_sin * np.sin(x[2] ** 2 * t)
            + self.a_sgn * _sgn_sin(self.w_sgn, t, branch)
        )
        return th[None]

    def b(self, t, branch=None):
        return self.b0 + self.b_amp * np.cos(self.b_omega * np.asarray(t, dtype=float))

    def dynamics(self, t, x, u, branch=None):
        x = np.asarray(x, dtype=float)
        th = self.theta(t, x, branch)[0]
        bu = self.b(t, branch) * np.asarray(u, dtype=float)
        return np.stack(np.broadcast_arrays(x[1] + th * x[0], x[2], bu))

    def dynamics_point(self, t, x, u, branch=None):
        x1, x2, x3 = float(x[0]), float(x[1]), float(x[2])
        sgn = _sgn_point(self.w_sgn, t, branch)
        th = (
            self.theta0
            + self.a_cos * math.cos(self.w_cos * x1 * t)
            + self.a_sin * math.sin(x3 * x3 * t)
            + self.a_sgn * sgn
        )
        return [x2 + th * x1, x3, (self.b0 + self.b_amp * math.cos(self.b_omega * t)) * u]


@dataclass(frozen=True)
class WingRock(PlantModel):
    """Example 2, the wing-rock plant (see the module docstring for the equations)."""

    name = "wing-rock"
    n = 2
    x0_default = (0.2, 0.0)
    b_lower = 1.8
    b_sign = 1

    theta1: float = -26.6667
    theta2: float = 0.67485
    a_theta: float = 0.2
    omega: float = 3.0
    b0: float = 2.0
    b_amp: float = 0.2

    @property
    def switch_omega(self) -> float:
        return self.omega

    @property
    def nominal_theta(self) -> tuple[float, ...]:
        return (self.theta1, self.theta2)  # the wind-tunnel values; sgn(sin ωt) averages to zero

    @property
    def nominal_b(self) -> float:
        return self.b0

    def theta(self, t, x=None, branch=None):
        sw = _sgn_sin(self.omega, t, branch)
        scale = 1.0 + self.a_theta * sw
        return np.stack([self.theta1 * scale, self.theta2 * scale])

    def b(self, t, branch=None):
        t = np.asarray(t, dtype=float)
        return self.b0 + self.b_amp * _sgn_sin(self.omega, t, branch) * np.cos(t)

    def dynamics(self, t, x, u, branch=None):
        x = np.asarray(x, dtype=float)
        th = self.theta(t, x, branch)
        bu = self.b(t, branch) * np.asarray(u, dtype=float)
        return np.stack(np.broadcast_arrays(x[1], bu + th[0] * x[0] + th[1] * x[1]))

    def dynamics_point(self, t, x, u, branch=None):
        x1, x2 = float(x[0]), float(x[1])
        sgn = _sgn_point(self.omega, t, branch)
        scale = 1.0 + self.a_theta * sgn
        b = self.b0 + self.b_amp * sgn * math.cos(t)
        return [x2, b * u + self.theta1 * scale * x1 + self.theta2 * scale * x2]


PLANTS: dict[str, type[PlantModel]] = {cls.name: cls for cls in (Benchmark, WingRock)}


def get_plant(name: str, values: dict | None = None) -> PlantModel:
    """The plant model registered as ``name`` with data ``values`` (defaults: the paper's)."""
    try:
        cls = PLANTS[name]
    except KeyError:
        raise ParameterError("plant.model", name, f"unknown plant (known: {', '.join(PLANTS)})") from None
    return cls.from_mapping(values or {})

"""The linear baseline: a fixed state feedback u = −K x (for the comparison controllers).

The non-adaptive, non-prescribed-time controller an engineer would try first: a row K
designed on the plant linearised at the origin with nominal θ and b (an LQR or a pole
placement, see :mod:`ptac_cosim.compare.baselines`, which designs it with python-control at build
time). In the controller parameters, ``k`` holds K and ρ̂(0) multiplies it (u = ρ̂(0)·(−K x),
so ρ̂(0) = 1 leaves K as designed); there is no adaptation (γ_ρ = 0; θ̂ and δ̂ stay at their
initial values). Run it in the ``"asymptotic"`` mode (μ = 1): the law is then on for all t.

This module is numpy-only: it is bundled into the controller FMU.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np

from .law import AdaptiveLaw
from .params import ControllerParams

__all__ = ["LinearFeedbackLaw"]


class LinearFeedbackLaw(AdaptiveLaw):
    """u = −ρ̂(0) K x with K = ``params.k``, behind the common :class:`AdaptiveLaw` interface.

    Parameters
    ----------
    params : ControllerParams
        ``k`` = K (any finite signs), ``gamma_rho`` = 0.
    n, q : int
        Order and regressor size (θ̂ keeps q entries, frozen, so that the estimator state has
        the shape every law shares).

    Notes
    -----
    ``gain`` (the K output) is ‖K‖₂ and the diagnostic ``v`` is K x (so ū = −v).
    """

    form = "linear"
    adapts_rho = False

    def __init__(self, params: ControllerParams, n: int, q: int) -> None:
        super().__init__(params, n, q)
        self._norm = float(np.linalg.norm(self._k))

    @classmethod
    def from_module(cls, module: ModuleType, params: ControllerParams) -> LinearFeedbackLaw:
        """Build from a generated module of form ``"linear"`` (its N and Q)."""
        if module.FORM != "linear":
            raise ValueError(f"law module {module.__name__} is {module.FORM!r}, not 'linear'")
        return cls(params, int(module.N), int(module.Q))

    @property
    def diagnostic_names(self) -> tuple[str, ...]:
        return ("v",)

    def _evaluate(self, x, theta_hat, delta_hat, mu, eps):  # noqa: D102 (see base class)
        v = np.tensordot(self._k, x, axes=(0, 0))
        zero = np.zeros_like(v)
        return -v, np.full_like(v, self._norm), v[None], np.zeros_like(theta_hat), zero

    def _evaluate_point(self, x, theta_hat, delta_hat, mu, eps):  # noqa: D102 (see base class)
        v = sum(k * xi for k, xi in zip(self._k_list, x, strict=True))
        return -v, self._norm, [v], [0.0] * len(theta_hat), 0.0

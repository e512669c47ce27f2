"""Design of the linear baseline: LQR or pole placement on the linearised design model.

The comparison controller an engineer would try first (issue "Comparison controllers"): take
the controller spec's model, ẋ_i = φ_i(x)ᵀθ + x_{i+1}, ẋ_n = φ_n(x)ᵀθ + b u, at the nominal θ
and b (the plant's time-averages, or the scenario's ``[compare]`` values), linearise it at the
origin,

    A = ∂(φ(x)ᵀθ)/∂x |_{x=0} + shift,    B = b e_n,

and design a row K for u = −K x with python-control: ``control.lqr(A, B, Q, R)`` (default) or
``control.place(A, B, poles)``. The derivatives are exact (sympy, on the same parsed
expressions the synthesis uses). The law is :class:`~ptac_cosim.core.linear.LinearFeedbackLaw`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.errors import ParameterError

__all__ = ["DesignError", "LinearDesign", "linearise", "design_state_feedback"]


class DesignError(ValueError):
    """A baseline cannot be designed (e.g. an uncontrollable linearisation)."""


@dataclass(frozen=True)
class LinearDesign:
    """A designed state feedback u = −K x and what it was designed on.

    Attributes
    ----------
    A, B : ndarray
        The linearisation (n×n, n×1).
    K : ndarray
        The gain row (n,).
    poles : ndarray
        Eigenvalues of A − BK.
    method : str
        ``"lqr"`` or ``"place"``.
    """

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    poles: np.ndarray
    method: str


def linearise(spec, theta: Sequence[float], b: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the spec's model at x = 0, u = 0, with θ = ``theta`` and gain ``b``.

    Parameters
    ----------
    spec : ControllerSpec
        Any form; its regressors φ_1..φ_n define the model [system].
    theta : sequence of float
        The nominal θ (length q).
    b : float
        The nominal control gain.

    Raises
    ------
    ParameterError
        ``theta`` of the wrong length or a non-finite value.
    """
    import sympy

    from ..synthesis.expressions import parse_expression, state_symbol

    n, q = spec.n, spec.q
    theta = np.asarray(theta, dtype=float).ravel()
    if theta.size != q:
        raise ParameterError("compare.theta_nominal", theta.tolist(), f"must have q = {q} entries")
    if not (np.all(np.isfinite(theta)) and np.isfinite(b)):
        raise ParameterError("compare.theta_nominal/b_nominal", [*theta.tolist(), b], "must be finite")
    xs = [state_symbol(i) for i in range(1, n + 1)]
    origin = dict.fromkeys(xs, 0)
    A = np.zeros((n, n))
    for i, row in enumerate(spec.phi):
        phi = [parse_expression(text, n) for text in row]
        f = sum((th * p for th, p in zip(theta.tolist(), phi, strict=True)), sympy.Integer(0))
        for j, x in enumerate(xs):
            A[i, j] = float(sympy.diff(f, x).subs(origin))
        if i + 1 < n:
            A[i, i + 1] += 1.0
    B = np.zeros((n, 1))
    B[-1, 0] = float(b)
    return A, B


def _weight(name: str, value: object, size: int) -> np.ndarray:
    """A weight from a scalar (·I), a diagonal or a full matrix; symmetric."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, value, "must be a number, a vector or a matrix") from None
    if arr.ndim == 0:
        arr = arr * np.eye(size)
    elif arr.ndim == 1 and arr.size == size:
        arr = np.diag(arr)
    if arr.shape != (size, size) or not np.all(np.isfinite(arr)):
        raise ParameterError(name, value, f"must be a finite scalar, length-{size} diagonal or {size}x{size} matrix")
    if not np.allclose(arr, arr.T):
        raise ParameterError(name, value, "must be symmetric")
    return arr


def design_state_feedback(
    A: np.ndarray,
    B: np.ndarray,
    *,
    Q: object = 1.0,
    R: object = 1.0,
    poles: Sequence[complex] | None = None,
) -> LinearDesign:
    """Design K for u = −K x: LQR with weights Q, R, or pole placement at ``poles``.

    Parameters
    ----------
    A, B : ndarray
        Linearisation, n×n and n×1.
    Q : float, sequence or matrix
        State weight Q ⪰ 0 (scalar → Q·I, vector → diagonal).
    R : float
        Input weight R > 0.
    poles : sequence, optional
        Closed-loop poles (n, in the open left half-plane): ``control.place`` instead of LQR.

    Raises
    ------
    DesignError
        (A, B) not controllable, or python-control's design fails.
    ParameterError
        A weight or a pole breaks its rule.
    """
    import control

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n = A.shape[0]
    rank = int(np.linalg.matrix_rank(control.ctrb(A, B)))
    if rank < n:
        raise DesignError(
            f"the linearisation at the origin is not controllable (rank [B, AB, ...] = {rank} < n = {n}; "
            f"A = {A.tolist()}, B = {B.ravel().tolist()}): no state feedback can be designed"
        )
    if poles is not None:
        p = np.asarray(poles, dtype=complex).ravel()
        if p.size != n or not np.all(np.isfinite(p)) or np.any(p.real >= 0):
            raise ParameterError("compare.lqr.poles", list(poles), f"must be {n} finite poles with Re < 0")
        try:
            K = np.asarray(control.place(A, B, p), dtype=float).ravel()
        except Exception as exc:  # noqa: BLE001 (python-control raises several kinds)
            raise DesignError(f"pole placement at {p.tolist()} failed: {exc}") from None
        method = "place"
    else:
        Qm = _weight("compare.lqr.Q", Q, n)
        Rm = _weight("compare.lqr.R", R, 1)
        if np.min(np.linalg.eigvalsh(Qm)) < 0:
            raise ParameterError("compare.lqr.Q", Q, "must be positive semi-definite")
        if not Rm[0, 0] > 0:
            raise ParameterError("compare.lqr.R", R, "must be > 0")
        try:
            K = np.asarray(control.lqr(A, B, Qm, Rm)[0], dtype=float).ravel()
        except Exception as exc:  # noqa: BLE001
            raise DesignError(f"LQR design failed (Q = {Qm.tolist()}, R = {Rm[0, 0]}): {exc}") from None
        method = "lqr"
    closed = np.linalg.eigvals(A - B @ K[None, :])
    return LinearDesign(A=A, B=B, K=K, poles=closed, method=method)

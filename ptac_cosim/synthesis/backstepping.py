"""Theorem 1 (strict feedback): backstepping with two tuning functions, on an SSA graph.

Builds, for a strict-feedback :class:`~ptac_cosim.synthesis.spec.ControllerSpec`, the graph of
TABLE I (right column) as restated in docs/equations.md, section "Theorem 1 — strict feedback":

    z_i = x_i − α_{i−1},   w_i = φ_i − Σ_{j<i} ∂α_{i−1}/∂x_j φ_j,   N_i = √(z_i² w_iᵀw_i + ε²)
    τ_θ,i = Σ_{j≤i} w_j z_j,   τ_δ,i = Σ_{j≤i} z_j² w_jᵀw_j / N_j
    α_i = −k_i μ z_i − δ̂ z_i w_iᵀw_i / N_i − Ψ_i          (i = 1..n−1)  [alpha1], [alpha-i]
    Ψ_n = Ψ                                                                   [Psi]
    ū = −K z_n,  K = k_n μ + δ̂ w_nᵀw_n / N_n + Ψ² / √(z_n²Ψ² + ε²)           [K]
    θ̂̇ = Γ τ_θ,n,   δ̂̇ = γ_δ τ_δ,n                        [d_theta], [update law of delta]

where Ψ_i is the step-i analogue of [Psi], Ψ_1 = w_1ᵀθ̂ and, for i >= 2,

    Ψ_i = z_{i−1} + w_iᵀθ̂ + f_oi − Ψ_θ,i − Ψ_δ,i
    f_oi = −Σ_{j<i} ∂α_{i−1}/∂x_j x_{j+1} − D_t α_{i−1}                           [foi]
    Ψ_θ,i = ∂α_{i−1}/∂θ̂ Γ τ_θ,i + Σ_{j=2}^{i−1} z_j ∂α_{j−1}/∂θ̂ Γ w_i            [Psi_theta]
    Ψ_δ,i = γ_δ ∂α_{i−1}/∂δ̂ τ_δ,i + γ_δ (z_i w_iᵀw_i / N_i) Σ_{j=2}^{i−1} ∂α_{j−1}/∂δ̂ z_j
                                                                          [Psi_delta_theta]

Expanding −Ψ_i in α_i gives SPEC's α_i term by term.

The *staged* variant (``strict_feedback_graph(spec, staged=True)``, the law of the step-aware
sampled controller, docs/discretisation.md "Every stage step-aware") evaluates each
intermediate stage's nonlinear damping implicitly over a τ-step: its gain κ_i = δ̂ w_iᵀw_i/N_i
becomes κ_i/(1 + c κ_i/μ) (c = 1 − e^{−Δτ_s}, a leaf ``stage_c``; h_s = c/μ is the step a τ-step
of Δτ_s covers, (T − t)(1 − e^{−Δτ_s}) in the prescribed-time mode), i.e.

    α_i = −k_i μ z_i − δ̂ z_i w_iᵀw_i/N_i · F_i − Ψ_i,   F_i = 1/(1 + c δ̂ w_iᵀw_i/(N_i μ)),

and outputs the regressor energy W = Σ_i w_iᵀw_i (``"wsum"``) the sampled estimators are
normalised with. c = 0 is the paper's law (F_i = 1), though not bit for bit: the paper's law
stays the graph without F_i. Time enters only through μ^(j) and
ε^(j) (leaves ``mu<j>``, ``eps<j>``); D_t is the graph's time derivation.

Hua et al.'s reduction (spec form ``"hua"``; the paper's remark after [dVntau_mid]) is the
same derivation with the robust redesign switched off — v_i ≡ 0, i.e. no δ̂ term in α_i and
Ψ_δ,i = 0 — and the certainty-equivalence control of the remark in place of [K]:

    α_i = −k_i μ z_i − Ψ_i,   ū = −k_n μ z_n − Ψ,   δ̂̇ = 0      (gain output: k_n μ)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import sympy

from ..core.errors import ParameterError
from .expressions import parse_expression
from .graph import TIME, Graph
from .spec import ControllerSpec

__all__ = ["LawGraph", "regressor_graph", "strict_feedback_graph"]


@dataclass(frozen=True)
class LawGraph:
    """A graph and its named outputs (atoms), ready for code generation.

    Attributes
    ----------
    graph : Graph
        The SSA graph.
    outputs : dict
        Output name → nested lists of atoms: ``"z"`` (n), ``"alpha"`` (n−1), ``"Psi"``,
        ``"gain"``, ``"ubar"``, ``"theta_hat_dot"`` (q), ``"delta_hat_dot"``, ``"w"`` (n×q);
        scalars are plain atoms.
    leaves : dict
        Leaf groups: ``"x"``, ``"theta_hat"``, ``"delta_hat"``, ``"mu"``, ``"eps"``, ``"k"``,
        ``"Gamma"`` (q×q), ``"gamma_delta"``.
    """

    graph: Graph
    outputs: dict[str, Any]
    leaves: dict[str, Any]


def _state_leaves(graph: Graph, n: int) -> list[sympy.Symbol]:
    return [graph.variable(f"x{i}") for i in range(1, n + 1)]


def _regressors(graph: Graph, spec: ControllerSpec) -> list[list[sympy.Expr]]:
    return [[graph.intern(parse_expression(t, spec.n)) for t in row] for row in spec.phi]


def regressor_graph(spec: ControllerSpec) -> LawGraph:
    """Graph of the regressors φ_1..φ_n alone (output ``"phi"``, n×q), for either form."""
    graph = Graph()
    x = _state_leaves(graph, spec.n)
    return LawGraph(graph=graph, outputs={"phi": _regressors(graph, spec)}, leaves={"x": x})


def _time_leaves(graph: Graph, prefix: str, count: int) -> list[sympy.Symbol]:
    """Leaves prefix0..prefix<count-1>, each the time derivative of the one before."""
    leaves: list[sympy.Symbol] = []
    successor = None
    for j in reversed(range(count)):
        successor = graph.time_leaf(f"{prefix}{j}", successor)
        leaves.append(successor)
    return leaves[::-1]


def strict_feedback_graph(spec: ControllerSpec, *, staged: bool = False) -> LawGraph:
    """Build the Theorem 1 law of ``spec`` on an SSA graph.

    Parameters
    ----------
    spec : ControllerSpec
        A spec of form ``"strict-feedback"`` (Theorem 1) or ``"hua"`` (its reduction to Hua
        et al.'s controller).
    staged : bool
        The staged variant of the strict-feedback law (module docstring): the intermediate
        stages' damping gains implicit over a τ-step (leaf ``stage_c``), and the output
        ``"wsum"``.

    Returns
    -------
    LawGraph
        The graph with outputs z, alpha, Psi, gain (K), ubar, theta_hat_dot, delta_hat_dot, w,
        wnwn (w_nᵀw_n).

    Raises
    ------
    ParameterError
        If ``spec.form`` is neither, or ``staged`` for the hua form (it has no damping).

    Notes
    -----
    Equations [alpha1], [alpha-i], [foi], [Psi_theta], [Psi_delta_theta], [Psi], [K],
    [d_theta] and [update law of delta] of the paper, in docs/equations.md's t-axis form (keeping γ_δ
    in δ̂̇). The derivatives ∂α_{i−1}/∂x_j, ∂α_{i−1}/∂θ̂, ∂α_{i−1}/∂δ̂ and D_t α_{i−1} are
    forward-mode derivatives over the graph (:meth:`Graph.diff`), never ``sympy.diff`` of an
    expanded α.
    """
    if spec.form not in ("strict-feedback", "hua"):
        raise ParameterError("form", spec.form, "Theorem 1 synthesis needs 'strict-feedback' or 'hua'")
    robust = spec.form == "strict-feedback"  # False: v_i ≡ 0 (Hua et al.)
    if staged and not robust:
        raise ParameterError("form", spec.form, "has no damping terms: the staged law is the strict-feedback form's")
    n, q = spec.n, spec.q
    g = Graph()
    leaves = _theorem1_leaves(g, n, q, staged)
    gd_law = leaves["gamma_delta"] if robust else sympy.Integer(0)  # Hua et al.: δ̂ enters nowhere
    st = _stages(g, spec, leaves, robust=robust)
    z, psi, s_n, n_n = st["z"], st["psi"], st["s_n"], st["n_n"]
    k_mu, damping = leaves["k"][n - 1] * leaves["mu"][0], leaves["delta_hat"] * s_n / n_n  # k_n μ, δ̂ w_nᵀw_n/N_n
    gain, ubar = _final_control(g, robust, k_mu=k_mu, z_n=z[-1], psi=psi, damping=damping, eps0=leaves["eps"][0])
    outputs: dict[str, Any] = {
        "z": z,
        "alpha": st["alpha"],
        "Psi": psi,
        "gain": gain,
        "ubar": ubar,
        "theta_hat_dot": [g.dot(leaves["Gamma"][a], st["tau_theta"]) for a in range(q)],
        "delta_hat_dot": g.intern(gd_law * st["tau_delta"]),
        "w": st["w"],
        "wnwn": s_n,  # w_nᵀw_n, the δ̂ damping factor of [K]
    }
    if staged:
        outputs["wsum"] = st["wsum"]
    return LawGraph(graph=g, outputs=outputs, leaves=leaves)


def _stages(g: Graph, spec: ControllerSpec, leaves: dict[str, Any], *, robust: bool) -> dict[str, Any]:
    """The recursion's stages i = 1..n: z_i, w_i, the tuning functions τ_θ, τ_δ, Ψ_i ([Psi])
    and the virtual controls α_i ([alpha1], [alpha-i]); returns them with the last stage's
    w_nᵀw_n (``s_n``), N_n (``n_n``) and, staged, W = Σ_i w_iᵀw_i (``wsum``)."""
    n, q = spec.n, spec.q
    x, th, dh, gamma = leaves["x"], leaves["theta_hat"], leaves["delta_hat"], leaves["Gamma"]
    k, stage_c = leaves["k"], leaves.get("stage_c")
    if not robust:  # v_i ≡ 0: δ̂ and γ_δ enter nowhere (the leaves stay, unread, for one signature)
        dh_law, gd_law = sympy.Integer(0), sympy.Integer(0)
    else:
        dh_law, gd_law = dh, leaves["gamma_delta"]
    phi = _regressors(g, spec)
    mu0, eps0 = leaves["mu"][0], leaves["eps"][0]

    alpha: list[sympy.Expr] = []  # α_1..α_{n−1}
    z: list[sympy.Expr] = []
    w: list[list[sympy.Expr]] = []
    d_alpha_dh: list[sympy.Expr] = []  # ∂α_m/∂δ̂, m = 1..
    d_alpha_dth: list[list[sympy.Expr]] = []  # ∂α_m/∂θ̂, m = 1..
    tau_theta: list[sympy.Expr] = [sympy.Integer(0)] * q
    tau_delta: sympy.Expr = sympy.Integer(0)
    psi = ratio = s_i = n_i = sympy.Integer(0)
    wsum: sympy.Expr = sympy.Integer(0)  # W = Σ_i w_iᵀw_i (staged)

    for i in range(1, n + 1):
        prev = alpha[-1] if alpha else sympy.Integer(0)
        z_i = g.intern(x[i - 1] - prev)
        d_x = [g.diff(prev, f"x{j}") for j in range(1, i)]
        w_i = [g.intern(phi[i - 1][a] - sympy.Add(*(d_x[j] * phi[j][a] for j in range(i - 1)))) for a in range(q)]
        s_i = g.dot(w_i, w_i)  # w_iᵀw_i
        if stage_c is not None:
            wsum = g.intern(wsum + s_i)
        n_i = g.intern(sympy.sqrt(z_i**2 * s_i + eps0**2))  # N_i
        ratio = g.intern(z_i * s_i / n_i)  # z_i w_iᵀw_i / N_i
        tau_theta = [g.intern(tau_theta[a] + w_i[a] * z_i) for a in range(q)]
        tau_delta = g.intern(tau_delta + z_i * ratio)
        z.append(z_i)
        w.append(w_i)
        psi = g.dot(w_i, th)  # Ψ_1 = w_1ᵀθ̂; the other terms vanish with α_0 = 0
        if i >= 2:
            d_alpha_dth.append([g.diff(prev, f"th{a}") for a in range(1, q + 1)])
            d_alpha_dh.append(g.diff(prev, "dh"))
            d_t = g.diff(prev, TIME)
            f_o = -sympy.Add(*(d_x[j] * x[j + 1] for j in range(i - 1))) - d_t  # [foi]
            d_alpha, tau = (d_alpha_dth, d_alpha_dh), (tau_theta, tau_delta)
            psi_theta, psi_delta = _psi_corrections(
                g, z, w_i, ratio, gamma=gamma, gd_law=gd_law, d_alpha=d_alpha, tau=tau
            )
            psi = g.intern(z[i - 2] + psi + f_o - psi_theta - psi_delta)
        if i < n:
            damping = dh_law * ratio  # δ̂ z_i w_iᵀw_i / N_i
            if stage_c is not None:  # its gain δ̂ w_iᵀw_i/N_i implicit over the stage's τ-step
                damping = damping * g.intern(1 / (1 + stage_c * dh * s_i / (n_i * mu0)))
            alpha.append(g.intern(-k[i - 1] * mu0 * z_i - damping - psi))

    return {
        "z": z,
        "w": w,
        "alpha": alpha,
        "psi": psi,
        "s_n": s_i,
        "n_n": n_i,
        "tau_theta": tau_theta,
        "tau_delta": tau_delta,
        "wsum": wsum,
    }


def _theorem1_leaves(g: Graph, n: int, q: int, staged: bool) -> dict[str, Any]:
    """The law's inputs on ``g``: states, estimates, μ and ε with their derivatives, the gains
    k_i, Γ, γ_δ and (``staged``) the stage step ``stage_c``, in the graph's order."""
    leaves: dict[str, Any] = {
        "x": _state_leaves(g, n),
        "theta_hat": [g.variable(f"th{a}") for a in range(1, q + 1)],
        "delta_hat": g.variable("dh"),
        "mu": _time_leaves(g, "mu", n + 1),
        "eps": _time_leaves(g, "eps", n + 1),
        "k": [g.parameter(f"k{i}") for i in range(1, n + 1)],
        "Gamma": [[g.parameter(f"G_{a}_{b}") for b in range(1, q + 1)] for a in range(1, q + 1)],
        "gamma_delta": g.parameter("gamma_delta"),
    }
    if staged:
        leaves["stage_c"] = g.parameter("stage_c")
    return leaves


def _psi_corrections(g: Graph, z, w_i, ratio, *, gamma, gd_law, d_alpha: tuple, tau: tuple):
    """The estimator terms of Ψ_i ([Psi_theta], [Psi_delta_theta]) at stage i = ``len(z)`` ≥ 2:
    ∂α_{i−1}/∂θ̂ Γ τ_θ plus the earlier stages' z_j ∂α_{j−1}/∂θ̂ Γ w_i, and the δ̂ terms alike;
    ``d_alpha`` is (∂α_m/∂θ̂, ∂α_m/∂δ̂) for m = 1..i−1, ``tau`` the tuning functions (τ_θ, τ_δ)."""
    (d_alpha_dth, d_alpha_dh), (tau_theta, tau_delta) = d_alpha, tau
    i = len(z)
    earlier = range(2, i)  # j = 2..i−1, pairing z_j with ∂α_{j−1}
    psi_theta = g.bilinear(d_alpha_dth[-1], gamma, tau_theta) + sympy.Add(
        *(z[j - 1] * g.bilinear(d_alpha_dth[j - 2], gamma, w_i) for j in earlier)
    )
    psi_delta = gd_law * d_alpha_dh[-1] * tau_delta + gd_law * ratio * sympy.Add(
        *(d_alpha_dh[j - 2] * z[j - 1] for j in earlier)
    )
    return psi_theta, psi_delta


def _final_control(g: Graph, robust: bool, *, k_mu: sympy.Expr, z_n, psi, damping, eps0):
    """The gain K ([K]) and ū = −K z_n of the last stage; without robust terms (Hua et al.) the
    remark's certainty-equivalence control ū = −k_n μ z_n − Ψ_n."""
    if robust:
        gain = g.intern(k_mu + damping + psi**2 / sympy.sqrt(z_n**2 * psi**2 + eps0**2))
        return gain, g.intern(-gain * z_n)
    gain = g.intern(k_mu)
    return gain, g.intern(-gain * z_n - psi)

"""The step-aware ("implicit") discretisation of the law: u for the coming step, and the gain bound.

The default discretisation of the Theorem 1 and 2 controllers
(:class:`~ptac_cosim.core.sampled.SampledController` calls these functions; docs/discretisation.md
derives them). The coordinate e the law drives (s for Theorem 2, z_n for Theorem 1) is predicted
at the end of the coming step on the nominal chain — θ(t) → θ̂ frozen, b(t) → b_lower·sgn(b),
RK4 sub-steps (:func:`chain_end`) — as e⁺ = w + g·u (w: the chain under u = 0; g = ∂e⁺/∂u). u is
chosen so that e⁺ satisfies the law's own decay equation at the step's end (backward Euler), with
the damping terms of ū evaluated at e⁺:

    e⁺ (1 + g ρ̂ k_n μ̄) + g ρ̂ [ψ² e⁺/√(ψ² e⁺² + ε²) + δ̂ F e⁺/√(F e⁺² + ε²)] = w,

μ̄ = Δτ/h the mean of μ = 1/(T − t) (eq:mu) over the step (prescribed-time mode), ψ and F = φᵀφ
(w_nᵀw_n) at the sample. The left side is increasing in e⁺, so the root lies in
[0, w/(1 + gρ̂k_nμ̄)] and a safeguarded Newton iteration finds it (:func:`implicit_control`);
u = (e⁺ − w)/g = −ρ̂ (k_n μ̄ + D(e⁺)) e⁺, which is the paper's ρ̂ ū ([u-normal]) as h → 0.

**The gain bound.** The control is robust to the unknown input gain up to the known bound b_upper
of |b(t)| (:attr:`~ptac_cosim.core.params.ControllerParams.b_ratio` = b_upper/b_lower, 2 unless
b_upper is given): the real end value is e⁺ = w + r·(e⁺_model − w) with r = |b|/b_lower ∈
[1, b_ratio], so removing a fraction c of w leaves 1 − r c; u is capped to remove at most
c = 2/(r_lo + r_hi) of w in one step — the minimax choice for r ∈ [r_lo, r_hi], with
|1 − r c| ≤ (r_hi − r_lo)/(r_hi + r_lo). The interval is the prior [1, b_ratio]
(c* = 2/(1 + b_ratio)) unless the last two steps measured r: each step that was the predicted
one gives r = (e_meas − w)/(g·u) at its end (:func:`measure_gain`); two consecutive measurements
that agree raise r_lo to their smaller one less a margin (:func:`gain_interval`), so c ≤ c*: the
measured gain only ever makes the step gentler. As h → 0 the cap never binds.

**The step h.** In FMI 2.0 u is read (direct feedthrough) before doStep says how long it will be
held. :func:`predicted_step` predicts h from what the importer has done: the controller's own
``h_next`` when the last step followed it; the last step again when the last two were equal (a
fixed-step importer); the last step's Δτ again in the prescribed-time mode otherwise (a τ-uniform
grid); before any step, min(h_max, (T − t)(1 − e^{−Δτ})) with the controller's ``dtau`` and
``h_max``. A prediction longer than the real step makes u gentler (safe); a shorter one makes it
stronger.

numpy-free: bundled into the controller FMU.
"""

from __future__ import annotations

import math

from .clock import step_dtau, tau_step
from .gains import GainFunction
from .law import AdaptiveLaw, PointOutput
from .stepping import TAU_CAP, _rk4

__all__ = [
    "GAIN_AGREEMENT",
    "GAIN_DOMINANCE",
    "GAIN_MARGIN",
    "implicit_control",
    "predicted_step",
    "measure_gain",
    "gain_interval",
    "step_aware_u",
    "chain_end",
    "chain_state",
    "contraction",
    "contraction_hint",
    "HINT_SLACK",
    "HINT_GROWTH",
]

#: The contraction hint keeps a step h whose predicted one-step contraction factor m(h) is at most
#: 1, or no worse than the two half steps would be together: m(h) ≤ (1 + HINT_SLACK)·m(h/2)²
#: (halving would then only cost steps: the loop itself does not contract e faster there), as
#: long as m(h) ≤ HINT_GROWTH: a larger predicted growth is the sampling's, not the loop's.
HINT_SLACK = 0.1
HINT_GROWTH = 2.0

# The measured lower bound of the input gain (module docstring; docs/discretisation.md, step 3 and
# "The measured lower bound of the gain"):
#: two consecutive measurements of r = |b|/b_lower raise the lower end of its interval only when they
#: agree to this relative tolerance;
GAIN_AGREEMENT = 0.05
#: a step measures r only when its control moved the predicted end value by at least this fraction of |w|;
GAIN_DOMINANCE = 0.5
#: the measured lower bound of r is the smaller measurement divided by 1 + this margin.
GAIN_MARGIN = 0.1


def _damping(e: float, psi: float, ff: float, delta_hat: float, eps: float) -> tuple[float, float]:
    """D(e) = ψ² e/√(ψ²e² + ε²) + δ̂ F e/√(F e² + ε²) and D'(e) ≥ 0."""
    e2 = eps * eps
    a2, b = psi * psi, delta_hat * ff
    na = math.sqrt(a2 * e * e + e2)
    nb = math.sqrt(ff * e * e + e2)
    return a2 * e / na + b * e / nb, a2 * e2 / na**3 + b * e2 / nb**3


def implicit_control(
    w: float,
    g: float,
    *,
    rho_hat: float,
    k_mu: float,
    psi: float,
    ff: float,
    delta_hat: float,
    eps: float,
    reach: float = 1.0,
) -> tuple[float, float]:
    """Solve the step-aware law for the end value e⁺ and return ``(u, e⁺)``.

    Solves e⁺ (1 + gρ̂ k_n μ̄) + gρ̂ D(e⁺) = w (module docstring) by Newton's method kept
    inside the bracket [0, w/(1 + gρ̂ k_n μ̄)] (bisection where a Newton step leaves it);
    u = (e⁺ − w)/g.

    Parameters
    ----------
    w, g : float
        The predicted end value under u = 0 and its sensitivity to u (g ρ̂ > 0).
    rho_hat, k_mu : float
        ρ̂ and k_n μ̄.
    psi, ff, delta_hat, eps : float
        ψ, F = φᵀφ, δ̂ and ε of the damping terms.
    """
    G = g * rho_hat
    a = 1.0 + G * k_mu
    lo, hi = (0.0, w / a) if w >= 0 else (w / a, 0.0)
    e = w / a
    e2 = eps * eps  # _damping's terms that do not depend on e, once
    a2, b = psi * psi, delta_hat * ff
    sqrt = math.sqrt
    for _ in range(60):
        na = sqrt(a2 * e * e + e2)  # d, dd = _damping(e, psi, ff, delta_hat, eps), written out
        nb = sqrt(ff * e * e + e2)
        d, dd = a2 * e / na + b * e / nb, a2 * e2 / na**3 + b * e2 / nb**3
        f = a * e + G * d - w
        if f > 0:
            hi = e
        elif f < 0:
            lo = e
        else:
            break
        step = f / (a + G * dd)
        new = e - step
        if not lo < new < hi:
            new = 0.5 * (lo + hi)
        if abs(new - e) <= 1e-15 * max(abs(e), 1e-300) or hi - lo <= 1e-15 * max(abs(lo), abs(hi), 1e-300):
            e = new
            break
        e = new
    if reach < 1.0 and abs(w - e) > reach * abs(w):  # never remove more than ``reach`` of w in one step
        e = (1.0 - reach) * w
    return (e - w) / g, e


def predicted_step(
    gain: GainFunction,
    t: float,
    steps: tuple[float | None, float | None],
    *,
    h_next: float,
    followed: bool,
    known_step: float | None,
    dtau: float,
    h_max: float,
) -> float:
    """The step the importer is expected to take next from t (module docstring, "The step h").

    Parameters
    ----------
    gain : GainFunction
        The law's gain function (its mode and T).
    t : float
        The current communication point.
    steps : (float or None, float or None)
        The last two steps (h_prev, h_last); None before there were any.
    h_next : float
        The step the controller recommends now.
    followed : bool
        Whether the last step was the ``h_next`` recommended before it.
    known_step : float or None
        The coming step where the caller knows it (the oracle of the sampled-data reference).
    dtau, h_max : float
        The controller's τ-uniform Δτ and largest step (the prediction before any step).

    Returns
    -------
    float
        The predicted h, in the prescribed-time mode at most (T − t)(1 − e^{−τ_cap}).
    """
    h_prev, h_last = steps
    prescribed = gain.mode == "prescribed"
    if known_step is not None:
        h = known_step
    elif followed:
        h = h_next
    elif h_last is None:
        h = h_max
        if prescribed:
            h = min(h, tau_step(gain.T, t, dtau))
    elif h_prev is not None and abs(h_last - h_prev) <= 1e-9 * max(h_last, h_prev):
        h = h_last
    elif prescribed and 0 < h_last < gain.T - (t - h_last):
        dtau_last = step_dtau(gain.T, t - h_last, h_last)
        h = tau_step(gain.T, t, dtau_last)
    else:
        h = h_last
    if prescribed:
        h = min(h, tau_step(gain.T, t, TAU_CAP))
    return h


def measure_gain(
    law: AdaptiveLaw, pred: list[float] | None, t: float, x: list[float], est: list[float]
) -> float | None:
    """r = |b|/b_lower measured over the step just completed, or None.

    r = (e − w)/(g·u) with [t_end, w, g·u] the step's prediction ``pred`` and e the driven
    coordinate at the new sample (t, x), evaluated with the estimates ``est`` the prediction used
    (the anchor's). None when the step was not the predicted one (no prediction, or it ends
    elsewhere), or when its control moved the end value by less than :data:`GAIN_DOMINANCE`·|w|
    (the model's drift error, not b, would dominate the ratio).

    Parameters
    ----------
    law : AdaptiveLaw
    pred : [t_end, w, g·u] or None
        The prediction made at the start of the step.
    t : float
        The new sample's time.
    x, est : list of float
        The measured state at t and the estimates the prediction used.
    """
    if pred is None or pred[0] != t:
        return None
    w, gu = pred[1], pred[2]
    if gu == 0.0 or not abs(gu) >= GAIN_DOMINANCE * abs(w):
        return None
    e = law.driven_point(t, x, est)
    m = (e - w) / gu
    return m if math.isfinite(m) else None


def gain_interval(b_ratio: float, m_last: float | None, m: float | None) -> tuple[float, float]:
    """The interval [r_lo, r_hi] of r = |b|/b_lower the coming step's reach is chosen for.

    The prior [1, b_ratio] (b_lower, b_upper), its lower end raised by the measurements: when
    the last two (``m_last``, of the step before, and ``m``, now) both exist, agree to
    :data:`GAIN_AGREEMENT` (max − min ≤ GAIN_AGREEMENT·min) and lie in
    [1/(1 + GAIN_AGREEMENT), b_ratio·(1 + GAIN_AGREEMENT)], r_lo = min/(1 + GAIN_MARGIN)
    clamped into [1, b_ratio]. r_hi stays b_ratio: a measurement can make the reach
    2/(r_lo + r_hi) gentler than the prior's minimax, never more aggressive, so a biased one
    never makes a step overshoot more than the prior allows.

    Parameters
    ----------
    b_ratio : float
        b_upper/b_lower (:attr:`~ptac_cosim.core.params.ControllerParams.b_ratio`).
    m_last, m : float or None
        The measurements (:func:`measure_gain`) of the last two steps.
    """
    tol = GAIN_AGREEMENT
    if m is None or m_last is None:
        return 1.0, b_ratio
    a, b = min(m_last, m), max(m_last, m)
    if not (b - a <= tol * a and a * (1.0 + tol) >= 1.0 and b <= b_ratio * (1.0 + tol)):
        return 1.0, b_ratio
    return min(max(a / (1.0 + GAIN_MARGIN), 1.0), b_ratio), b_ratio


def step_aware_u(
    law: AdaptiveLaw,
    t: float,
    x: list[float],
    h: float,
    out: PointOutput,
    est: list[float],
    *,
    reach: float,
    chain_substeps: int,
) -> tuple[float, float, float] | None:
    """u of the step-aware law for a step h from the sample (t, x), with its model's w and g.

    Parameters
    ----------
    law : AdaptiveLaw
        A step-aware law (:attr:`~ptac_cosim.core.law.AdaptiveLaw.step_aware`).
    t, x : float, list of float
        The sample.
    h : float
        The predicted step (> 0, :func:`predicted_step`).
    out : PointOutput
        The law at the sample (its u, ψ, F).
    est : list of float
        [θ̂, δ̂, ρ̂] at the sample.
    reach : float
        The largest fraction of w one step may remove, 2/(r_lo + r_hi) (:func:`gain_interval`).
    chain_substeps : int
        RK4 sub-steps of the nominal chain (:func:`chain_end`).

    Returns
    -------
    (u, w, g) or None
        None where the emulated u (``out.u``) stands: the chain's prediction failed or u is
        not finite.

    Raises
    ------
    ValueError, ArithmeticError
        From μ̄ or ε at t + h (the caller falls back to ``out.u``).
    """
    p = law.params
    q = law.q
    theta_hat, delta_hat, rho_hat = est[:q], est[q], est[q + 1]
    g_fn = p.gain
    if g_fn.mode == "prescribed":
        k_mu = p.k[-1] * step_dtau(g_fn.T, t, h) / h
    else:
        k_mu = p.k[-1] * g_fn.mu_point(t + h, 0)[0]
    eps = g_fn.eps_point(t + h, 0)[0]
    bu = p.b_lower * p.b_sign
    fast = law.chain_point
    try:
        u_probe = out.u if out.u != 0.0 else 1.0
        if fast is None:
            w = chain_end(law, t, h, x, theta_hat, est, 0.0, chain_substeps)
            g = (chain_end(law, t, h, x, theta_hat, est, bu * u_probe, chain_substeps) - w) / u_probe
        else:  # chain_end's calls, made here
            t_end = t + h
            w = law.driven_point(t_end, fast(h, x, theta_hat, 0.0, chain_substeps), est)
            g = (law.driven_point(t_end, fast(h, x, theta_hat, bu * u_probe, chain_substeps), est) - w) / u_probe
    except (ArithmeticError, ValueError):
        return None
    if not math.isfinite(w):
        return None
    if not math.isfinite(g) or g * p.b_sign <= 0:
        g = h * bu
    u, _ = implicit_control(
        w, g, rho_hat=rho_hat, k_mu=k_mu, psi=out.psi, ff=out.ff, delta_hat=delta_hat, eps=eps, reach=reach
    )
    if not math.isfinite(u):
        return None
    return u, w, g


def chain_state(
    law: AdaptiveLaw, h: float, x: list[float], theta_hat: list[float], bu: float, substeps: int
) -> list[float]:
    """x at the end of a step h on the nominal chain from ``x`` with b·u = ``bu`` held (RK4).

    The chain is the law's nominal model (:meth:`~ptac_cosim.core.law.AdaptiveLaw.drift_point`
    with θ → θ̂ frozen) plus b·u in the last equation, ``substeps`` RK4 steps; where the law has
    :attr:`~ptac_cosim.core.law.AdaptiveLaw.chain_point`, that (the same operations written out).
    """
    fast = law.chain_point
    if fast is not None:  # the same RK4 with the law's drift written into its stages (x only read)
        return fast(h, x, theta_hat, bu, substeps)
    n = law.n

    def f(_s: float, y: list[float]) -> list[float]:  # autonomous: θ̂ frozen, b·u held
        d = law.drift_point(y, theta_hat)
        d[n - 1] += bu
        return d

    return _rk4(f, 0.0, h, list(x), substeps)


def chain_end(
    law: AdaptiveLaw,
    t: float,
    h: float,
    x: list[float],
    theta_hat: list[float],
    est: list[float],
    bu: float,
    substeps: int,
) -> float:
    """e at t + h on the nominal chain from x at t with b·u = ``bu`` held (:func:`chain_state`):
    the law's last diagnostic (s or z_n) at the chain's end state, with the estimates ``est``."""
    fast = law.chain_point  # chain_state's fast path, called here directly
    y = chain_state(law, h, x, theta_hat, bu, substeps) if fast is None else fast(h, x, theta_hat, bu, substeps)
    return law.driven_point(t + h, y, est)


def contraction(
    law: AdaptiveLaw,
    t: float,
    x: list[float],
    h: float,
    est: list[float],
    u: float,
    *,
    e0: float,
    b_ratio: float,
    chain_substeps: int,
    estimates_at=None,
    w: float | None = None,
) -> float:
    """m(h): the step-aware law's predicted one-step contraction factor of e over a step h.

    With u held over the step, the end value of the driven coordinate is, on the nominal chain,
    e⁺(u) and, for the real gain r·b_lower (r = |b|/b_lower ∈ [1, b_ratio]),
    e⁺ ≈ w + r (e⁺(u) − w), w = e⁺(0): the law removes the fraction c = (w − e⁺(u))/w of w, and
    leaves at worst γ = max_r |1 − r c|. A perturbation of the sample's x_n (which moves e one for
    one) reaches the step's end amplified by A = ∂w/∂x_n (a forward difference on the chain). So

        m(h) = |A| γ,

    and the loop contracts over the step when m(h) ≤ 1 (docs/discretisation.md, "The step hint").
    The end values are taken in the next sample's coordinates: the estimates there
    (``estimates_at(y)``, the elapsed step's update from the chain's end state y) where e depends
    on them (Theorem 1's z_n); as h → 0, A → 1 and c → 0, so m → 1 from the law's own decay.

    Parameters
    ----------
    law : AdaptiveLaw
    t, x : float, list of float
        The sample.
    h : float
        The candidate step (> 0).
    est : list of float
        [θ̂, δ̂, ρ̂] at the sample.
    u : float
        The step-aware u for this step (:func:`step_aware_u`).
    e0 : float
        e at the sample (the difference's scale).
    b_ratio : float
        b_upper/b_lower.
    chain_substeps : int
    estimates_at : callable, optional
        y ↦ the estimates at the step's end from its end state y (None: ``est``).
    w : float, optional
        e⁺(0) where the caller has it: :func:`step_aware_u`'s w for this h is the same number
        when ``estimates_at`` is None (the same chain, u = 0, and e at its end with ``est``).
        Ignored where ``estimates_at`` is given.

    Returns
    -------
    float
        m(h) ≥ 0, or inf where a prediction is not finite.
    """
    p = law.params
    q = law.q
    theta_hat = est[:q]
    bu = p.b_lower * p.b_sign
    n = law.n

    fast = law.chain_point

    def end(x0: list[float], v: float) -> float:
        y = (
            chain_state(law, h, x0, theta_hat, bu * v, chain_substeps)
            if fast is None
            else fast(h, x0, theta_hat, bu * v, chain_substeps)
        )
        if estimates_at is None:
            return law.driven_point(t + h, y, est)
        return float(law.evaluate_point(t + h, y, estimates_at(y)).diag[-1])

    if w is None or estimates_at is not None:
        w = end(x, 0.0)
    d = 1e-6 * max(abs(x[n - 1]), abs(e0), 1e-12)
    xp = list(x)
    xp[n - 1] += d
    growth = abs((end(xp, 0.0) - w) / d)
    if w == 0.0:
        return growth if math.isfinite(growth) else math.inf
    c = (w - end(x, u)) / w
    m = growth * max(abs(1.0 - c), abs(1.0 - b_ratio * c))
    return m if math.isfinite(m) else math.inf


def contraction_hint(
    law: AdaptiveLaw,
    t: float,
    x: list[float],
    out: PointOutput,
    est: list[float],
    *,
    base: float,
    levels: int,
    chain_substeps: int,
    estimates_at=None,
) -> tuple[float, tuple[float, float, float] | None]:
    """h_next of the step-aware law: the longest step h_j = base·2^−j (j ≤ ``levels``) that contracts.

    m_j = :func:`contraction` of :func:`step_aware_u`'s u for h_j, from the schedule's own step
    ``base`` (the τ step, at most h_max) down by halvings; h_j is kept when m_j ≤ 1, or when
    m_j ≤ :data:`HINT_GROWTH` and m_j ≤ (1 + :data:`HINT_SLACK`)·m_{j+1}²: one step of h_j is then no worse than two of
    h_{j+1}, so a shorter step would only cost steps (where e alone does not contract even as
    h → 0, m_j → 1⁺ and the first candidate is kept). Past ``levels`` halvings the shortest
    candidate (docs/discretisation.md, "The step hint").

    Parameters
    ----------
    law, t, x, out, est :
        As for :func:`step_aware_u`.
    base : float
        The schedule's step from t.
    levels : int
        How many halvings may be tried.
    chain_substeps : int
    estimates_at : callable, optional
        (h, y) ↦ the estimates at t + h from the chain's end state y (see :func:`contraction`).

    Returns
    -------
    (h, model)
        The hint and :func:`step_aware_u`'s (u, w, g) for it (None where the model failed),
        computed with the prior gain interval [1, b_ratio].
    """
    b_ratio = law.params.b_ratio
    reach = 2.0 / (1.0 + b_ratio)
    e0 = float(out.diag[-1])

    def candidate(h: float) -> tuple[float, tuple | None]:
        try:
            model = step_aware_u(law, t, x, h, out, est, reach=reach, chain_substeps=chain_substeps)
            u = out.u if model is None else model[0]
            at = None if estimates_at is None else (lambda y: estimates_at(h, y))
            m = contraction(
                law, t, x, h, est, u, e0=e0, b_ratio=b_ratio, chain_substeps=chain_substeps, estimates_at=at,
                w=None if model is None else model[1],
            )  # fmt: skip
        except (ArithmeticError, ValueError):
            return math.inf, None
        return m, model

    h = base
    m, model = candidate(h)
    for _ in range(levels):
        if m <= 1.0:
            return h, model
        m_half, model_half = candidate(0.5 * h)
        if m <= HINT_GROWTH and m <= (1.0 + HINT_SLACK) * m_half * m_half:
            return h, model
        h, m, model = 0.5 * h, m_half, model_half
    return h, model

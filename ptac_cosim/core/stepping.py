"""What the FMUs do inside one communication step, and the step they recommend.

* :func:`plant_step` — a plant over [t, t + h] with u held: the step is split at the plant's
  switching instants and each smooth piece integrated with DOP853 at rtol 1e-12, the sign of
  the sgn(·) terms frozen on the piece.
* :func:`estimator_step` — the three estimators over [t, t + h] with the measured x held:
  classical RK4 on a fixed sub-grid whose points come from a counter (never ``t += h``).
  For the prescribed-time mode the sub-grid is uniform in τ = ln T − ln(T − t), where the
  estimator right-hand side (T − t)·f is bounded; the law is off from T on (non-stop
  implementation), so a step that reaches T integrates up to T(1 − e^{−τ_cap}) of the
  remaining interval and freezes the estimates after it.
* :func:`estimator_increment` — the step-aware discretisation's update of the estimators over
  an elapsed step: the update laws' rates at the estimates of the step's start (explicit in
  the estimates), x held at the step's later sample, integrated by Simpson's rule on the same
  sub-grid, the θ̂ and δ̂ increments normalised by the regressor energy.
* :func:`recommended_step` — the emulated controller's ``h_next``: the τ-uniform rule
  h = (T − t)(1 − e^{−Δτ}) capped by the gain rule h ≤ c / (b_lower·|ρ̂|·K) (K the total
  feedback gain, u = −ρ̂ K z_n: the sampled loop's fastest mode is |b|·|ρ̂|·K, at least
  b_lower·|ρ̂|·K) and by h_max.
* :func:`fixed_step_guard_trips` — the guard for importers that only offer a fixed
  communication step: near T such a step covers an ever larger share of the remaining time
  and the sampled loop loses stability; the guard says when to end the prescribed-time phase
  early (u = 0, estimators frozen) instead.

numpy-only at import; :func:`plant_step` imports scipy when first called.
"""

from __future__ import annotations

import math

import numpy as np

from .clock import dt_dtau, step_dtau, tau_nodes, tau_of, tau_step, time_of
from .law import AdaptiveLaw
from .plants import PlantModel

__all__ = [
    "plant_step",
    "estimator_step",
    "estimator_increment",
    "estimator_work_error",
    "recommended_step",
    "fixed_step_guard_trips",
    "TAU_CAP",
    "GUARD_DTAU",
    "H_SUB",
    "MAX_ESTIMATOR_SUBSTEPS",
]

#: How far into the remaining interval (in τ) a step that reaches T integrates the estimators.
TAU_CAP = 6.0
#: Default Δτ limit of the fixed-step guard (see :func:`fixed_step_guard_trips`).
GUARD_DTAU = 0.3
#: Largest RK4 sub-step of the estimators outside the prescribed-time mode (in t; see
#: :func:`estimator_step`), and the most sub-steps one communication step may take: about
#: 200,000 law evaluations, the plants' work limit. (In the prescribed-time mode the sub-grid is
#: in τ and bounded by TAU_CAP: no limit is needed.)
H_SUB = 1e-3
MAX_ESTIMATOR_SUBSTEPS = 50_000


def estimator_work_error(law: AdaptiveLaw, h: float) -> str:
    """Why a communication step of length h is too long for the estimators ('' when it is not).

    Outside the prescribed-time mode :func:`estimator_step` takes ceil(h/H_SUB) RK4 sub-steps:
    a step with more than :data:`MAX_ESTIMATOR_SUBSTEPS` (h > 50 s) is refused instead of
    taking unbounded time (h = 1e9 would be 1e12 sub-steps).
    """
    if law.params.gain.mode == "prescribed" or h / H_SUB <= MAX_ESTIMATOR_SUBSTEPS:
        return ""
    return (
        f"h = {h!r}: the estimators would need more than {MAX_ESTIMATOR_SUBSTEPS} RK4 sub-steps of {H_SUB!r} s "
        "(take smaller steps)"
    )


def plant_step(plant: PlantModel, t: float, h: float, x: np.ndarray, u: float, *, rtol: float = 1e-12) -> np.ndarray:
    """Integrate the plant over [t, t + h] with u held; returns x(t + h).

    Each smooth piece (between switching instants) is integrated with the Hairer–Wanner
    DOP853 code (``scipy.integrate.ode``, Fortran) on the plant's float right-hand side
    :meth:`~ptac_cosim.core.plants.PlantModel.dynamics_point` — the method of ``solve_ivp``'s
    DOP853 without its per-step Python overhead (ten times faster for these small systems).
    The absolute tolerance is rtol·max(‖x‖∞, 1e-300) of the state at the start of each
    piece, so the accuracy is relative to the state's size even as it goes to 0.

    A plant from equations (:class:`~ptac_cosim.core.equations.EquationPlant`, whose switches
    are not known in advance) is integrated with its switches located as events instead
    (:func:`~ptac_cosim.core.equations.step_with_events`).
    """
    from scipy.integrate import ode

    if getattr(plant, "switch_count", None) is not None:
        from .equations import step_with_events

        return step_with_events(plant, t, h, x, u, rtol=rtol)

    x = np.asarray(x, dtype=float)
    u = float(u)
    t_end = t + h
    cuts = plant.switching_times(t, t_end)
    bounds = [t, *cuts.tolist(), t_end]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if b <= a:
            continue
        branch = plant.branch(a, b)
        atol = rtol * max(float(np.max(np.abs(x))), 1e-300)
        solver = ode(lambda s, y, br=branch: plant.dynamics_point(s, y, u, br))
        solver.set_integrator("dop853", rtol=rtol, atol=atol, nsteps=1_000_000)
        solver.set_initial_value(x, a)
        y = solver.integrate(b)
        if not solver.successful() or not np.all(np.isfinite(y)):
            raise RuntimeError(f"plant integration failed on [{a!r}, {b!r}] (DOP853 status {solver.get_return_code()})")
        x = np.array(y, dtype=float)
    return x


def _rk4_source(n: int) -> str:
    """Python source of :func:`_rk4` for a state of size n, the stages written out.

    The same float operations in the same order as the loop form (on a list y)::

        ds = (s1 - s0) / m;  half, sixth = 0.5 ds, ds / 6
        for j < m:  s = s0 + j ds
            k1 = f(s, y);  k2 = f(s + half, y + half k1);  k3 = f(s + half, y + half k2)
            k4 = f(s + ds, y + ds k3);  y = y + sixth (k1 + 2 k2 + 2 k3 + k4)

    (every ``y + c k`` elementwise, left to right) without the per-stage list comprehensions.
    """
    ys = [f"y{i}" for i in range(n)]

    def unpack(names: list[str]) -> str:
        return "".join(f"{v}, " for v in names)

    def stage(c: str, k: int) -> str:
        return "[" + "".join(f"y{i} + {c} * k{k}_{i}, " for i in range(n)) + "]"

    lines = [
        "def rk4(f, s0, s1, y, m):",
        "    ds = (s1 - s0) / m",
        "    half, sixth = 0.5 * ds, ds / 6.0",
        f"    {unpack(ys)}= y",
        "    for j in range(m):",
        "        s = s0 + j * ds",
        f"        {unpack([f'k1_{i}' for i in range(n)])}= f(s, [{unpack(ys)}])",
        f"        {unpack([f'k2_{i}' for i in range(n)])}= f(s + half, {stage('half', 1)})",
        f"        {unpack([f'k3_{i}' for i in range(n)])}= f(s + half, {stage('half', 2)})",
        f"        {unpack([f'k4_{i}' for i in range(n)])}= f(s + ds, {stage('ds', 3)})",
        f"        {unpack(ys)}= "
        + "".join(f"y{i} + sixth * (k1_{i} + 2.0 * k2_{i} + 2.0 * k3_{i} + k4_{i}), " for i in range(n)),
        f"    return [{unpack(ys)}]",
    ]
    return "\n".join(lines) + "\n"


_RK4: dict[int, object] = {}


def _rk4(f, s0: float, s1: float, y: list[float], m: int) -> list[float]:
    """Classical RK4 on lists of floats, m equal sub-steps from a counter.

    Runs the form written out for ``len(y)`` (:func:`_rk4_source`, compiled once per size):
    the loop form's operations in its order. A right-hand side whose result is not of the
    state's size raises ValueError, as the loop form's ``zip(strict=True)`` does.
    """
    fn = _RK4.get(len(y))
    if fn is None:
        namespace: dict = {}
        exec(compile(_rk4_source(len(y)), "<ptac rk4>", "exec"), namespace)  # noqa: S102 - sizes only
        fn = _RK4[len(y)] = namespace["rk4"]
    return fn(f, s0, s1, y, m)


def _simpson_source(k: int, size: int) -> str:
    """Python source of :func:`_simpson` for k nodes and rates of ``size``, the sums written out."""
    rows = "".join(f"r{j}, " for j in range(k))
    ws = "".join(f"w{j}, " for j in range(k))
    unpack = [f"    {''.join(f'r{j}_{i}, ' for i in range(size))}= r{j}" for j in range(k)]
    terms = [f"c * (0.0 + {' + '.join(f'w{j} * r{j}_{i}' for j in range(k))})" for i in range(size)]
    lines = ["def simpson(c, weights, rates):", f"    {rows}= rates", f"    {ws}= weights", *unpack]
    return "\n".join([*lines, f"    return [{', '.join(terms)}]"]) + "\n"


_SIMPSON: dict[tuple[int, int], object] = {}


def _simpson(c: float, weights: list[float], rates: list[list[float]], size: int) -> list[float]:
    """[c·Σ_j w_j r_j[i]]_i, each sum from 0.0, node by node (the loop ``acc_i = acc_i + w_j·r_j[i]``).

    Written out for up to 9 nodes (compiled once per node count and size: the same additions in
    the same order); more nodes loop. Rates of another length than ``size`` raise ValueError.
    """
    k = len(rates)
    if len(weights) != k:
        raise ValueError("one weight per node")
    if k > 9:
        acc = [0.0] * size
        for w, rate in zip(weights, rates, strict=True):
            acc = [a + w * r for a, r in zip(acc, rate, strict=True)]
        return [c * a for a in acc]
    fn = _SIMPSON.get((k, size))
    if fn is None:
        namespace: dict = {}
        exec(compile(_simpson_source(k, size), "<ptac simpson>", "exec"), namespace)  # noqa: S102 - sizes only
        fn = _SIMPSON[k, size] = namespace["simpson"]
    return fn(c, weights, rates)


def _tau_span(T: float, t: float, h: float, substeps: int, dtau_sub: float) -> tuple[float, float, int]:
    """(τ0, τ1, m) of the estimators' sub-grid over a step h from t < T: its ends in τ (a step that
    reaches T integrates τ_cap into the remaining interval) and how many sub-steps of at most
    ``dtau_sub`` (at least ``substeps``)."""
    tau0 = tau_of(t, T) if t > 0 else 0.0
    tau1 = tau0 + (TAU_CAP if t + h >= T else step_dtau(T, t, h))
    return tau0, tau1, max(substeps, math.ceil((tau1 - tau0) / dtau_sub))


def estimator_step(
    law: AdaptiveLaw,
    t: float,
    h: float,
    x: np.ndarray,
    est: np.ndarray,
    *,
    substeps: int = 1,
    dtau_sub: float = 0.02,
    h_sub: float = H_SUB,
    x_end: list[float] | np.ndarray | None = None,
) -> np.ndarray:
    """Integrate [θ̂, δ̂, ρ̂] over [t, t + h] with x held (RK4, counter-based sub-grid).

    Parameters
    ----------
    law : AdaptiveLaw
    t, h : float
        Communication point and step size (h ≥ 0).
    x, est : ndarray
        Held measured state and estimator state at t.
    substeps : int
        Minimum number of RK4 sub-steps per communication step.
    dtau_sub, h_sub : float
        Largest sub-step in τ (prescribed-time mode) or in t (other modes).
    x_end : sequence of float, optional
        The measured x at t + h: x is then the straight line from ``x`` to it over the step
        instead of held (the step-aware discretisation integrates the elapsed step from its
        two samples, :mod:`~ptac_cosim.core.sampled`).
    """
    x = [float(v) for v in np.asarray(x, dtype=float).ravel()]
    t_start = t
    if x_end is None:

        def x_at(s: float) -> list[float]:
            return x

    else:
        dx = [float(b) - a for a, b in zip(x, np.asarray(x_end, dtype=float).ravel(), strict=True)]

        def x_at(s: float) -> list[float]:
            frac = (s - t_start) / h
            return [a + frac * d for a, d in zip(x, dx, strict=True)]

    est = np.asarray(est, dtype=float)
    gain = law.params.gain
    if h <= 0:
        return est
    y0 = [float(v) for v in est]
    point = law.evaluate_point
    if gain.mode == "prescribed":
        T = gain.T
        if t >= T:
            return est
        tau0, tau1, m = _tau_span(T, t, h, substeps, dtau_sub)

        def f(tau: float, y: list[float]) -> list[float]:
            scale = dt_dtau(tau, T)  # dt/dτ = T − t
            s = time_of(tau, T)
            return [scale * v for v in point(s, x_at(s), y).est_dot]

        return np.array(_rk4(f, tau0, tau1, y0, m))
    m = max(substeps, math.ceil(h / h_sub))
    return np.array(_rk4(lambda s, y: point(s, x_at(s), y).est_dot, t, t + h, y0, m))


def estimator_increment(
    law: AdaptiveLaw,
    t: float,
    h: float,
    x: list[float],
    est: list[float],
    *,
    substeps: int = 1,
    adapt_norm: float = 0.0,
    dtau_sub: float = 0.02,
    h_sub: float = H_SUB,
) -> list[float]:
    """[θ̂, δ̂, ρ̂] at t + h: the step-aware discretisation's estimator update over one step.

    The update laws [thetahat-dot], [deltahat-dot], [rhohat-dot] with their rates evaluated at
    the estimates ``est`` of the step's start (explicit in the estimates: over one step the
    estimates do not feed back into their own rates, so a step on a large state cannot make them
    excite themselves) and x held at ``x``, integrated over [t, t + h] by composite Simpson's rule
    on the sub-grid of :func:`estimator_step` (uniform in τ in the prescribed-time mode, up to
    T(1 − e^{−τ_cap}) for a step that reaches T). The increments of θ̂ and δ̂ are then divided by

        1 + ν h ‖Γ‖∞ W     and     1 + ν h γ_δ W,

    W = Σ_i w_iᵀw_i (:attr:`~ptac_cosim.core.law.PointOutput.wsum`) at the step's end: the
    normalised (projection-algorithm) form of the gradient update, whose step never exceeds
    1/ν in the regressor's own scale, however large the state. ν = 0 (``adapt_norm``) or W = 0
    (Theorem 2) is the plain quadrature; as h → 0 both tend to the paper's update laws.

    Parameters
    ----------
    law : AdaptiveLaw
    t, h : float
        The step's start and length (h ≥ 0).
    x : list of float
        The held state (the step's later sample).
    est : list of float
        [θ̂, δ̂, ρ̂] at t.
    substeps : int
        Least number of Simpson panels.
    adapt_norm : float
        ν ≥ 0.
    dtau_sub, h_sub : float
        Largest panel in τ (prescribed-time mode) or in t (other modes).

    Returns
    -------
    list of float
        The estimates at t + h (ρ̂ not yet projected: the caller's rule).
    """
    y0 = list(map(float, est))
    if not h > 0:
        return y0
    x = list(map(float, x))
    gain = law.params.gain
    prescribed = gain.mode == "prescribed"
    if prescribed:
        T = gain.T
        if t >= T:
            return y0
        tau0, tau1, m = _tau_span(T, t, h, substeps, dtau_sub)
        s0, s1 = tau0, tau1
    else:
        m = max(substeps, math.ceil(h / h_sub))
        s0, s1 = t, t + h
    ds = (s1 - s0) / m
    top = 2 * m
    nodes = [s0 + (j * 0.5) * ds for j in range(top)] + [s1]
    if prescribed:  # the nodes at τ: dt/dτ = T − t there
        scales, times = tau_nodes(nodes, T)
    else:
        scales = [1.0] * (top + 1)
        times = [float(s) for s in nodes]
    rates, wsum = law.rates_points(times, x, y0)
    weights = [(1.0 if j == 0 or j == top else (4.0 if j % 2 else 2.0)) * scale for j, scale in enumerate(scales)]
    d = _simpson(ds / 6.0, weights, rates, len(y0))
    wsum = float(wsum)
    if adapt_norm > 0 and wsum > 0:
        q = law.q
        p = law.params
        span = min(h, gain.T - t) if gain.mode == "prescribed" else h
        d[:q] = [v / (1.0 + adapt_norm * span * law.gamma_norm * wsum) for v in d[:q]]
        d[q] = d[q] / (1.0 + adapt_norm * span * p.gamma_delta * wsum)
    return [a + b for a, b in zip(y0, d, strict=True)]


def recommended_step(
    law: AdaptiveLaw,
    t: float,
    gain_value: float,
    *,
    rho_hat: float,
    dtau: float,
    h_max: float,
    gain_factor: float,
) -> float:
    """The communication step the controller recommends at t (its ``h_next`` output).

    The gain rule keeps the sampled loop's fastest mode resolved. With u held over a step,
    z_n moves by about −h·b·ρ̂·K·z_n ([new controller] u = ρ̂ ū, ū = −K z_n), so a step
    with h·|b|·|ρ̂|·K > 2 overshoots and, with the estimators adapting on the overshoot,
    diverges. b is known only through b_lower ≤ |b(t)| (Assumption 2), so the rule is

        h ≤ c / (b_lower·|ρ̂|·K),

    and c (``gain_factor``) must absorb the ratio |b|/b_lower.

    Parameters
    ----------
    gain_value : float
        The current total feedback gain K (ū = −K z_n).
    rho_hat : float
        The current estimate ρ̂ (u = ρ̂ ū).
    dtau : float
        Δτ of the τ-uniform rule h = (T − t)(1 − e^{−Δτ}) (prescribed-time mode only).
    h_max : float
        Upper bound, also the step recommended once the law is off.
    gain_factor : float
        c of the gain rule.
    """
    h = h_max
    g = law.params.gain
    if g.mode == "prescribed":
        if t >= g.T:
            return h_max
        h = min(h, tau_step(g.T, t, dtau))
    loop = gain_value * abs(rho_hat) * law.params.b_lower
    if loop > 0 and math.isfinite(loop):
        h = min(h, gain_factor / loop)
    return h


def fixed_step_guard_trips(
    t: float,
    T: float,
    h_last: float | None,
    h_prev: float | None,
    *,
    dtau_limit: float = GUARD_DTAU,
    rel_tol: float = 1e-9,
) -> bool:
    """Whether a fixed-step importer's next step would be too large for the sampled loop at t.

    The controller cannot see the importer's schedule, only the steps it is called with. When
    the last two were equal (``h_last`` = ``h_prev`` within ``rel_tol``), it takes the next one
    to be the same, and that step, measured in τ = ln T − ln(T − t), is

        Δτ_next = −ln(1 − h_last / (T − t))     (∞ once h_last ≥ T − t).

    The guard trips when Δτ_next > ``dtau_limit``, i.e. when h_last > (T − t)(1 − e^{−Δτ_limit}).
    The loop gain grows like k μ = k/(T − t), so a fixed step h has h·k μ → ∞ approaching T.
    τ-uniform, hinted or any other shrinking schedule never has two equal steps near T, so it
    never trips the guard.

    Parameters
    ----------
    t : float
        The time the next step starts at.
    T : float
        The prescribed time.
    h_last, h_prev : float or None
        The last two communication steps (None before there are two).
    dtau_limit : float
        Largest admitted Δτ of the next step (> 0).

    Returns
    -------
    bool
        True if the prescribed-time phase should end now (only for t < T).
    """
    if h_last is None or h_prev is None or not t < T or h_last <= 0:
        return False
    if abs(h_last - h_prev) > rel_tol * max(h_last, h_prev):
        return False
    return h_last > tau_step(T, t, dtau_limit)

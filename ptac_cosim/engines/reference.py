"""The monolithic closed-loop reference: plant + law + estimators with python-control.

The closed loop X = [x, θ̂, δ̂, ρ̂] is one python-control ``nlsys`` (:func:`closed_loop_system`:
states ``x1..xn`` and the estimates, outputs ``x1..xn``, ``u``, the diagnostics and ``mu``)
simulated by ``input_output_response`` (scipy's ``solve_ivp`` beneath it) at tight tolerances.
Its right-hand side is the plant and the law of the FMUs (:mod:`ptac_cosim.engines.reference_rhs`): the
generated law's C unit compiled with the plant's C (ctypes), or, without a C compiler and for
the normal-form and linear laws, the same functions in Python floats.

**Why τ.** Near the prescribed time, μ = 1/(T − t) grows without bound and the state decays
like a power of T − t. Integrated in t, an adaptive solver must resolve ever-shorter time
scales and an absolute tolerance swamps states that are meant to go to 1e-18. In the time
τ = ln T − ln(T − t) of the paper's temporal-scale transformation ([beta]) the same loop
has O(1) time scales, so the prescribed-time phase is integrated in τ up to
τ = −ln δ, i.e. t = T(1 − δ) (δ = 1e-9 by default): dX/dτ = (T − t) F(t, X), with μ taken
from the remaining time T − t = T e^{−τ} itself (from t, its rounding would be a staircase of
relative height 1e-7 near T(1 − 1e-9), which cost the benchmark 15× the evaluations).
The other modes (and the non-stop phase after T(1 − δ), where u = 0 and the estimators are
frozen) are integrated in t.

**Switching.** The plants' sgn(·) terms switch at known instants; the integration is split
there and each piece runs with the sign frozen (``branch``), so no step straddles a jump. A
plant from equations (:class:`~ptac_cosim.core.equations.EquationPlant`) switches where its
switching arguments change sign: each piece ends on the first such event (a terminal
``solve_ivp`` event), the sign flips and the next piece starts there (:func:`_event_phase`).

**A budget.** Every right-hand-side evaluation counts against ``max_evaluations`` (default
:data:`DEFAULT_MAX_EVALUATIONS`, or the scenario's ``[reference] max_evaluations``): a stiff
closed loop (a huge initial control, say) is refused with :class:`ReferenceBudgetError`, which
says how far it got and what to change, instead of running for an hour.

**A cache.** A finished reference is stored under the hash of everything that determines it
(:mod:`ptac_cosim.engines.reference_cache`); the same experiment with the same options reads it back.

The result is a structured numpy array with ``time`` first and the FMU variable names:
``x1..xn``, ``u``, ``theta_hat_1..q``, ``delta_hat``, ``rho_hat``, ``s`` (normal form) or
``z1..zn`` (strict feedback), ``mu``.
"""

from __future__ import annotations

import time as _time

import numpy as np

from ..config.experiment import COMPARISON_TIMES, Experiment
from ..config.scenario import Scenario
from ..config.settings import check_budget
from ..core.clock import end_time, tau_end, tau_grid, time_grid
from ..core.law import AdaptiveLaw
from ..results.trajectory import Trajectory
from .reference_rhs import LoopRHS, ReferenceBudgetError, make_rhs, rhs_kind

__all__ = [
    "simulate_reference",
    "result_dtype",
    "closed_loop_system",
    "reference_budget",
    "ReferenceBudgetError",
    "DEFAULT_MAX_EVALUATIONS",
]

#: The default budget of right-hand-side evaluations of one reference (the scenario's
#: ``[reference] max_evaluations`` replaces it). The shipped scenarios need 7,000-20,000; at
#: 2-10 µs an evaluation (compiled and Python right-hand sides) the budget is some seconds to
#: half a minute of work.
DEFAULT_MAX_EVALUATIONS = 1_000_000


def result_dtype(law: AdaptiveLaw, n: int) -> np.dtype:
    """The structured dtype of a result: ``time`` first, then the FMU variable names."""
    names = ["time", *(f"x{i + 1}" for i in range(n)), "u", *law.estimate_names, *law.diagnostic_names, "mu"]
    return np.dtype([(name, np.float64) for name in names])


def reference_budget(exp: Experiment) -> int:
    """The experiment's budget of right-hand-side evaluations: its ``[reference] max_evaluations``
    (validated with the experiment, :class:`~ptac_cosim.config.settings.ReferenceSettings`), or
    :data:`DEFAULT_MAX_EVALUATIONS`."""
    given = exp.reference_settings.max_evaluations
    return DEFAULT_MAX_EVALUATIONS if given is None else given


def closed_loop_system(rhs: LoopRHS, law: AdaptiveLaw, plant):
    """The closed loop as one python-control ``nlsys`` over a right-hand side.

    Parameters
    ----------
    rhs : LoopRHS
        :func:`~ptac_cosim.engines.reference_rhs.make_rhs`'s right-hand side.
    law, plant
        For the signal names.

    Returns
    -------
    control.NonlinearIOSystem
        No inputs; states ``x1..xn`` and the estimates; outputs ``x1..xn``, ``u``, the
        diagnostics and ``mu``; parameters ``clock`` (``"t"`` or ``"tau"``: the time variable
        s, dX/ds), ``on`` (the law on, else u = 0 and the estimators frozen) and ``branch``
        (the plant's sign(s) in force; None: from t).
    """
    import control as ct

    n = rhs.n
    xnames = list(plant.state_names)
    seen: list = [None]

    def sync(params) -> None:
        if params is not seen[0]:  # python-control passes one dict per simulation
            rhs.configure(params["clock"], params["on"], params["branch"])
            seen[0] = params

    def update(s, X, u, params):
        sync(params)
        return rhs(s, X)

    def output(s, X, u, params):
        sync(params)
        o = rhs.outputs(s, X)  # [u, mu, gain, diag...]
        return np.concatenate([X[:n], o[:1], o[3:], o[1:2]])

    return ct.nlsys(
        update,
        output,
        inputs=0,
        states=[*xnames, *law.estimate_names],
        outputs=[*xnames, "u", *law.diagnostic_names, "mu"],
        name="closed_loop",
        params={"clock": "t", "on": True, "branch": None},
    )


def _output_grid(dense: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """Sorted output times: every ``exact`` time as given, plus the ``dense`` ones that are not
    within 1e-12 (relative) of an exact one."""
    exact = np.unique(exact)
    near = np.abs(dense[:, None] - exact[None, :]) <= 1e-12 * np.maximum(1.0, np.abs(exact))[None, :]
    return np.unique(np.concatenate([dense[~near.any(axis=1)], exact]))


def _pieces(grid: np.ndarray, cuts: np.ndarray) -> list[np.ndarray]:
    """Split a sorted grid at the cut points; each piece starts and ends on a cut or grid end."""
    bounds = np.concatenate([[grid[0]], cuts[(cuts > grid[0]) & (cuts < grid[-1])], [grid[-1]]])
    out = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        inner = grid[(grid > a) & (grid < b)]
        out.append(np.concatenate([[a], inner, [b]]))
    return out


class _Rows:
    """The output rows of the phases: t, s (the integration variable), states and outputs."""

    def __init__(self) -> None:
        self.t, self.X, self.Y = [], [], []

    def add(self, t: np.ndarray, states: np.ndarray, outputs: np.ndarray, *, first: bool) -> None:
        keep = slice(0 if first else 1, len(t))  # a piece after the first repeats its start
        self.t.append(np.asarray(t)[keep])
        self.X.append(states[:, keep])
        self.Y.append(outputs[:, keep])

    @property
    def empty(self) -> bool:
        return not self.t


def simulate_reference(
    exp: Experiment | Scenario,
    *,
    law: AdaptiveLaw | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-14,
    atol_tau: float = 1e-30,
    method: str = "DOP853",
    stiff_method: str = "Radau",
    points_per_tau: int = 40,
    points_t: int = 2000,
    rhs: str = "auto",
    max_evaluations: int | None = None,
    cache: bool = True,
    progress: bool = False,
) -> Trajectory:
    """Simulate the scenario's closed loop monolithically (python-control on scipy).

    Parameters
    ----------
    exp : Experiment or Scenario
        What to simulate (its plant, law, x(0), T, δ and stop time); a resolved scenario is
        taken as :meth:`Experiment.from_scenario`.
    law : AdaptiveLaw, optional
        A law of one's own to integrate instead of the experiment's (synthesised or loaded from
        the cache); it runs on the Python right-hand side and is never cached.
    rtol, atol : float
        solve_ivp tolerances of the phases integrated in t (atol applies to every state, so
        states below it are not resolved there).
    atol_tau : float
        Absolute tolerance of the prescribed-time phase, integrated in τ: there the states
        decay like e^{−cτ} and only a vanishing atol keeps their relative accuracy down to
        T(1 − δ).
    method : str
        solve_ivp method for the τ phase and the open-loop (non-stop) phase.
    stiff_method : str
        solve_ivp method for the closed loop integrated in t (exponential, super-exponential
        and asymptotic modes): the feedback gain k μ(t) grows with t there, and once the
        states have decayed below ``atol`` an explicit method's step control no longer sees
        them and steps into its stability limit, so an implicit method is used.
    points_per_tau, points_t : int
        Output density: points per unit τ in the prescribed-time phase, plus a grid uniform
        in t over the whole run.
    rhs : {"auto", "c", "python"}
        The right-hand side (:mod:`ptac_cosim.engines.reference_rhs`): ``auto`` compiles the law's C
        unit where the form has one (strict feedback, Hua's) and a C compiler is there, else
        runs the Python one; ``c`` insists on the compiled one.
    max_evaluations : int, optional
        Budget of right-hand-side evaluations (default: :func:`reference_budget`).
    cache : bool
        Read the trajectory from the reference cache when it holds this experiment with these
        options, and store it there when computed (:mod:`ptac_cosim.engines.reference_cache`).
    progress : bool
        A progress bar on stderr for a reference that takes more than a second.

    Returns
    -------
    Trajectory
        ``engine = "reference"``; ``stats`` holds the solver statistics (method, rtol, atol,
        pieces, nfev, handover time), the right-hand side used (``rhs``) and where the
        trajectory came from (``cache``: ``"read"``, ``"stored"`` or ``"off"``, with
        ``cache_path``).

    Raises
    ------
    ReferenceBudgetError
        The integration needed more than ``max_evaluations`` evaluations (its message: the
        time reached and what to change).
    ParameterError
        A bad ``[reference]`` table or budget.
    """
    if not isinstance(exp, Experiment):  # a scenario already resolved
        exp = Experiment.from_scenario(exp)
    scn = exp.scenario
    budget = reference_budget(exp) if max_evaluations is None else check_budget("max_evaluations", max_evaluations)
    options = {
        "rtol": rtol,
        "atol": atol,
        "atol_tau": atol_tau,
        "method": method,
        "stiff_method": stiff_method,
        "points_per_tau": points_per_tau,
        "points_t": points_t,
    }
    use_cache = cache and law is None
    kind = "python" if law is not None else rhs_kind(scn, rhs)
    if use_cache:
        hit = _cached(exp, options, kind, budget)
        if hit is not None:
            return hit
    traj = _computed(exp, law, rhs, budget, options, progress=progress)
    traj.stats["cache"] = "off"
    if use_cache:
        from . import reference_cache

        traj.stats["cache"], traj.stats["cache_path"] = (
            "stored",
            str(reference_cache.store(exp, options, traj.stats["rhs"], traj)),
        )
    return traj


def _cached(exp: Experiment, options: dict, kind: str, budget: int) -> Trajectory | None:
    """The reference cache's trajectory of this experiment with these options (None: not there)."""
    from . import reference_cache

    start = _time.perf_counter()
    hit = reference_cache.load(exp, options, kind, budget)
    if hit is not None:
        hit.wall_time = _time.perf_counter() - start
    return hit


def _computed(
    exp: Experiment, law: AdaptiveLaw | None, rhs: str, budget: int, options: dict, *, progress: bool
) -> Trajectory:
    """The reference integrated on its right-hand side (a law of one's own: the Python one), with
    a progress bar when asked; ``stats`` say which right-hand side and budget."""
    scn = exp.scenario
    own_law = law is not None
    law = law or scn.build_law()
    bar = None
    if progress:
        from ..results.progress import ProgressBar

        bar = ProgressBar("reference", scn.stop_time, after=1.0)
    fn, note = make_rhs(scn, law, rhs="python" if own_law else rhs, max_evaluations=budget)
    if bar is not None:
        fn.monitor = lambda t, nfev: bar.update(t, f"t = {t:.6g}, {nfev:,} evaluations")
    try:
        traj = _integrate(exp, law, fn, **options)
    finally:
        if bar is not None:
            bar.update(fn.t_reached, f"t = {fn.t_reached:.6g}, {fn.nfev:,} evaluations")
            bar.close()
    traj.stats["rhs"] = fn.kind
    traj.stats["rhs_note"] = note
    traj.stats["max_evaluations"] = budget
    return traj


def _integrate(exp: Experiment, law: AdaptiveLaw, fn: LoopRHS, **opts) -> Trajectory:
    """The phases and their pieces, integrated with python-control on ``fn``."""
    import control as ct

    scn = exp.scenario
    plant, n, p = scn.plant, scn.plant.n, scn.params
    rtol, atol, atol_tau = opts["rtol"], opts["atol"], opts["atol_tau"]
    method, stiff_method = opts["method"], opts["stiff_method"]
    loop = closed_loop_system(fn, law, plant)
    start = _time.perf_counter()
    T = p.T
    X = np.concatenate([np.asarray(scn.x0, float), p.initial_estimates])
    phases, t_end = _phases(exp, opts["points_per_tau"], opts["points_t"])
    rows = _Rows()
    n_pieces = 0
    for clock_name, t_grid, on in phases:
        piece_method = stiff_method if (on and clock_name == "t") else method
        kwargs = {"rtol": rtol, "atol": atol_tau if clock_name == "tau" else atol}
        if getattr(plant, "switch_count", 0):  # a plant from equations: its switches are events
            X, pieces = _event_phase(
                loop, fn, plant, clock_name, t_grid, X, on, T=T, kwargs=kwargs, method=piece_method, rows=rows
            )
            n_pieces += pieces
            continue
        for k, piece in enumerate(_pieces(t_grid, plant.switching_times(t_grid[0], t_grid[-1]))):
            params = {"clock": clock_name, "branch": plant.branch(piece[0], piece[-1]), "on": on}
            s_piece = tau_grid(piece, T) if clock_name == "tau" else piece
            resp = ct.input_output_response(
                loop, T=s_piece, X0=X, params=params, solve_ivp_method=piece_method, solve_ivp_kwargs=kwargs
            )
            if not resp.success:
                raise RuntimeError(
                    f"reference integration failed in piece {k} of the {clock_name} phase: {resp.message}"
                )
            states = np.asarray(resp.states)
            X = states[:, -1].copy()
            rows.add(piece, states, np.asarray(resp.outputs), first=rows.empty)
            n_pieces += 1
    wall = _time.perf_counter() - start
    data = _tabulate(law, n, rows)
    methods = method if not any(on and c == "t" for c, _, on in phases) else stiff_method
    stats = {
        "method": methods,
        "rtol": rtol,
        "atol": atol,
        "atol_tau": atol_tau,
        "pieces": n_pieces,
        "nfev": fn.nfev,
        "handover_time": t_end,
    }
    return Trajectory(
        data=data,
        steps=max(len(data) - 1, 0),
        wall_time=wall,
        schedule=f"{methods} rtol={rtol:g} atol={atol:g}",
        marks={"end_of_prescribed_phase": t_end} if scn.is_prescribed else {},
        engine="reference",
        experiment=exp,
        stats=stats,
    )


def _phases(exp: Experiment, points_per_tau: int, points_t: int) -> tuple[list[tuple[str, np.ndarray, bool]], float]:
    """The phases (clock, output times in t, law on) and the prescribed phase's end T(1 − δ)
    (the stop time in the other modes): the output grid holds every comparison time, checkpoint
    and T exactly, ``points_t`` + 1 points uniform in t and ``points_per_tau`` per unit τ."""
    scn = exp.scenario
    T, stop = scn.params.T, scn.stop_time
    exact = [t for t in COMPARISON_TIMES if t <= stop] + [stop]
    if scn.is_prescribed:
        tau_last = tau_end(scn.delta)
        t_end = end_time(T, scn.delta)
        exact += [t for _, t in exp.checkpoints] + [T]  # the checkpoints end with T(1 − δ) = t_end
        tau_uniform = np.linspace(0, tau_last, int(points_per_tau * tau_last) + 1)
        dense = np.concatenate([np.linspace(0.0, stop, points_t + 1), time_grid(tau_uniform, T)])
    else:
        t_end = stop
        dense = np.linspace(0.0, stop, points_t + 1)
    grid = _output_grid(dense, np.array(exact))
    if scn.is_prescribed:
        return [("tau", grid[grid <= t_end], True), ("t", grid[grid >= t_end], False)], t_end
    return [("t", grid, True)], t_end


def _event_phase(loop, fn: LoopRHS, plant, clock_name, t_grid, X, on, *, T, kwargs, method, rows: _Rows):
    """One phase of a plant from equations: pieces with the signs frozen, each ended by the first
    sign change of a switching argument (a terminal solve_ivp event on s_k·g_k), located by a
    second integration from the last output point with the solver's own steps (it ends on the
    event); the sign flips there and the next piece starts. Appends the output rows; returns the
    state at the phase's end and the number of pieces."""
    import control as ct

    from ..core.equations import initial_signs

    n = plant.n

    def s_of(t):
        return tau_grid(t, T) if clock_name == "tau" else np.asarray(t, dtype=float)

    def control(s, X):  # the input, where a switching argument reads it
        return float(fn.outputs(s, X)[0]) if on and plant.switches_use_u else 0.0

    fn.configure(clock_name, on, None)
    t0 = float(t_grid[0])
    s0 = float(s_of(t0))
    signs = initial_signs(plant, t0, list(X[:n]), control(s0, X), float(t_grid[-1]))
    grid, first, pieces = t_grid, rows.empty, 0  # a phase after the first starts on its last row
    while True:
        params = {"clock": clock_name, "branch": tuple(signs), "on": on}
        fn.configure(clock_name, on, tuple(signs))

        def event(k, signs=tuple(signs)):
            def crossing(sv, Xv):  # fn is configured with these signs (params["branch"])
                return signs[k] * fn.switches(sv, Xv)[k]

            crossing.terminal, crossing.direction = True, -1
            return crossing

        events = [event(k) for k in range(plant.switch_count) if signs[k] != 0]
        piece_kwargs = {**kwargs, "events": events}
        s_grid = s_of(grid)
        resp = ct.input_output_response(
            loop, T=s_grid, X0=X, params=params, solve_ivp_method=method, solve_ivp_kwargs=piece_kwargs
        )
        pieces += 1
        states, m = np.asarray(resp.states), len(resp.time)
        rows.add(grid[:m], states, np.asarray(resp.outputs), first=first)
        first = False
        X = states[:, m - 1].copy()
        if m == len(grid):
            return X, pieces
        # the event lies in (grid[m - 1], grid[m]): integrate there with the solver's own steps
        resp = ct.input_output_response(
            loop,
            T=[s_grid[m - 1], s_grid[m]],
            X0=X,
            params=params,
            evaluation_times=None,
            solve_ivp_method=method,
            solve_ivp_kwargs=piece_kwargs,
        )
        states = np.asarray(resp.states)
        X = states[:, -1].copy()
        s_e = float(resp.time[-1])
        t_e = fn.time_of(s_e)
        if s_e >= s_grid[m]:  # no event after all (it sat on the grid point): go on from there
            grid, first = grid[m:], True
            continue
        fn.configure(clock_name, on, tuple(signs))
        g = fn.switches(s_e, X)
        k = min((j for j in range(len(signs)) if signs[j] != 0), key=lambda j: abs(g[j]))
        signs = [*signs[:k], -signs[k], *signs[k + 1 :]]
        grid = np.concatenate([[t_e], grid[m:]])
        first = False


def _tabulate(law: AdaptiveLaw, n: int, rows: _Rows) -> np.ndarray:
    """Fill the structured result from the rows' states and the closed loop's outputs
    (x, u, diagnostics, μ; zeros where the law is off)."""
    t = np.concatenate(rows.t)
    X = np.concatenate(rows.X, axis=1)
    Y = np.concatenate(rows.Y, axis=1)
    data = np.zeros(t.shape, dtype=result_dtype(law, n))
    data["time"] = t
    for i in range(n):
        data[f"x{i + 1}"] = X[i]
    for i, name in enumerate(law.estimate_names):
        data[name] = X[n + i]
    data["u"] = Y[n]
    for i, name in enumerate(law.diagnostic_names):
        data[name] = Y[n + 1 + i]
    data["mu"] = Y[-1]
    return data

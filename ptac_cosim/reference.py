"""The monolithic closed-loop reference: plant + law + estimators with python-control.

The plant (:mod:`ptac_cosim.core.plants`) and the controller with its estimators
(:mod:`ptac_cosim.core.law`) become two python-control ``nlsys`` systems, joined by
``interconnect`` on the signal names (``u``, ``x1..xn``), and simulated by
``input_output_response`` (scipy's ``solve_ivp`` beneath it) with tight tolerances.

**Why τ.** Near the prescribed time, μ = 1/(T − t) grows without bound and the state decays
like a power of T − t. Integrated in t, an adaptive solver must resolve ever-shorter time
scales and an absolute tolerance swamps states that are meant to go to 1e-18. In the time
τ = ln T − ln(T − t) of the paper's temporal-scale transformation ([beta]) the same loop
has O(1) time scales, so the prescribed-time phase is integrated in τ up to
τ = −ln δ, i.e. t = T(1 − δ) (δ = 1e-9 by default): python-control integrates the system
dX/dτ = (T − t) F(t, X), built from the very same plant and law functions. The other modes
(and the non-stop phase after T(1 − δ), where u = 0 and the estimators are frozen) are
integrated in t.

**Switching.** The plants' sgn(·) terms switch at known instants; the integration is split
there and each piece runs with the sign frozen (``branch``), so no step straddles a jump. A
plant from equations (:class:`~ptac_cosim.core.equations.EquationPlant`) switches where its
switching arguments change sign: each piece ends on the first such event (a terminal
``solve_ivp`` event), the sign flips and the next piece starts there (:func:`_event_phase`).

The result is a structured numpy array with ``time`` first and the FMU variable names:
``x1..xn``, ``u``, ``theta_hat_1..q``, ``delta_hat``, ``rho_hat``, ``s`` (normal form) or
``z1..zn`` (strict feedback), ``mu``.
"""

from __future__ import annotations

import time as _time

import numpy as np

from .core.clock import dt_dtau, end_time, tau_end, tau_grid, time_grid, time_of
from .core.law import AdaptiveLaw
from .experiments import COMPARISON_TIMES, Experiment
from .scenario import Scenario
from .trajectory import Trajectory

__all__ = ["simulate_reference", "result_dtype"]


def result_dtype(law: AdaptiveLaw, n: int) -> np.dtype:
    """The structured dtype of a result: ``time`` first, then the FMU variable names."""
    names = ["time", *(f"x{i + 1}" for i in range(n)), "u", *law.estimate_names, *law.diagnostic_names, "mu"]
    return np.dtype([(name, np.float64) for name in names])


class _Clock:
    """Maps the integration variable s to (t, dt/ds): s = t, or s = τ with t = T(1 − e^{−τ})."""

    def __init__(self, T: float) -> None:
        self.T = T

    def __call__(self, s: float, params: dict) -> tuple[float, float]:
        if params["clock"] == "tau":
            return time_of(s, self.T), dt_dtau(s, self.T)
        return s, 1.0


def _systems(scn, law: AdaptiveLaw, counter: list[int]):
    import control as ct

    plant, n = scn.plant, scn.plant.n
    clock = _Clock(scn.params.T)
    xnames = list(plant.state_names)
    enames = list(law.estimate_names)
    memo: dict = {}

    def law_eval(s, x, est, params):
        key = (s, params["clock"], x.tobytes(), est.tobytes())
        if memo.get("key") != key:
            t, _ = clock(s, params)
            memo["key"], memo["out"] = key, law.evaluate(t, x, est)
        return memo["out"]

    def plant_update(s, x, u, params):
        counter[0] += 1
        t, dt_ds = clock(s, params)
        return dt_ds * plant.dynamics(t, x, u[0], params["branch"])

    def ctrl_update(s, est, x, params):
        if not params["on"]:
            return np.zeros_like(est)
        _, dt_ds = clock(s, params)
        return dt_ds * law_eval(s, x, est, params).est_dot

    def ctrl_output(s, est, x, params):
        if not params["on"]:
            return np.zeros(1)
        return np.atleast_1d(law_eval(s, x, est, params).u)

    defaults = {"clock": "t", "branch": 1.0, "on": True}
    psys = ct.nlsys(
        plant_update,
        lambda s, x, u, p: x,
        inputs=["u"],
        outputs=xnames,
        states=xnames,
        name="plant",
        params=defaults,
    )
    csys = ct.nlsys(
        ctrl_update,
        ctrl_output,
        inputs=xnames,
        outputs=["u"],
        states=enames,
        name="controller",
        params=defaults,
    )
    loop = ct.interconnect([psys, csys], inplist=[], outlist=[*xnames, "u"], name="closed_loop", params=defaults)
    assert loop.nstates == n + law.q + 2
    return loop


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
) -> Trajectory:
    """Simulate the scenario's closed loop monolithically (python-control on scipy).

    Parameters
    ----------
    exp : Experiment or Scenario
        What to simulate (its plant, law, x(0), T, δ and stop time); a resolved scenario is
        taken as :meth:`Experiment.from_scenario`.
    law : AdaptiveLaw, optional
        The law to use (default: the experiment's, synthesised or loaded from the cache).
    rtol, atol : float
        solve_ivp tolerances of the phases integrated in t (atol applies to every state, so
        states below it are not resolved there).
    atol_tau : float
        Absolute tolerance of the prescribed-time phase, integrated in τ: there the states
        decay like e^{−cτ} and only a vanishing atol keeps their relative accuracy down to
        T(1 − δ) (its cost: about 1.5x the RHS evaluations of atol = 1e-14).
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

    Returns
    -------
    Trajectory
        ``engine = "reference"``; ``stats`` holds the solver statistics (method, rtol, atol,
        pieces, nfev, handover time).
    """
    import control as ct

    if not isinstance(exp, Experiment):  # a scenario already resolved
        exp = Experiment.from_scenario(exp)
    scn = exp.scenario

    law = law or scn.build_law()
    plant, n, p = scn.plant, scn.plant.n, scn.params
    counter = [0]
    loop = _systems(scn, law, counter)
    start = _time.perf_counter()
    T, stop = p.T, scn.stop_time
    X = np.concatenate([np.asarray(scn.x0, float), p.initial_estimates])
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
    # (clock, output times in t, law on)
    phases: list[tuple[str, np.ndarray, bool]] = []
    if scn.is_prescribed:
        phases.append(("tau", grid[grid <= t_end], True))
        phases.append(("t", grid[grid >= t_end], False))
    else:
        phases.append(("t", grid, True))
    rows_t, rows_x, rows_on = [], [], []
    n_pieces = 0
    for clock_name, t_grid, on in phases:
        if getattr(plant, "switch_count", 0):  # a plant from equations: its switches are events
            X, pieces = _event_phase(
                loop,
                law,
                plant,
                clock_name,
                t_grid,
                X,
                on,
                T=T,
                rtol=rtol,
                atol=atol_tau if clock_name == "tau" else atol,
                method=stiff_method if (on and clock_name == "t") else method,
                rows=(rows_t, rows_x, rows_on),
            )
            n_pieces += pieces
            continue
        for k, piece in enumerate(_pieces(t_grid, plant.switching_times(t_grid[0], t_grid[-1]))):
            params = {"clock": clock_name, "branch": plant.branch(piece[0], piece[-1]), "on": on}
            piece_method = stiff_method if (on and clock_name == "t") else method
            s_piece = tau_grid(piece, T) if clock_name == "tau" else piece
            resp = ct.input_output_response(
                loop,
                T=s_piece,
                X0=X,
                params=params,
                solve_ivp_method=piece_method,
                solve_ivp_kwargs={"rtol": rtol, "atol": atol_tau if clock_name == "tau" else atol},
            )
            if not resp.success:
                raise RuntimeError(
                    f"reference integration failed in piece {k} of the {clock_name} phase: {resp.message}"
                )
            states = np.asarray(resp.states)
            X = states[:, -1].copy()
            keep = slice(0 if not rows_t else 1, None)  # drop the duplicated piece start
            rows_t.append(piece[keep])
            rows_x.append(states[:, keep])
            rows_on.append(np.full(piece[keep].shape, on))
            n_pieces += 1
    t_all = np.concatenate(rows_t)
    X_all = np.concatenate(rows_x, axis=1)
    on_all = np.concatenate(rows_on)
    wall = _time.perf_counter() - start
    data = _tabulate(law, n, t_all, X_all, on_all)
    methods = method if not any(on and c == "t" for c, _, on in phases) else stiff_method
    stats = {
        "method": methods,
        "rtol": rtol,
        "atol": atol,
        "atol_tau": atol_tau,
        "pieces": n_pieces,
        "nfev": counter[0],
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


def _event_phase(loop, law, plant, clock_name, t_grid, X, on, *, T, rtol, atol, method, rows):
    """One phase of a plant from equations: pieces with the signs frozen, each ended by the first
    sign change of a switching argument (a terminal solve_ivp event on s_k·g_k), located by a
    second integration from the last output point with the solver's own steps (it ends on the
    event); the sign flips there and the next piece starts. Appends the output rows; returns the
    state at the phase's end and the number of pieces."""
    import control as ct

    from .core.equations import initial_signs

    n = plant.n
    rows_t, rows_x, rows_on = rows
    clock = _Clock(T)
    cparams = {"clock": clock_name}

    def control(t, X):  # the input, where a switching argument reads it
        return float(law.evaluate(t, X[:n], X[n:]).u) if on and plant.switches_use_u else 0.0

    t0 = float(t_grid[0])
    signs = initial_signs(plant, t0, list(X[:n]), control(t0, X), float(t_grid[-1]))
    grid, first, pieces = t_grid, not rows_t, 0  # a phase after the first starts on its last row
    while True:
        params = {"clock": clock_name, "branch": tuple(signs), "on": on}

        def event(k, signs=tuple(signs)):
            def crossing(sv, Xv):
                t, _ = clock(sv, cparams)
                return signs[k] * plant.switches_point(t, list(Xv[:n]), control(t, Xv), signs)[k]

            crossing.terminal, crossing.direction = True, -1
            return crossing

        events = [event(k) for k in range(plant.switch_count) if signs[k] != 0]
        kwargs = {"rtol": rtol, "atol": atol, "events": events}
        s_grid = tau_grid(grid, T) if clock_name == "tau" else grid
        resp = ct.input_output_response(
            loop, T=s_grid, X0=X, params=params, solve_ivp_method=method, solve_ivp_kwargs=kwargs
        )
        pieces += 1
        states, m = np.asarray(resp.states), len(resp.time)
        keep = slice(0 if first else 1, m)
        rows_t.append(grid[keep])
        rows_x.append(states[:, keep])
        rows_on.append(np.full(grid[keep].shape, on))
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
            solve_ivp_kwargs=kwargs,
        )
        states = np.asarray(resp.states)
        X = states[:, -1].copy()
        s_e = float(resp.time[-1])
        t_e = clock(s_e, cparams)[0]
        if s_e >= s_grid[m]:  # no event after all (it sat on the grid point): go on from there
            grid, first = grid[m:], True
            continue
        g = plant.switches_point(t_e, list(X[:n]), control(t_e, X), signs)
        k = min((j for j in range(len(signs)) if signs[j] != 0), key=lambda j: abs(g[j]))
        signs = [*signs[:k], -signs[k], *signs[k + 1 :]]
        grid = np.concatenate([[t_e], grid[m:]])
        first = False


def _tabulate(law: AdaptiveLaw, n: int, t: np.ndarray, X: np.ndarray, on: np.ndarray) -> np.ndarray:
    """Fill the structured result; diagnostics from the law where it is on, 0 elsewhere."""
    x, est = X[:n], X[n:]
    out = law.evaluate(np.where(on, t, 0.0), x, est)
    data = np.zeros(t.shape, dtype=result_dtype(law, n))
    data["time"] = t
    for i in range(n):
        data[f"x{i + 1}"] = x[i]
    for i, name in enumerate(law.estimate_names):
        data[name] = est[i]
    data["u"] = np.where(on, out.u, 0.0)
    for i, name in enumerate(law.diagnostic_names):
        data[name] = np.where(on, out.diag[i], 0.0)
    data["mu"] = np.where(on, out.mu, 0.0)
    return data

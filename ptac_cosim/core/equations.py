"""A plant from equations (its generated module) and its integration with switching events.

:class:`EquationPlant` wraps the module that :mod:`ptac_cosim.synthesis.plant_codegen` generates
from a scenario's ``[plant] equations``, with the parameter values: it offers what the package's
plant models offer (:class:`~ptac_cosim.core.plants.PlantModel`: ``n``, ``dynamics``,
``dynamics_point``, ``switching_times``, ``branch``) so the reference, the sampled-data
reference and the plant FMUs take it as they take the shipped plants.

**Switching.** The plant's ``sign(g_k)`` and ``abs(g_k)`` switch where a switching argument g_k
changes sign — at instants nobody knows in advance, since g_k may depend on x and u.
:func:`step_with_events` integrates the plant with the signs frozen (DOP853 at rtol 1e-12, as
:func:`~ptac_cosim.core.stepping.plant_step` integrates the shipped plants' pieces), checks the
sign of every g_k after each accepted integrator step, and where one changed locates the
crossing by bracketing (the Illinois variant of regula falsi on g_k along the frozen
solution, each trial point integrated from the bracket's left end) to a bracket of
4·eps·|t|; it restarts on the crossed side with that sign flipped. So no integrator step
straddles a switch. The integrator's steps are at most 1/:data:`CHECKS_PER_STEP` of the
communication step; a sign change that reverses within one of them is not seen (as with any
event location on step ends: take smaller communication steps where an argument oscillates
faster); a chattering argument — a sliding mode, a Zeno sequence — is refused after
:data:`MAX_EVENTS` events in one step.

This module is numpy-only at import (the plant FMUs bundle it); the integration imports scipy.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ParameterError

__all__ = ["EquationPlant", "step_with_events", "MAX_EVENTS", "CHECKS_PER_STEP", "initial_signs"]

#: Sign changes one integration (one communication step) may locate.
MAX_EVENTS = 10_000
#: Events in a row, each within 1e3 rounding units of t of the last, that make a sliding mode.
MAX_STUCK = 20
#: Fewest points of one communication step at which the switching arguments are checked: the
#: integrator's steps are at most h / CHECKS_PER_STEP (a frozen right-hand side may be so smooth —
#: ẋ = sign(sin(ω t)) is constant between switches — that DOP853 would cross several switches of
#: a time-dependent argument in one step and see none, or one, of them).
CHECKS_PER_STEP = 8
#: Largest number of trial points of one crossing's location.
_MAX_BISECT = 200


class EquationPlant:
    """A plant from equations: its generated module and parameter values.

    Parameters
    ----------
    module : module
        The generated plant module (``N``, ``NS``, ``PARAMETERS``, ``rhs``, ``rhs_point``,
        ``switches_point``, ``signs``, ``signs_point``).
    values : dict
        Parameter values by name (every parameter; each finite).
    x0 : sequence of float
        The default initial state.
    name : str
        The plant's name (messages, the FMU's model name).
    """

    b_lower = None
    b_sign = None

    def __init__(self, module, values: dict, x0=(), name: str = "plant") -> None:
        self.module = module
        self.name = name
        self.n = int(module.N)
        self.switch_count = int(module.NS)
        #: Whether a switching argument reads the input (else its events need no u).
        self.switches_use_u = bool(getattr(module, "SWITCHES_USE_U", True))
        names = tuple(module.PARAMETERS)
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ParameterError(unknown[0], values[unknown[0]], f"unknown plant parameter (known: {', '.join(names)})")
        missing = [k for k in names if k not in values]
        if missing:
            raise ParameterError(missing[0], None, "plant parameter without a value")
        data = {}
        for k in names:
            v = values[k]
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ParameterError(k, v, "must be finite")
            data[k] = float(v)
        self.data = data
        self.p = [data[k] for k in names]
        self.x0_default = tuple(float(v) for v in x0) if x0 else (0.0,) * self.n

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, EquationPlant):
            return NotImplemented
        same = (self.module.__name__, self.data, self.x0_default, self.name)
        return same == (other.module.__name__, other.data, other.x0_default, other.name)

    def __hash__(self) -> int:
        return hash((self.module.__name__, tuple(self.data.items()), self.x0_default, self.name))

    def __repr__(self) -> str:
        return f"EquationPlant({self.name!r}, {self.module.__name__}, {self.data!r})"

    def __reduce__(self):
        """Pickled with its generated module's source (a campaign's workers, local or remote, need
        neither the cache nor sympy to rebuild it)."""
        source = getattr(self, "_source", None) or getattr(self.module, "_PTAC_SOURCE", None)
        if source is None:
            with open(self.module.__file__, encoding="utf-8") as handle:
                source = handle.read()
        return (_restore, (self.module.__name__, source, self.data, self.x0_default, self.name))

    @property
    def state_names(self) -> tuple[str, ...]:
        """The controller-side names x1..xn (the states in the equations' order)."""
        return tuple(f"x{i + 1}" for i in range(self.n))

    def replace(self, values: dict) -> EquationPlant:
        """The same equations with other parameter values (validated)."""
        return EquationPlant(self.module, {**self.data, **values}, self.x0_default, self.name)

    # -------------------------------------------------------------- the PlantModel interface
    def switching_times(self, t0: float, t1: float) -> np.ndarray:
        """No instants are known in advance (the switches are events): empty."""
        return np.empty(0)

    def branch(self, t0: float, t1: float) -> None:
        """No branch is known in advance: the signs are taken at the point (None)."""
        return None

    def dynamics(self, t, x, u, branch=None) -> np.ndarray:
        """ẋ (vectorised over trailing axes); ``branch`` the frozen signs, None: those in force."""
        x = np.asarray(x, dtype=float)
        s = self.module.signs(t, x, u, self.p) if branch is None else branch
        return self.module.rhs(t, x, u, self.p, s)

    def dynamics_point(self, t: float, x, u: float, branch=None) -> list[float]:
        """ẋ at one point, in Python floats (``branch``: the frozen signs, None: those in force)."""
        s = self.module.signs_point(t, x, u, self.p) if branch is None else branch
        return self.module.rhs_point(t, x, u, self.p, s)

    def switches_point(self, t: float, x, u: float, signs) -> list[float]:
        """The switching arguments g_k at a point, the inner signs frozen at ``signs``."""
        return self.module.switches_point(t, x, u, self.p, signs)

    def signs_point(self, t: float, x, u: float) -> list[float]:
        """The signs sgn g_k in force at a point."""
        return self.module.signs_point(t, x, u, self.p)


def _restore(module_name: str, source: str, data: dict, x0, name: str) -> EquationPlant:
    """The plant :meth:`EquationPlant.__reduce__` pickled: its module imported from the source
    (or the one already imported under that name, when it is the same source)."""
    import sys
    import types

    module = sys.modules.get(module_name)
    if module is None or getattr(module, "_PTAC_SOURCE", None) not in (None, source):
        module = types.ModuleType(module_name)
        module.__file__ = f"<{module_name}>"
        exec(compile(source, module.__file__, "exec"), module.__dict__)  # noqa: S102 - generated by ptac-cosim
        module._PTAC_SOURCE = source
        sys.modules[module_name] = module
    plant = EquationPlant(module, data, x0, name)
    plant._source = source
    return plant


def initial_signs(plant, t: float, x, u: float, t_end: float) -> list[float]:
    """The signs to integrate from (t, x) with: sgn g_k, and where g_k = 0 the sign it takes
    just after t (g_k one Euler step of 1e-9·(t_end − t) ahead, the step's own dynamics with
    the signs found so far; 0 if it stays 0 there)."""
    s = [float(v) for v in plant.signs_point(t, x, u)]
    if all(v != 0.0 for v in s):
        return s
    eta = 1e-9 * max(t_end - t, 0.0) or 1e-300
    f = plant.dynamics_point(t, x, u, s)
    ahead = [a + eta * b for a, b in zip(x, f, strict=True)]
    g = plant.switches_point(t + eta, ahead, u, s)
    return [v if v != 0.0 else float((gv > 0) - (gv < 0)) for v, gv in zip(s, g, strict=True)]


def _norm(values) -> float:
    """‖v‖∞ of the finite entries (0 if none)."""
    finite = [abs(float(v)) for v in values if math.isfinite(v)]
    return max(finite, default=0.0)


def _crossed(plant, t: float, y, u: float, s: list[float]) -> list[int]:
    g = plant.switches_point(t, y, u, s)
    return [k for k, (gk, sk) in enumerate(zip(g, s, strict=True)) if sk * gk < 0 or (sk == 0 and gk != 0)]


def _integrate(plant, a: float, b: float, x, u: float, s, rtol: float, atol: float, solout=None, max_step=0.0):
    """DOP853 (scipy.integrate.ode) from (a, x) to b with the signs frozen: (t reached, y).

    The first trial step is the whole interval (DOP853 shrinks it as its error test asks): its own
    initial step guess, 1 % of ‖x‖/‖ẋ‖, falls below its step floor where a state near 0 moves fast
    (the last step before T, a held u driving a state through 0).

    An interval within 1e3 rounding units of t (too short for DOP853's step-size floor) takes
    one explicit Euler step: its error, O((b − a)²), is below the rounding of t itself."""
    from scipy.integrate import ode

    if b - a <= 1e3 * np.finfo(float).eps * max(abs(a), abs(b)):
        f = plant.dynamics_point(a, list(x), u, s)
        y = np.asarray(x, dtype=float) + (b - a) * np.asarray(f, dtype=float)
        if not np.all(np.isfinite(y)):
            raise RuntimeError(f"plant integration failed on [{a!r}, {b!r}] (the state became non-finite)")
        return b, y

    solver = ode(lambda tt, y: plant.dynamics_point(tt, y, u, s))
    first = min(b - a, max_step) if max_step > 0 else b - a
    solver.set_integrator("dop853", rtol=rtol, atol=atol, nsteps=1_000_000, first_step=first, max_step=max_step)
    if solout is not None:
        solver.set_solout(solout)
    solver.set_initial_value(np.asarray(x, dtype=float), a)
    y = solver.integrate(b)
    if not solver.successful() or not np.all(np.isfinite(y)):
        raise RuntimeError(f"plant integration failed on [{a!r}, {b!r}] (DOP853 status {solver.get_return_code()})")
    return float(solver.t), np.array(y, dtype=float)


def _locate(plant, k: int, left, right, u: float, s, rtol: float, atol: float):
    """The crossing of g_k in (tl, tr]: a bracket [tl, tr] with s_k·g_k(tl) ≥ 0 > s_k·g_k(tr)
    (or g_k ≠ 0 for s_k = 0) narrowed to 4·eps·|t| by Illinois regula falsi; returns the right
    end (the crossed side) and its state."""
    (tl, yl), (tr, yr) = left, right
    sk = s[k] if s[k] != 0 else 1.0

    def value(t, y):
        return sk * plant.switches_point(t, y, u, s)[k]

    gl, gr = value(tl, yl), value(tr, yr)
    if s[k] == 0:  # a sign leaving 0: any nonzero value is the other side
        gl, gr = 0.0, -abs(gr)
    side = 0
    for _ in range(_MAX_BISECT):
        width = tr - tl
        if width <= 4.0 * np.finfo(float).eps * max(abs(tl), abs(tr), 1e-300):
            break
        tm = float(tr - gr * width / (gr - gl)) if gl != gr else 0.5 * (tl + tr)
        if not (tl < tm < tr):
            tm = 0.5 * (tl + tr)
        _, ym = _integrate(plant, tl, tm, yl, u, s, rtol, atol)
        gm = value(tm, ym)
        if s[k] == 0:
            gm = -abs(gm) if gm != 0 else 0.0
        if gm < 0:
            tr, yr, gr = tm, ym, gm
            if side == -1:
                gl *= 0.5
            side = -1
        else:
            tl, yl, gl = tm, ym, gm
            if side == 1:
                gr *= 0.5
            side = 1
    return tr, yr


def step_with_events(plant, t: float, h: float, x, u: float, *, rtol: float = 1e-12) -> np.ndarray:
    """Integrate a plant from equations over [t, t + h] with u held; returns x(t + h).

    The signs of the switching arguments are frozen on each smooth piece and flipped at each
    located crossing (module docstring). atol = rtol·max(‖x‖∞, (t_end − a)·‖ẋ‖∞, 1e-300) at the
    start a of each piece: relative to the state's size, as
    :func:`~ptac_cosim.core.stepping.plant_step`, and to how far it moves in the step (a state
    near 0 that a held u drives through 0 — the last step before T — would otherwise give DOP853
    an initial step below its floor).

    Raises
    ------
    RuntimeError
        The integration failed, or more than :data:`MAX_EVENTS` sign changes in the step.
    """
    x = np.asarray(x, dtype=float)
    u = float(u)
    t_end = t + h
    if h <= 0:
        return x
    s = initial_signs(plant, t, list(x), u, t_end)
    a, events, stuck, last_event = t, 0, 0, -math.inf
    while a < t_end:
        atol = rtol * max(float(np.max(np.abs(x))), (t_end - a) * _norm(plant.dynamics_point(a, list(x), u, s)), 1e-300)
        if plant.switch_count == 0:
            _, x = _integrate(plant, a, t_end, x, u, s, rtol, atol)
            return x
        last = {"t": a, "y": x.copy(), "hit": None}

        def solout(tt, y, last=last, a=a, s=s):
            if tt <= a:
                return 0
            hit = _crossed(plant, tt, y, u, s)
            if hit:
                last["hit"] = (hit, tt, np.array(y, dtype=float))
                return -1
            last["t"], last["y"] = tt, np.array(y, dtype=float)
            return 0

        reached, y = _integrate(plant, a, t_end, x, u, s, rtol, atol, solout, h / CHECKS_PER_STEP)
        if last["hit"] is None:
            return y
        hit, tr, yr = last["hit"]
        crossings = [(*_locate(plant, k, (last["t"], last["y"]), (tr, yr), u, s, rtol, atol), k) for k in hit]
        t_cross = min(c[0] for c in crossings)
        first = [c for c in crossings if c[0] == t_cross]
        a, x = t_cross, first[0][1]
        s = list(s)
        for _, _, k in first:
            s[k] = -s[k] if s[k] != 0 else float(np.sign(plant.switches_point(a, list(x), u, s)[k]))
        events += 1
        stuck = stuck + 1 if a - last_event <= 1e3 * np.finfo(float).eps * max(abs(a), 1e-300) else 0
        last_event = a
        if stuck > MAX_STUCK:
            names = ", ".join(repr(plant.module.SWITCHES[k]) for k in hit)
            raise RuntimeError(
                f"plant integration at t = {a!r}: the switching arguments {names} "
                f"change sign again at once, {MAX_STUCK} times (a sliding mode: the plant has no solution with a "
                "sign frozen there)"
            )
        if events > MAX_EVENTS:
            raise RuntimeError(
                f"plant integration on [{t!r}, {t_end!r}]: more than {MAX_EVENTS} sign changes of its switching "
                f"arguments (a sliding mode or chattering; take smaller steps)"
            )
    return x

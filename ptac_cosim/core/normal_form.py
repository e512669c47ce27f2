"""Theorem 2: the robust adaptive law for normal-form systems ([u-normal], [update-normal]).

Plant class (φ_i = 0 for i < n): ẋ_i = x_{i+1} (i < n), ẋ_n = φ_n(x)ᵀθ(t) + b(t) u.

Filter variable (Lemma [lemma-s], eq. [s]): s_1 = x_1, s_i = k_{i−1} μ s_{i−1} + ṡ_{i−1}, the
derivative taken along ẋ_j = x_{j+1} (j < n). Hence s_n = Σ_j c_j(t) x_j with c_n = 1 and

    ṡ_n = b u + φ_nᵀθ + ψ₀,   ψ₀ = Σ_j ċ_j x_j + Σ_{j<n} c_j x_{j+1},   ψ = ψ₀ + φ_nᵀθ̂.

The coefficients c_j are polynomials in μ, μ̇, μ̈, ... built once from the recursion
(c^{(i+1)}_j = k_i μ c^{(i)}_j + ċ^{(i)}_j + c^{(i)}_{j−1}), so any gain function (any mode)
works and no symbolic algebra runs at evaluation time. For μ = 1/(T − t) and n = 2 this gives
s = k₁μx₁ + x₂ and ψ₀ = k₁μ²x₁ + k₁μx₂ (the paper's Σ l_i μ^{n−i+1} x_i). Control and estimators:

    ū = −( k μ + δ̂ φᵀφ / √(s²φᵀφ + ε²) + ψ² / √(s²ψ² + ε²) ) s,     u = ρ̂ ū
    θ̂̇ = Γ φ s,   δ̂̇ = γ_δ s² φᵀφ / √(s²φᵀφ + ε²),   ρ̂̇ = −γ_ρ sgn(b) s ū

This module is numpy-only: it is bundled into the controller FMU.
"""

from __future__ import annotations

import ast
import inspect
import math
import re
import textwrap
from collections.abc import Callable
from operator import mul
from types import ModuleType

import numpy as np

from .law import AdaptiveLaw
from .params import ControllerParams

__all__ = ["FilterCoefficients", "NormalFormLaw"]

Monomial = tuple[int, ...]  # exponents of (μ, μ̇, μ̈, ...)
Poly = dict[Monomial, float]


def _add(a: Poly, b: Poly) -> Poly:
    out = dict(a)
    for m, c in b.items():
        out[m] = out.get(m, 0.0) + c
    return {m: c for m, c in out.items() if c != 0.0}


def _scale_mu(p: Poly, k: float, width: int) -> Poly:
    """k μ · p."""
    return {(m[0] + 1, *m[1:width]): k * c for m, c in p.items()}


def _ddt(p: Poly, width: int) -> Poly:
    """d/dt p, using d/dt μ^(j) = μ^(j+1)."""
    out: Poly = {}
    for m, c in p.items():
        for j, e in enumerate(m):
            if e == 0:
                continue
            if j + 1 >= width:
                raise ValueError("monomial width too small for this filter order")
            new = list(m)
            new[j] -= 1
            new[j + 1] += 1
            key = tuple(new)
            out[key] = out.get(key, 0.0) + c * e
    return {m: c for m, c in out.items() if c != 0.0}


class FilterCoefficients:
    """The coefficients c_j(t) of s_n = Σ c_j x_j and their derivatives ċ_j (Lemma [lemma-s]).

    Parameters
    ----------
    k : sequence of float
        Filter gains k_1..k_{n−1} (length n − 1; empty for n = 1).
    """

    def __init__(self, k: np.ndarray | tuple[float, ...]) -> None:
        k = [float(v) for v in k]
        n = len(k) + 1
        self.n = n
        #: μ derivatives needed: c_j uses up to μ^(n−2), ċ_j up to μ^(n−1).
        self.order = max(n - 1, 0)
        width = n + 1
        zero: Monomial = (0,) * width
        coeffs: list[Poly] = [{zero: 1.0}] + [{} for _ in range(n - 1)]
        for i in range(1, n):  # build c^{(i+1)} from c^{(i)}
            new: list[Poly] = []
            for j in range(n):
                term = _add(_scale_mu(coeffs[j], k[i - 1], width), _ddt(coeffs[j], width))
                if j > 0:
                    term = _add(term, coeffs[j - 1])
                new.append(term)
            coeffs = new
        self.c = coeffs
        self.cdot = [_ddt(p, width) for p in coeffs]
        self._point = _compile_point(self.c, self.cdot)

    def __getstate__(self) -> dict:  # the compiled function does not pickle: compiled again on load
        return {k: v for k, v in self.__dict__.items() if k != "_point"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._point = _compile_point(self.c, self.cdot)

    @staticmethod
    def _eval(p: Poly, mu: np.ndarray) -> np.ndarray:
        out = np.zeros(mu.shape[1:])
        for m, c in p.items():
            term = c
            for j, e in enumerate(m):
                if e:
                    term = term * mu[j] ** e
            out = out + term
        return out

    @staticmethod
    def _eval_point(p: Poly, mu: list[float]) -> float:
        out = 0.0
        for m, c in p.items():
            term = c
            for j, e in enumerate(m):
                if e:
                    term *= mu[j] ** e
            out += term
        return out

    def evaluate_point(self, mu: list[float]) -> tuple[list[float], list[float]]:
        """:meth:`evaluate` at one time, in Python floats (``mu`` = [μ, μ̇, ...]).

        The polynomials compiled once into one function (:func:`_compile_point`): the same
        operations, in the same order, as :meth:`_eval_point` on each of them.
        """
        return self._point(mu)

    def evaluate(self, mu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """c_j and ċ_j at μ^(0..order), each of shape ``(n,) + mu.shape[1:]``."""
        mu = np.asarray(mu, dtype=float)
        c = np.stack([self._eval(p, mu) for p in self.c])
        cdot = np.stack([self._eval(p, mu) for p in self.cdot])
        return c, cdot


def _poly_source(p: Poly) -> str:
    """Python source of :meth:`FilterCoefficients._eval_point` of ``p`` on ``m0, m1, ...`` (= mu[j]).

    The same float operations in the same order: ``0.0 + term_1 + term_2 + ...`` with each
    term ``c * m_j ** e_j * ...`` over the nonzero exponents, left to right.
    """
    out = "0.0"
    for m, c in p.items():
        term = f"({float(c)!r})" + "".join(f" * m{j} ** {e}" for j, e in enumerate(m) if e)
        out = f"({out} + {term})"
    return out


def _sum_source(terms: list[str]) -> str:
    """Python source of ``sum()`` of the terms (a tuple of them), the same float on every Python version.

    One or two terms are written out, ``(0.0 + a + b)``: ``sum()`` starts from the int 0, so its
    first addition is 0.0 + a, and a second term is one float addition — which Python 3.12's
    compensated ``sum()`` also rounds to the float a + b (the compensation of one addition is
    its exact rounding error, and t + err rounds back to t). Longer sums stay ``sum()`` calls.
    """
    if 1 <= len(terms) <= 2:
        return "(0.0 + " + " + ".join(terms) + ")"
    return "sum((" + "".join(f"{t}, " for t in terms) + "))"


def _compile_point(c: list[Poly], cdot: list[Poly]) -> Callable[[list[float]], tuple]:
    """One function mu -> (c_j(mu), ċ_j(mu)) for all j, the polynomials written out (:func:`_poly_source`).

    Built once per law from the filter gains alone (numbers, no user text): the per-point
    evaluation then has no loops over dictionaries and tuples.
    """
    used = sorted({j for p in (*c, *cdot) for m in p for j, e in enumerate(m) if e})
    lines = ["def point(mu):"]
    lines += [f"    m{j} = mu[{j}]" for j in used]
    lines.append(f"    return [{', '.join(_poly_source(p) for p in c)}], [{', '.join(_poly_source(p) for p in cdot)}]")
    body = "\n".join(lines) + "\n"
    namespace: dict = {}
    exec(compile(body, "<ptac filter coefficients>", "exec"), namespace)  # noqa: S102 - numbers only
    return namespace["point"]


#: The names the written-out chain binds itself (a regressor body written into it must not read them).
_CHAIN_NAMES = frozenset({"h", "x", "theta_hat", "bu", "m", "ds", "half", "sixth", "j", "filt", "regressor", "sqrt"})


class NormalFormLaw(AdaptiveLaw):
    """The Theorem 2 controller and estimators for an n-th order normal-form plant.

    Parameters
    ----------
    regressor : callable
        φ_n: maps x of shape ``(n,) + S`` to an array of shape ``(q,) + S``.
    params : ControllerParams
        Design parameters; ``params.k`` = (k_1..k_{n−1}, k).
    n, q : int
        Order and regressor size.

    Notes
    -----
    Paper: Theorem 2, eqs. [u-normal], [update-normal], Lemma [lemma-s].
    """

    form = "normal"
    step_aware = True

    def __init__(
        self,
        regressor: Callable[[np.ndarray], np.ndarray],
        params: ControllerParams,
        *,
        n: int,
        q: int,
        regressor_point: Callable[[list[float]], list[float]] | None = None,
    ) -> None:
        super().__init__(params, n, q)
        self.regressor = regressor
        self.regressor_point = regressor_point
        self.filter = FilterCoefficients(self._k[:-1])
        self.mu_order = self.filter.order
        self._compile()

    _COMPILED = ("_point", "_drift", "chain_point", "_driven", "_driven_at", "_inline_globals", "_rates")

    def __getstate__(self) -> dict:  # the compiled float path does not pickle: compiled again on load
        return {k: v for k, v in self.__dict__.items() if k not in self._COMPILED}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._compile()

    def _compile(self) -> None:
        """The written-out float path (:meth:`_compile_point`), or none without ``regressor_point``."""
        self._driven_at = None  # (t, its filter coefficients c) of the last driven_point
        if self.regressor_point is None:
            self._point = self._drift = self.chain_point = self._driven = self._rates = None
        else:
            self._point, self._drift, self.chain_point, self._driven, self._rates = self._compile_point()

    @classmethod
    def from_module(cls, module: ModuleType, params: ControllerParams) -> NormalFormLaw:
        """Build from a generated regressor module (``FORM == "normal"``, ``regressors(x)``)."""
        if module.FORM != "normal":
            raise ValueError(f"law module {module.__name__} is {module.FORM!r}, not 'normal'")
        n = int(module.N)

        def phi_n(x: np.ndarray) -> np.ndarray:
            return np.asarray(module.regressors(x), dtype=float)[n - 1]

        point = getattr(module, "regressors_point", None)
        phi_n_point = None if point is None else (lambda x: point(x)[n - 1])
        law = cls(phi_n, params, n=n, q=int(module.Q), regressor_point=phi_n_point)
        if point is not None:  # the float path calls the module's function itself: point(x)[n - 1]
            law._rows_point = point
            law._compile()
        return law

    @property
    def diagnostic_names(self) -> tuple[str, ...]:
        return ("s",)

    def drift_point(self, x, theta_hat):  # noqa: D102 (see base class)
        if self.regressor_point is None:
            phi = np.asarray(self.regressor(np.asarray(x, dtype=float)), dtype=float).ravel()
            return [*x[1:], sum(map(mul, map(float, phi), theta_hat))]
        return self._drift(x, theta_hat)

    def rates_points(self, times, x, est):  # noqa: D102 (see base class)
        fast = self._rates
        p = self.params
        g = p.gain
        if fast is not None and all(map(float(g.horizon).__gt__, times)):  # every (float) t < horizon
            q = self.q
            try:
                mus = [g.mu_point(t, self.mu_order) for t in times]
                epss = [g.eps_point(t, self.mu_order) for t in times]
                # -γ_ρ sgn(b) s ū as evaluate_point's ((−γ_ρ)·sgn(b))·s·ū
                return fast(x, est[:q], est[q], mus, epss, -p.gamma_rho * p.b_sign), 0.0
            except (ArithmeticError, ValueError):  # a point that raises falls back there: so do these
                pass
        return super().rates_points(times, x, est)

    def driven_point(self, t, x, est):  # noqa: D102 (see base class)
        fast = self._driven
        if fast is not None:
            t = float(t)
            p = self.params
            if not t < p.gain.horizon:
                return 0.0
            try:
                cached = self._driven_at
                if cached is not None and cached[0] == t:
                    c = cached[1]
                else:
                    mu = p.gain.mu_point(t, self.mu_order)
                    eps = p.gain.eps_point(t, self.mu_order)[0]
                    # with eps^2 > 0 nothing in the point's float path after φ can raise, so the
                    # point evaluation gives this s (else it falls back: so does this)
                    c = self.filter.evaluate_point(mu)[0] if eps * eps > 0 else None
                    self._driven_at = (t, c)
                if c is not None:
                    return fast(x, c)
            except (ArithmeticError, ValueError):
                pass
        return super().driven_point(t, x, est)

    def _evaluate(self, x, theta_hat, delta_hat, mu, eps):  # noqa: D102 (see base class)
        n = self.n
        c, cdot = self.filter.evaluate(mu)
        s = np.sum(c * x, axis=0)
        psi0 = np.sum(cdot * x, axis=0) + np.sum(c[: n - 1] * x[1:], axis=0)
        phi = np.asarray(self.regressor(x), dtype=float)
        phi = np.broadcast_to(phi, (self.q,) + s.shape)
        ff = np.sum(phi * phi, axis=0)
        psi = psi0 + np.sum(phi * theta_hat, axis=0)
        e = eps[0]
        n_phi = np.sqrt(s * s * ff + e * e)
        gain = self._k[-1] * mu[0] + delta_hat * ff / n_phi + psi * psi / np.sqrt(s * s * psi * psi + e * e)
        ubar = -gain * s
        theta_dot = np.einsum("ab,b...->a...", self._gamma, phi) * s
        delta_dot = self.params.gamma_delta * s * s * ff / n_phi
        return ubar, gain, s[None], theta_dot, delta_dot

    def _evaluate_point(self, x, theta_hat, delta_hat, mu, eps):  # noqa: D102 (see base class)
        if self.regressor_point is None:
            return super()._evaluate_point(x, theta_hat, delta_hat, mu, eps)
        return self._point(x, theta_hat, delta_hat, mu, eps)

    def _compile_point(self) -> tuple[Callable, ...]:
        """:meth:`_evaluate_point`, :meth:`drift_point`, :attr:`chain_point`, :meth:`driven_point`'s
        s and :meth:`rates_points` for this n, q, k_n, Γ and γ_δ, written out once (Python floats).

        The operations of the loop form below, in its order: every sum is ``sum()`` of a tuple
        of the same products (the same builtin, the same result on every Python version; one or
        two terms written out as the same additions, :func:`_sum_source`), the
        constants are the parameters' exact reprs. Unpacking a wrong-length x, θ̂ or φ raises
        ValueError, as the loop form's ``zip(strict=True)`` does.

        The loop form::

            c, cdot = filter.evaluate_point(mu)
            s = sum(c_j x_j);  psi0 = sum(ċ_j x_j) + sum(c_j x_{j+1});  phi = [float(v) ...]
            ff = sum(phi_i phi_i);  psi = psi0 + sum(phi_i θ̂_i);  e2 = ε²;  ss = s s
            n_phi = sqrt(ss ff + e2)
            K = k_n μ + δ̂ ff / n_phi + psi psi / sqrt(ss psi psi + e2)
            θ̂̇ = [sum(Γ_ij phi_j) s];  δ̂̇ = γ_δ s s ff / n_phi;  ū = −K s
        """
        n, q = self.n, self.q

        add = _sum_source

        def names(prefix: str, size: int) -> str:
            return "".join(f"{prefix}{i}, " for i in range(size))

        k_n, gamma_delta = float(self._k_list[-1]), float(self.params.gamma_delta)
        s_sum = add([f"c{j} * x{j}" for j in range(n)])
        psi0_sum = f"{add([f'd{j} * x{j}' for j in range(n)])} + {add([f'c{j} * x{j + 1}' for j in range(n - 1)])}"
        gamma_sums = [add([f"({float(g)!r}) * p{i}" for i, g in enumerate(row)]) for row in self._gamma_list]
        theta_dot = ", ".join(f"{g} * s" for g in gamma_sums)
        ff_sum = add([f"p{i} * p{i}" for i in range(q)])
        theta_sum = add([f"p{i} * t{i}" for i in range(q)])
        theta_rates = "".join(f"g{a} * s, " for a in range(len(self._gamma_list)))
        lines = [
            "def point(x, theta_hat, delta_hat, mu, eps):",
            f"    ({names('c', n)}), ({names('d', n)}) = filt(mu)",
            f"    {names('x', n)}= x",
            f"    s = {s_sum}",
            f"    psi0 = {psi0_sum}",
            f"    {names('p', q)}= map(float, regressor(x))",
            f"    ff = {ff_sum}",
            f"    {names('t', q)}= theta_hat",
            f"    psi = psi0 + {theta_sum}",
            "    e2 = eps[0] * eps[0]",
            "    ss = s * s",
            "    n_phi = sqrt(ss * ff + e2)",
            f"    gain = ({k_n!r}) * mu[0] + delta_hat * ff / n_phi + psi * psi / sqrt(ss * psi * psi + e2)",
            f"    theta_dot = [{theta_dot}]",
            f"    delta_dot = ({gamma_delta!r}) * s * s * ff / n_phi",
            "    return -gain * s, gain, [s], theta_dot, delta_dot, psi, ff",
            "",
            "def drift(x, theta_hat):",  # [*x[1:], sum(phi_i θ̂_i)]
            f"    {names('x', n)}= x",
            f"    {names('p', q)}= map(float, regressor(x))",
            f"    {names('t', q)}= theta_hat",
            f"    return [{names('x', n)[4:]}{theta_sum}]",
            "",
            "def driven(x, c):",  # s = sum(c_j x_j), φ evaluated as the point does (it may raise there)
            f"    {names('c', n)}= c",
            f"    {names('x', n)}= x",
            f"    {names('p', q)}= map(float, regressor(x))",
            f"    return {s_sum}",
            "",
            "def rates(x, theta_hat, delta_hat, mus, epss, rho_c):",  # point's est_dot at each (mu, eps)
            f"    {names('x', n)}= x",
            f"    {names('p', q)}= map(float, regressor(x))",
            f"    ff = {ff_sum}",
            f"    {names('t', q)}= theta_hat",
            f"    pt = {theta_sum}",
            *(f"    g{a} = {g}" for a, g in enumerate(gamma_sums)),
            "    out = []",
            "    for mu, eps in zip(mus, epss):",
            f"        ({names('c', n)}), ({names('d', n)}) = filt(mu)",
            f"        s = {s_sum}",
            f"        psi0 = {psi0_sum}",
            "        psi = psi0 + pt",
            "        e2 = eps[0] * eps[0]",
            "        ss = s * s",
            "        n_phi = sqrt(ss * ff + e2)",
            f"        gain = ({k_n!r}) * mu[0] + delta_hat * ff / n_phi + psi * psi / sqrt(ss * psi * psi + e2)",
            f"        delta_dot = ({gamma_delta!r}) * s * s * ff / n_phi",
            f"        out.append([{theta_rates}delta_dot, rho_c * s * (-gain * s)])",
            "    return out",
            "",
            *self._chain_source(),
        ]
        rows = getattr(self, "_rows_point", None)  # from_module: φ_n(x) = rows(x)[n - 1], one call fewer
        if rows is not None:
            lines = [re.sub(r"regressor\((x|\[[^]]*\])\)", rf"regressor(\1)[{n - 1}]", line) for line in lines]
        namespace = {"filt": self.filter.evaluate_point, "regressor": rows or self.regressor_point, "sqrt": math.sqrt}
        namespace.update(getattr(self, "_inline_globals", {}))
        exec(compile("\n".join(lines) + "\n", "<ptac normal-form point>", "exec"), namespace)  # noqa: S102 - numbers only
        return namespace["point"], namespace["drift"], namespace["chain"], namespace["driven"], namespace["rates"]

    def _inline_regressor(self) -> tuple[list[str], list[str]] | None:
        """A generated module's ``regressors_point`` body as source lines from ``{y}0..``, and φ_n's entries.

        The module's function (``x1 = x[0]`` ..., its assignments, then ``return`` of the rows of
        atoms: names or float literals; :mod:`ptac_cosim.synthesis.codegen`) with ``x[i]`` read as
        the stage's ``{y}i`` and its names prefixed ``r_``; φ_n's entries are returned as
        expressions: the same operations on the same values, without the call and the rows'
        lists. An entry bound once to an x[i] is that ``{y}i`` as it is (a float: the chain's
        states are floats; the assignment is dropped where nothing else reads it), a literal is
        itself, any other a ``p{i}`` bound through ``float()``, as the call's caller does. None
        (the call stays) unless the function has exactly that form: one argument ``x``, plain
        assignments to names, constants only in the rows before the last, q atoms in the last,
        every other name its module's (and none the chain binds itself).
        """
        rows = getattr(self, "_rows_point", None)
        module = inspect.getmodule(rows) if rows is not None else None
        if module is None:
            return None
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(rows)))
        except (OSError, TypeError, SyntaxError):
            return None
        fn = tree.body[0] if len(tree.body) == 1 else None
        if not isinstance(fn, ast.FunctionDef) or [a.arg for a in fn.args.args] != ["x"] or fn.decorator_list:
            return None
        body = list(fn.body)
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
            body = body[1:]  # the docstring
        if not body or not isinstance(body[-1], ast.Return) or not isinstance(body[-1].value, ast.List):
            return None
        table = body[-1].value.elts
        if len(table) != self.n or not all(isinstance(r, ast.List) for r in table):
            return None
        if any(not isinstance(v, ast.Constant) for r in table[:-1] for v in r.elts):
            return None
        last = table[-1].elts
        if len(last) != self.q or not all(isinstance(v, ast.Name | ast.Constant) for v in last):
            return None
        assigns = body[:-1]
        if not all(
            isinstance(a, ast.Assign) and len(a.targets) == 1 and isinstance(a.targets[0], ast.Name) for a in assigns
        ):
            return None
        targets = [a.targets[0].id for a in assigns]
        own = set(targets)
        aliases = {  # names bound once, to an x[i]
            a.targets[0].id
            for a in assigns
            if isinstance(a.value, ast.Subscript)
            and isinstance(a.value.value, ast.Name)
            and a.value.value.id == "x"
            and targets.count(a.targets[0].id) == 1
        }
        n = self.n
        used: set[str] = set()
        for node in (node for a in assigns for node in ast.walk(a)):
            if isinstance(node, ast.NamedExpr | ast.Lambda | ast.comprehension):
                return None
            if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name) and node.value.id == "x":
                i = node.slice
                if not (isinstance(i, ast.Constant) and type(i.value) is int and 0 <= i.value < n):
                    return None
            elif isinstance(node, ast.Name) and node.id not in own and node.id != "x":
                used.add(node.id)
        if any(name in _CHAIN_NAMES or not hasattr(module, name) for name in used):
            return None

        class Rename(ast.NodeTransformer):
            def visit_Subscript(self, node):  # x[i] -> {y}i
                if isinstance(node.value, ast.Name) and node.value.id == "x":
                    return ast.Name(id=f"__y__{node.slice.value}", ctx=ast.Load())
                return self.generic_visit(node)

            def visit_Name(self, node):
                if node.id in own:
                    node.id = f"r_{node.id}"
                elif node.id == "x":  # x other than x[i]
                    raise ValueError("x")
                return node

        loads = {  # the names the assignments read
            node.id for a in assigns for node in ast.walk(a.value) if isinstance(node, ast.Name)
        }
        lines = []
        try:
            for a in assigns:
                if a.targets[0].id in aliases and a.targets[0].id not in loads:
                    continue  # an x[i] only returned: the entry reads the stage's state itself
                text = ast.unparse(Rename().visit(a))
                lines.append(text.replace("{", "{{").replace("}", "}}").replace("__y__", "{y}"))
        except ValueError:
            return None
        index = {a.targets[0].id: a.value.slice.value for a in assigns if a.targets[0].id in aliases}
        atoms = []
        for i, v in enumerate(last):
            if isinstance(v, ast.Constant):
                if type(v.value) is not float:
                    return None
                atoms.append(f"({v.value!r})")
            elif v.id in aliases:
                atoms.append(f"{{y}}{index[v.id]}")
            elif v.id in own:
                lines.append(f"p{i} = float(r_{v.id})")
                atoms.append(f"p{i}")
            else:
                return None
        self._inline_globals = {name: getattr(module, name) for name in used}
        return lines, atoms

    def _chain_source(self) -> list[str]:
        """Source lines of :attr:`chain_point`: :func:`~ptac_cosim.core.implicit.chain_state` on this law.

        ``chain(h, x, theta_hat, bu, m)`` is ``_rk4(f, 0.0, h, list(x), m)`` with f(y) =
        :meth:`drift_point`(y, θ̂) plus b·u in the last equation, the drift written into the
        stages: the same float operations in the same order (the stages' ``y + c·k`` elementwise,
        the drift's ``sum()`` of the same products, then ``+ bu``). Where the regressor is a
        generated module's ``regressors_point`` of the expected shape, its body is written into
        each stage too (:meth:`_inline_regressor`).
        """
        n, q = self.n, self.q

        def names(prefix: str, size: int) -> str:
            return "".join(f"{prefix}{i}, " for i in range(size))

        inline = self._inline_regressor()

        def phi(y: str) -> tuple[list[str], list[str]]:  # lines and φ_n's entries at the stage's state y0..
            if inline is None:
                return [f"        {names('p', q)}= map(float, regressor([{names(y, n)}]))"], [f"p{i}" for i in range(q)]
            lines, atoms = inline
            return ["        " + line.format(y=y) for line in lines], [a.format(y=y) for a in atoms]

        def stage(k: int, y: str) -> list[str]:  # k_k = f(state y_0..y_{n-1}) into k{k}_0..
            lines, atoms = phi(y)
            theta_sum = _sum_source([f"{a} * t{i}" for i, a in enumerate(atoms)])
            return [
                *lines,
                *(f"        k{k}_{i} = {y}{i + 1}" for i in range(n - 1)),
                f"        k{k}_{n - 1} = {theta_sum} + bu",
            ]

        def point(c: str, k: int) -> list[str]:  # z = y + c·k_k
            return [f"        z{i} = y{i} + {c} * k{k}_{i}" for i in range(n)]

        return [
            "def chain(h, x, theta_hat, bu, m):",
            "    ds = (h - 0.0) / m",
            "    half, sixth = 0.5 * ds, ds / 6.0",
            f"    {names('y', n)}= x",
            f"    {names('t', q)}= theta_hat",
            "    for j in range(m):",
            *stage(1, "y"),
            *point("half", 1),
            *stage(2, "z"),
            *point("half", 2),
            *stage(3, "z"),
            *point("ds", 3),
            *stage(4, "z"),
            f"        {names('y', n)}= "
            + "".join(f"y{i} + sixth * (k1_{i} + 2.0 * k2_{i} + 2.0 * k3_{i} + k4_{i}), " for i in range(n)),
            f"    return [{names('y', n)}]",
        ]

"""The static numerics of ptac_ctrl.c that read a controller, one by one, against their Python twins.

Two builds of ``ptac_ctrl.c`` with the shim ``tests/c/ctrl_shim.c`` and ``-DPTAC_EXPOSE_STATIC``
(the ``PTAC_STATIC`` helpers external, ptac_util.h): a strict-feedback law (``user-q2`` of
tests/test_native_ctrl.py, step-aware) and a normal-form one of order 4 (``user-normal-n4``, whose
filter polynomials merge terms). A controller is made by ``shim_init`` from the FMU parameters the
Python :class:`~ptac_cosim.core.sampled.SampledController` is built from (as
tests/test_native_ctrl.py does), the fields a helper reads are set through the shim's setup entry
points where the helper reads a history, and each helper is called through ctypes on a small grid
of points (edge values included) and compared with the twin the manifest names
(ptac_cosim/fmus/native/manifest.py): within 1e-12 relative (a vector's entries relative to its
largest magnitude), non-finite values exactly, the "raised" flag or the returned code against
whether the Python raises.
"""

from __future__ import annotations

import ctypes
import math
import re
import subprocess
from dataclasses import dataclass
from functools import partial
from typing import Any

import pytest
from test_c_statics import CC, CFLAGS, close, py_call
from test_native_ctrl import C_DIR, MODES, SHIM, Native, _signatures, fmu_params, python_controller, user_case

from ptac_cosim.core import implicit, normal_form, stepping
from ptac_cosim.core.sampled import SampledController
from ptac_cosim.synthesis import law_c_sources, load_law_module

pytestmark = pytest.mark.skipif(CC is None, reason="needs a C compiler (cc)")
D, INT, LL, P, VP = ctypes.c_double, ctypes.c_int, ctypes.c_longlong, ctypes.POINTER, ctypes.c_void_p
INF, NAN = math.inf, math.nan
#: PtacRhs: f(c, ctx, s, y, dy, raised)
RHS = ctypes.CFUNCTYPE(None, VP, VP, D, P(D), P(D), P(INT))
PY_OK, PY_POW_OVERFLOW, PY_CEIL_INF = 0, 1, 2


@dataclass
class Build:
    """One law's statics library, its dimensions and its mu order."""

    lib: ctypes.CDLL
    name: str
    n: int
    q: int
    mu_order: int


def _statics(lib: ctypes.CDLL, normal: bool) -> None:
    for name in ("mu_point", "eps_point"):
        getattr(lib, name).argtypes, getattr(lib, name).restype = [VP, D, INT, P(D), P(INT)], None
    lib.horizon.argtypes, lib.horizon.restype = [VP], D
    lib.rk4.argtypes, lib.rk4.restype = [RHS, VP, VP, D, D, P(D), INT, LL, P(INT)], None
    lib.substep_count.argtypes, lib.substep_count.restype = [INT, D], LL
    lib.estimator_step.argtypes = [VP, D, D, P(D), P(D), INT, D, D, P(D)]
    lib.estimator_increment.argtypes = [VP, D, D, P(D), P(D), INT, D]
    lib.estimator_step.restype = lib.estimator_increment.restype = INT
    lib.recommended_step.argtypes, lib.recommended_step.restype = [VP, D, D, D], D
    lib.project.argtypes, lib.project.restype = [VP, P(D)], None
    lib.x_at.argtypes, lib.x_at.restype = [VP, D, D, P(D), P(D)], None
    lib.predicted_step.argtypes, lib.predicted_step.restype = [VP, D, P(INT)], D
    lib.gain_measurement.argtypes, lib.gain_measurement.restype = [VP, P(D)], INT
    lib.gain_interval.argtypes, lib.gain_interval.restype = [VP, INT, D, P(D), P(D)], None
    lib.shim_set_history.argtypes = [VP, D, INT, D, INT, D, INT, INT, D]
    lib.shim_set_gain.argtypes = [VP, INT, P(D), INT, D, D, P(D), P(D)]
    if normal:
        for name in ("poly_add",):
            getattr(lib, name).argtypes = [VP, VP, VP]
        lib.poly_scale_mu.argtypes = [VP, VP, D]
        lib.poly_ddt.argtypes = [VP, VP]
        lib.poly_find.argtypes, lib.poly_find.restype = [VP, P(ctypes.c_ubyte)], INT
        lib.poly_accumulate.argtypes = [VP, P(ctypes.c_ubyte), D]
        lib.poly_drop_zeros.argtypes = [VP]
        lib.poly_eval.argtypes, lib.poly_eval.restype = [VP, P(D), P(INT)], D
        lib.filter_build.argtypes = [VP]
        lib.shim_filter.argtypes, lib.shim_filter.restype = [VP, INT, INT], VP


def _compile(name: str, out_dir) -> Build:
    spec = user_case(name).spec
    header, source = law_c_sources(spec)
    out = out_dir / f"{name}.so"
    sources = [C_DIR / "ptac_ctrl.c", C_DIR / "ptac_util.c", SHIM, source]
    cmd = [CC, *CFLAGS, f"-I{C_DIR}", f"-I{header.parent}", *map(str, sources), "-lm", "-o", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0 and not res.stderr, res.stderr
    lib = _signatures(ctypes.CDLL(str(out)))
    normal = spec.form == "normal"
    _statics(lib, normal)
    order = re.search(r"#define PTAC_MU_ORDER (\d+)", header.read_text())
    mu_order = spec.n - 1 if normal else int(order.group(1)) if order else 0
    return Build(lib, name, spec.n, spec.q, mu_order)


@pytest.fixture(scope="module")
def builds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Build]:
    out_dir = tmp_path_factory.mktemp("c_statics_ctrl")
    return {name: _compile(name, out_dir) for name in ("user-q2", "user-normal-n4")}


@pytest.fixture(params=["user-q2", "user-normal-n4"])
def build(request: pytest.FixtureRequest, builds: dict[str, Build]) -> Build:
    """Each law's build in turn."""
    return builds[request.param]


@pytest.fixture
def normal(builds: dict[str, Build]) -> Build:
    """The normal-form build (the filter polynomials are compiled for PTAC_FORM_NORMAL only)."""
    return builds["user-normal-n4"]


def pair(b: Build, mode: str | None = None, **changes: Any) -> tuple[SampledController, Native, dict[str, Any]]:
    """The Python controller and the C one (shim_init) of one case, from the same FMU parameters."""
    case = user_case(b.name, mode)
    fp = fmu_params(case.params, h_max=case.h_max, dtau=case.dtau, **changes)
    native = Native(b.lib, fp)
    assert native.error == "", native.error
    return python_controller(load_law_module(case.spec), fp), native, fp


def arr(values: list[float]) -> ctypes.Array:
    return (D * max(len(values), 1))(*values)


def close_vec(c: list[float], py: list[float], rel: float = 1e-12) -> bool:
    """Entry by entry within ``rel`` of the vector's largest finite magnitude; non-finite entries exactly."""
    scale = max([abs(v) for v in py if math.isfinite(v)] + [1e-300])
    return len(c) == len(py) and all(
        (math.isnan(a) and math.isnan(b)) if math.isnan(a) or math.isnan(b) else
        (a == b if math.isinf(a) or math.isinf(b) else abs(a - b) <= rel * max(abs(b), scale))
        for a, b in zip(c, py, strict=True)
    )  # fmt: skip


# ---------------------------------------------------------------------------------------------- gains
def test_mu_point_eps_point_horizon(build: Build) -> None:
    """mu_point/eps_point vs GainFunction.mu_point/eps_point in every mode (raising where Python does)."""
    raised_cases = 0
    for mode in MODES:
        py, nat, _fp = pair(build, mode if mode != "prescribed" else None)
        gain = py.law.params.gain
        assert gain.mode == mode
        assert close(build.lib.horizon(nat.mem), gain.horizon)
        for t in (-8000.0, -1.0, 0.0, 0.3, 0.999, 1.0, 5.0, 120.0, 800.0, 1e4):
            for order in range(build.mu_order + 1):
                for name in ("mu_point", "eps_point"):
                    out, raised = (D * (order + 1))(), INT(0)
                    getattr(build.lib, name)(nat.mem, t, order, out, ctypes.byref(raised))
                    value, py_raised = py_call(getattr(gain, name), t, order)
                    assert raised.value == py_raised, (mode, name, t, order)
                    raised_cases += py_raised
                    if not py_raised:
                        assert all(close(c, p) for c, p in zip(out, value, strict=True)), (mode, name, t, list(out))
    assert raised_cases > 0  # the grid reaches the raising points (1/(T - T), exp overflowing)


# ---------------------------------------------------------------------------------------------- normal_form
class _Poly:
    """ctypes view of a PtacPoly of the n = 4 build (PTAC_FC_TERMS 5, PTAC_FC_WIDTH 5)."""

    TERMS, WIDTH = 5, 5

    class S(ctypes.Structure):
        _fields_ = [("nterms", INT), ("coeff", D * 5), ("exps", (ctypes.c_ubyte * 5) * 5)]

    @classmethod
    def make(cls, p: dict[tuple[int, ...], float]) -> _Poly.S:
        s = cls.S()
        s.nterms = len(p)
        for i, (m, c) in enumerate(p.items()):
            s.coeff[i] = c
            for j, e in enumerate(m):
                s.exps[i][j] = e
        return s

    @staticmethod
    def read(s: _Poly.S) -> dict[tuple[int, ...], float]:
        return {tuple(s.exps[i]): s.coeff[i] for i in range(s.nterms)}


def same_poly(c: dict, py: dict) -> bool:
    """The same monomials in the same (dict) order, coefficients within 1e-12."""
    return list(c) == list(py) and all(close(c[m], py[m]) for m in py)


def test_poly_operations(normal: Build) -> None:
    """poly_scale_mu/poly_ddt/poly_add/poly_find/poly_accumulate/poly_drop_zeros vs normal_form's dict
    operations, on every polynomial of the n = 4 recursion (FilterCoefficients.__init__'s inputs)."""
    lib, width, ops = normal.lib, _Poly.WIDTH, 0
    k = [5.0, 4.0, 3.0]
    coeffs: list[dict] = [{(0,) * width: 1.0}] + [{} for _ in range(3)]
    for i in range(1, 4):
        new = []
        for j in range(4):
            out = _Poly.S()
            lib.poly_scale_mu(ctypes.byref(out), ctypes.byref(_Poly.make(coeffs[j])), k[i - 1])
            scaled = normal_form._scale_mu(coeffs[j], k[i - 1], width)
            assert same_poly(_Poly.read(out), scaled), (i, j)
            lib.poly_ddt(ctypes.byref(out), ctypes.byref(_Poly.make(coeffs[j])))
            ddt = normal_form._ddt(coeffs[j], width)
            assert same_poly(_Poly.read(out), ddt), (i, j)
            lib.poly_add(ctypes.byref(out), ctypes.byref(_Poly.make(scaled)), ctypes.byref(_Poly.make(ddt)))
            term = normal_form._add(scaled, ddt)
            assert same_poly(_Poly.read(out), term), (i, j)
            if j > 0:
                lib.poly_add(ctypes.byref(out), ctypes.byref(_Poly.make(term)), ctypes.byref(_Poly.make(coeffs[j - 1])))
                term = normal_form._add(term, coeffs[j - 1])
                assert same_poly(_Poly.read(out), term), (i, j)
            new.append(term)
            ops += 1
        coeffs = new
    # the parts of _add: out.get(m) (poly_find), out[m] = out.get(m, 0.0) + c (poly_accumulate, a new key
    # last), {m: c ... if c != 0.0} (poly_drop_zeros, the order kept)
    p = dict(coeffs[1])
    assert len(p) >= 2
    s = _Poly.make(p)
    first, absent = next(iter(p)), (0, 0, 0, 0, 4)
    assert absent not in p
    as_key = lambda m: (ctypes.c_ubyte * width)(*m)  # noqa: E731
    assert lib.poly_find(ctypes.byref(s), as_key(first)) == 0
    assert lib.poly_find(ctypes.byref(s), as_key(absent)) == -1
    lib.poly_accumulate(ctypes.byref(s), as_key(first), -p[first])
    lib.poly_accumulate(ctypes.byref(s), as_key(absent), 2.5)
    p[first] = p.get(first, 0.0) + -p[first]
    p[absent] = p.get(absent, 0.0) + 2.5
    assert same_poly(_Poly.read(s), p) and _Poly.read(s)[first] == 0.0
    lib.poly_drop_zeros(ctypes.byref(s))
    assert same_poly(_Poly.read(s), {m: c for m, c in p.items() if c != 0.0})
    assert ops == 12


def test_filter_build_and_poly_eval(normal: Build) -> None:
    """filter_build vs FilterCoefficients.__init__ (init's, and again after k changed), poly_eval vs
    FilterCoefficients._eval_point on mu grids, raising (float ** overflowing) where Python does."""
    lib = normal.lib
    py, nat, fp = pair(normal)
    for k in (fp["k"], [fp["k"][0], 0.25, *fp["k"][2:]]):
        if k is not fp["k"]:
            nat.corrupt(6, k[1])  # k[1] of the stored parameters
            lib.filter_build(nat.mem)
        fc = normal_form.FilterCoefficients(k[:-1])
        polys = [(j, dot, (fc.cdot if dot else fc.c)[j]) for dot in (0, 1) for j in range(normal.n)]
        for j, dot, p in polys:
            c = _Poly.read(_Poly.S.from_address(lib.shim_filter(nat.mem, j, dot)))
            assert same_poly(c, p), (k, j, dot)
    raised_cases = 0
    for mu in ([1.0, 0.0, 0.0, 0.0], [2.0, 4.0, 16.0, 96.0], [-0.5, 0.25, -3.0, 1e3], [1e80, 1e160, 1e240, 1e300]):
        for j, dot, p in polys:
            raised = INT(0)
            c = lib.poly_eval(ctypes.byref(_Poly.make(p)), arr(mu), ctypes.byref(raised))
            value, py_raised = py_call(normal_form.FilterCoefficients._eval_point, p, mu)
            assert raised.value == py_raised, (mu, j, dot)
            raised_cases += py_raised
            if not py_raised:
                assert close(c, value), (mu, j, dot, c, value)
    assert raised_cases > 0


# ---------------------------------------------------------------------------------------------- stepping
def test_rk4_and_substep_count(build: Build) -> None:
    """rk4 vs stepping._rk4 with one right-hand side on both sides (a ctypes callback into the Python f);
    substep_count vs max(substeps, math.ceil(v)) of stepping._tau_span / estimator_step."""
    lib = build.lib

    def f(s: float, y: list[float]) -> list[float]:
        return [math.sin(s) * y[-1] - y[0] * y[0], *(-0.5 * v + s for v in y[1:])]

    for dim in (1, 2, 3):
        for s0, s1, m in ((0.0, 1.0, 1), (0.25, 2.0, 3), (1.0, -0.5, 17)):
            y0 = [0.5 - 0.3 * i for i in range(dim)]
            flag = [0]

            @RHS
            def cb(_c, _ctx, s, y, dy, raised, flag=flag, dim=dim):
                for i, v in enumerate(f(s, [y[i] for i in range(dim)])):
                    dy[i] = v
                flag[0] += 1

            y, raised = arr(y0), INT(0)
            lib.rk4(cb, None, None, s0, s1, y, dim, m, ctypes.byref(raised))
            py = stepping._rk4(f, s0, s1, list(y0), m)
            assert raised.value == 0 and flag[0] == 4 * m
            assert close_vec(list(y)[:dim], py), (dim, s0, s1, m)

    @RHS
    def raising(_c, _ctx, s, y, dy, raised):
        dy[0] = 0.0
        raised[0] = 1

    y, raised = arr([1.0]), INT(0)
    lib.rk4(raising, None, None, 0.0, 1.0, y, 1, 2, ctypes.byref(raised))
    assert raised.value == 1  # a raising f is reported, as Python's f raising out of _rk4
    for substeps in (1, 4):
        for v in (-3.0, 0.0, 0.3, 1.0, 2.5, 4.0000001, 1e6, 8e18, INF):
            py, py_raised = py_call(lambda a, k: max(k, math.ceil(a)), v, substeps)
            c = lib.substep_count(substeps, v)
            assert (c == -1) == bool(py_raised) and (py_raised or c == py), (substeps, v, c, py)
    for T, t, h, substeps, dtau_sub in ((1.0, 0.0, 0.05, 1, 0.02), (1.0, 0.6, 0.5, 3, 0.02), (2.0, 1.9, 0.01, 1, 1e-3)):
        tau0, tau1, m = stepping._tau_span(T, t, h, substeps, dtau_sub)
        assert lib.substep_count(substeps, (tau1 - tau0) / dtau_sub) == m


STEP_GRID = [(0.0, 0.05), (0.3, 0.2), (0.9, 0.2), (0.999, 0.01), (1.0, 0.1), (0.5, 0.0), (2.0, 0.3), (0.4, INF)]


def _estimator_cases(build: Build):
    for mode in ("prescribed", "exponential"):
        py, nat, fp = pair(build, None if mode == "prescribed" else mode, discretisation="implicit", adapt_norm=0.5)
        x = [0.4 - 0.25 * i for i in range(build.n)]
        x_end = [v + 0.1 * (i + 1) for i, v in enumerate(x)]
        est = [0.1 * (a + 1) for a in range(build.q)] + [0.05, 1.2]
        for t, h in STEP_GRID:
            yield mode, py, nat, fp, t, h, x, x_end, est


def test_estimator_step(build: Build) -> None:
    """estimator_step vs stepping.estimator_step (x held and on a line to x_end; t and tau grids; a step
    reaching T, one from T, h = 0, h = inf raising OverflowError out of math.ceil)."""
    codes = set()
    for mode, py, nat, _fp, t, h, x, x_end, est in _estimator_cases(build):
        for end in (None, x_end):
            for substeps, dtau_sub, h_sub in ((1, 0.02, 1e-3), (5, 0.1, 0.05)):
                y = arr(est)
                code = build.lib.estimator_step(
                    nat.mem, t, h, arr(x), y, substeps, dtau_sub, h_sub, arr(end) if end else None
                )
                kw = {"substeps": substeps, "dtau_sub": dtau_sub, "h_sub": h_sub, "x_end": end}
                value, py_raised = py_call(partial(stepping.estimator_step, py.law, t, h, x, est, **kw))
                codes.add(code)
                assert (code != PY_OK) == bool(py_raised), (mode, t, h, end, code)
                if not py_raised:
                    assert close_vec(list(y), list(value)), (mode, t, h, end, list(y), value)
    assert PY_OK in codes and PY_CEIL_INF in codes


def test_estimator_increment(build: Build) -> None:
    """estimator_increment vs stepping.estimator_increment (Simpson on the sub-grid, the normalised
    division where wsum > 0), adapt_norm 0 and 0.5."""
    codes = set()
    for mode, py, nat, fp, t, h, x, _x_end, est in _estimator_cases(build):
        for substeps in (1, 3):
            for nu in (0.0, fp["adapt_norm"]):
                y = arr(est)
                code = build.lib.estimator_increment(nat.mem, t, h, arr(x), y, substeps, nu)
                value, py_raised = py_call(
                    partial(stepping.estimator_increment, py.law, t, h, x, est, substeps=substeps, adapt_norm=nu)
                )
                codes.add(code)
                assert (code != PY_OK) == bool(py_raised), (mode, t, h, code)
                if not py_raised:
                    assert close_vec(list(y), value), (mode, t, h, nu, list(y), value)
    assert PY_OK in codes and PY_CEIL_INF in codes


def test_recommended_step(build: Build) -> None:
    for mode in ("prescribed", "exponential", "asymptotic"):
        py, nat, fp = pair(build, None if mode == "prescribed" else mode)
        for t in (0.0, 0.5, 0.99, 1.0, 3.0):
            for gain in (0.0, 2.0, 1e3, INF, NAN):
                for rho in (1.0, -2.0, 0.0):
                    c = build.lib.recommended_step(nat.mem, t, gain, rho)
                    p = stepping.recommended_step(
                        py.law, t, gain, rho_hat=rho, dtau=fp["dtau"], h_max=fp["h_max"], gain_factor=fp["gain_factor"]
                    )
                    assert close(c, p), (mode, t, gain, rho, c, p)


# ---------------------------------------------------------------------------------------------- SampledController
def test_project_and_x_at(build: Build) -> None:
    """project vs SampledController._project (both signs of b), x_at vs SampledController._x_at."""
    for b_sign in (1, -1):
        py, nat, fp = pair(build, b_sign=b_sign, rho_hat0=b_sign * 1.0, rho_max=4.0)
        for rho in (-9.0, -1.0, 0.0, 0.5, 2.0, 9.0, INF, NAN):
            est = [0.1] * build.q + [0.2, rho]
            c = arr(est)
            build.lib.project(nat.mem, c)
            assert close_vec(list(c), py._project(list(est))), (b_sign, rho)
    py, nat, fp = pair(build)
    x_now, x_a = [0.3 * (i + 1) for i in range(build.n)], [-0.2 * i for i in range(build.n)]
    nat.lib.shim_set_gain(nat.mem, 0, None, 0, 0.0, 0.5, arr(x_now), arr([0.0] * (build.q + 2)))
    py.time, py.x = 0.5, list(x_now)
    for t, t_a in ((0.5, 0.2), (0.7, 0.2), (0.3, 0.2), (0.2, 0.2), (0.25, 0.0)):
        out = arr([0.0] * build.n)
        build.lib.x_at(nat.mem, t, t_a, arr(x_a), out)
        assert close_vec(list(out), py._x_at(t, t_a, list(x_a))), (t, t_a)


def test_predicted_step(build: Build) -> None:
    """predicted_step vs implicit.predicted_step over the branches of its history (known step,
    followed, no step yet, two equal steps, the tau-uniform extrapolation, the cap)."""
    raised_cases = branches = 0
    for mode in ("prescribed", "exponential"):
        py, nat, fp = pair(build, None if mode == "prescribed" else mode)
        gain = py.law.params.gain
        for t in (0.0, 0.4, 0.97, 1.0):
            for h_prev, h_last in ((None, None), (None, 0.01), (0.02, 0.02), (0.01, 0.03), (0.05, 0.6), (0.1, 0.0)):
                for followed, known in ((False, None), (True, None), (False, 0.004)):
                    for h_next in (0.005, 0.2):
                        build.lib.shim_set_history(
                            nat.mem, t, h_prev is not None, h_prev or 0.0, h_last is not None, h_last or 0.0,
                            int(followed), known is not None, known or 0.0,
                        )  # fmt: skip
                        raised = INT(0)
                        c = build.lib.predicted_step(nat.mem, h_next, ctypes.byref(raised))
                        p, py_raised = py_call(
                            partial(implicit.predicted_step, gain, t, (h_prev, h_last), h_next=h_next,
                                    followed=followed, known_step=known, dtau=fp["dtau"], h_max=fp["h_max"])
                        )  # fmt: skip
                        assert raised.value == py_raised, (mode, t, h_prev, h_last, followed, known)
                        raised_cases += py_raised
                        if not py_raised:
                            assert close(c, p), (mode, t, h_prev, h_last, followed, known, h_next, c, p)
                            branches += p not in (h_next, known, fp["h_max"])
    assert branches > 0


def test_gain_interval_and_measurement(build: Build) -> None:
    """gain_interval vs implicit.gain_interval (via SampledController.gain_interval), gain_measurement
    vs implicit.measure_gain (no prediction, one ending elsewhere, a dominated one, a measured r)."""
    py, nat, fp = pair(build, b_upper=2.0, discretisation="implicit")
    b_ratio = py.law.params.b_ratio
    assert b_ratio == 2.0
    zeros_x, est = [0.0] * build.n, [0.1] * build.q + [0.0, 1.0]
    raised_lo = 0
    for m_last in (None, 0.5, 1.0, 1.2, 1.9, 2.5):
        for m in (None, 0.95, 1.0, 1.21, 1.25, 2.05, 3.0):
            build.lib.shim_set_gain(nat.mem, 0, None, m_last is not None, m_last or 0.0, 0.0, arr(zeros_x), arr(est))
            lo, hi = D(), D()
            build.lib.gain_interval(nat.mem, m is not None, m or 0.0, ctypes.byref(lo), ctypes.byref(hi))
            p_lo, p_hi = implicit.gain_interval(b_ratio, m_last, m)
            assert close(lo.value, p_lo) and close(hi.value, p_hi), (m_last, m, lo.value, p_lo)
            raised_lo += p_lo > 1.0
    assert raised_lo > 0
    x = [0.3 - 0.1 * i for i in range(build.n)]
    found = 0
    for t in (0.2, 0.6):
        e = py.law.driven_point(t, x, est)
        w = 0.05 * e
        preds = [None, [t + 0.1, w, (e - w) / 1.3], [t, w, 1e-9 * w], [t, w, (e - w) / 1.3], [t, w, (e - w) / 0.8]]
        for pred in preds:
            build.lib.shim_set_gain(nat.mem, pred is not None, arr(pred or [0.0]), 0, 0.0, t, arr(x), arr(est))
            m = D()
            has = build.lib.gain_measurement(nat.mem, ctypes.byref(m))
            p = implicit.measure_gain(py.law, pred, t, x, est)
            assert bool(has) == (p is not None), (t, pred)
            if p is not None:
                assert close(m.value, p), (t, pred, m.value, p)
                found += 1
    assert found == 4

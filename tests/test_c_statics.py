"""The static numerics of ptac_ctrl.c and the helpers of ptac_util.c, one by one, against their Python twins.

One build of ``ptac_ctrl.c`` (the wing-rock scenario's strict-feedback law, step-aware: every
helper below is compiled) with ``-DPTAC_EXPOSE_STATIC``, which makes the ``PTAC_STATIC``
helpers external (ptac_util.h); ctypes calls them on a small grid of points, edge values
included, and each result is compared with the Python twin the manifest names
(ptac_cosim/fmus/native/manifest.py) within 1e-12 relative, the "raised" flag with whether
the Python raises.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess

import pytest

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.core import implicit, sampled, stepping
from ptac_cosim.fmus.native.builder import C_DIR
from ptac_cosim.synthesis import law_c_sources

CC = shutil.which("cc")
pytestmark = pytest.mark.skipif(CC is None, reason="needs a C compiler (cc)")
D, INT, P = ctypes.c_double, ctypes.c_int, ctypes.POINTER
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-pedantic", "-Werror", "-DPTAC_EXPOSE_STATIC"]
INF, NAN = math.inf, math.nan


@pytest.fixture(scope="module")
def lib(tmp_path_factory: pytest.TempPathFactory) -> ctypes.CDLL:
    header, source = law_c_sources(load_scenario("wing-rock").controller_spec())
    out = tmp_path_factory.mktemp("c_statics") / "statics.so"
    sources = [C_DIR / "ptac_ctrl.c", C_DIR / "ptac_util.c", source]
    cmd = [CC, *CFLAGS, f"-I{C_DIR}", f"-I{header.parent}", *map(str, sources), "-lm", "-o", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0 and not res.stderr, res.stderr
    lib = ctypes.CDLL(str(out))
    for name in ("py_min", "py_max"):
        getattr(lib, name).argtypes, getattr(lib, name).restype = [D, D], D
    lib.py_div.argtypes, lib.py_div.restype = [D, D, P(INT)], D
    lib.py_powi.argtypes, lib.py_powi.restype = [D, INT, P(INT)], D
    for name in ("py_exp", "py_log1p", "py_expm1", "py_sqrt"):
        getattr(lib, name).argtypes, getattr(lib, name).restype = [D, P(INT)], D
    lib.damping.argtypes, lib.damping.restype = [D, D, D, D, D, P(D), P(D), P(INT)], None
    lib.implicit_control.argtypes, lib.implicit_control.restype = [D] * 9 + [P(INT)], D
    lib.tau_schedule_limit.argtypes, lib.tau_schedule_limit.restype = [D], D
    lib.fixed_step_guard_trips.argtypes, lib.fixed_step_guard_trips.restype = [D, D, INT, D, INT, D, D], INT
    lib.ptac_repr.argtypes, lib.ptac_repr.restype = [D, ctypes.c_char_p], ctypes.c_char_p
    lib.ptac_fmt_g.argtypes, lib.ptac_fmt_g.restype = [D, INT, ctypes.c_char_p], ctypes.c_char_p
    return lib


def close(c: float, py: float, rel: float = 1e-12) -> bool:
    if math.isnan(py) or math.isnan(c):
        return math.isnan(py) and math.isnan(c)
    if math.isinf(py) or math.isinf(c):
        return c == py
    return abs(c - py) <= rel * max(abs(py), 1e-300)


def py_call(fn, *args):
    """(value, raised) of a Python float operation."""
    try:
        return fn(*args), 0
    except (ArithmeticError, ValueError):
        return None, 1


MATH = (("py_exp", math.exp), ("py_log1p", math.log1p), ("py_expm1", math.expm1), ("py_sqrt", math.sqrt))
VALUES = [0.0, -0.0, 1.5, -2.25, 1e-300, 1e300, 710.0, -1.0, INF, -INF, NAN]


def test_py_float_semantics(lib: ctypes.CDLL) -> None:
    """py_min/py_max as builtins.min/max (NaN order), py_div/py_powi/py_exp/... raising where CPython does."""
    for a in VALUES:
        for b in VALUES:
            for name, fn in (("py_min", min), ("py_max", max)):
                c, py = getattr(lib, name)(a, b), fn(a, b)
                assert close(c, py) and math.copysign(1, c) == math.copysign(1, py), (name, a, b, c, py)
            raised = INT(0)
            c = lib.py_div(a, b, ctypes.byref(raised))
            py, py_raised = py_call(lambda x, y: x / y, a, b)
            assert raised.value == py_raised, ("py_div", a, b)
            if not py_raised:
                assert close(c, py), ("py_div", a, b, c, py)
        for e in (0, 1, 2, 3, 7):
            raised = INT(0)
            c = lib.py_powi(a, e, ctypes.byref(raised))
            py, py_raised = py_call(lambda x, k: x ** float(k), a, e)
            assert raised.value == py_raised, ("py_powi", a, e)
            if not py_raised:
                assert close(c, py), ("py_powi", a, e, c, py)
        for name, fn in MATH:
            raised = INT(0)
            c = getattr(lib, name)(a, ctypes.byref(raised))
            py, py_raised = py_call(fn, a)
            assert raised.value == py_raised, (name, a)
            if not py_raised:
                assert close(c, py), (name, a, c, py)


GRID = [(e, psi, ff, dh, eps) for e in (-3.0, -0.1, 0.0, 0.02, 2.5) for psi in (0.0, 0.7) for ff in (0.0, 1.3)
        for dh in (0.0, 0.4) for eps in (1e-3, 0.5)]  # fmt: skip


def test_damping_and_implicit_control(lib: ctypes.CDLL) -> None:
    for e, psi, ff, dh, eps in GRID:
        d, dd, raised = D(), D(), INT(0)
        lib.damping(e, psi, ff, dh, eps, ctypes.byref(d), ctypes.byref(dd), ctypes.byref(raised))
        py_d, py_dd = implicit._damping(e, psi, ff, dh, eps)
        assert raised.value == 0
        assert close(d.value, py_d) and close(dd.value, py_dd), (e, psi, ff, dh, eps)
    for w in (-2.0, -1e-6, 0.0, 0.3, 5.0):
        for g in (0.05, 1.0):
            for rho, k_mu, reach in ((1.0, 2.0, 1.0), (3.5, 40.0, 0.5)):
                for _, psi, ff, dh, eps in GRID[:8]:
                    raised = INT(0)
                    c = lib.implicit_control(w, g, rho, k_mu, psi, ff, dh, eps, reach, ctypes.byref(raised))
                    u, _e = implicit.implicit_control(
                        w, g, rho_hat=rho, k_mu=k_mu, psi=psi, ff=ff, delta_hat=dh, eps=eps, reach=reach
                    )
                    assert raised.value == 0
                    assert close(c, u), (w, g, rho, k_mu, psi, ff, dh, eps, reach, c, u)


def test_tau_schedule_limit(lib: ctypes.CDLL) -> None:
    for dtau in (1e-6, 0.05, 0.3, 0.5, 0.69, math.log(2.0), 0.7, 2.0):
        assert close(lib.tau_schedule_limit(dtau), sampled._tau_schedule_limit(dtau)), dtau


def test_fixed_step_guard_trips(lib: ctypes.CDLL) -> None:
    T = 5.0
    cases = 0
    for t in (0.0, 4.0, 4.9, 4.999, 5.0):
        for h_last in (None, 0.001, 0.05, 0.5):
            for h_prev in (None, h_last, 0.02):
                for limit in (0.3, 2.0):
                    py = stepping.fixed_step_guard_trips(t, T, h_last, h_prev, dtau_limit=limit)
                    c = lib.fixed_step_guard_trips(
                        t, T, h_last is not None, h_last or 0.0, h_prev is not None, h_prev or 0.0, limit
                    )
                    assert bool(c) == py, (t, h_last, h_prev, limit)
                    cases += py
    assert cases > 0  # some points trip: the grid reaches both answers


def test_repr_and_format(lib: ctypes.CDLL) -> None:
    buf = ctypes.create_string_buffer(64)
    for v in (0.0, -0.0, 0.1, 1e-05, 100.0, 1e16, 1.2345678901234567e-300, 2.5, INF, -INF, NAN, 1 / 3):
        assert lib.ptac_repr(v, buf).decode() == repr(v), v
        for prec in (1, 3, 6, 17):
            assert lib.ptac_fmt_g(v, prec, buf).decode() == format(v, f".{prec}g"), (v, prec)

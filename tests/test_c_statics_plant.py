"""The static numerics of ptac_plant.c, one by one, against their Python twins.

One build of ``ptac_plant.c`` (with ``ptac_dop853.c`` and ``ptac_util.c``) with
``-DPTAC_EXPOSE_STATIC`` (ptac_util.h): ``dynamics`` against ``Benchmark.dynamics_point`` /
``WingRock.dynamics_point`` (the "bad" flag where Python's math.sin/cos raise), ``py_sin``/
``py_cos`` against math.sin/cos, and ``switch_range`` against ``plants._switches`` (the instants
built from its range), within 1e-12 relative (ptac_cosim/fmus/native/manifest.py names the twins).
"""

from __future__ import annotations

import ctypes
import math
import subprocess
from dataclasses import fields

import numpy as np
import pytest
from test_c_statics import CC, CFLAGS, close, py_call

from ptac_cosim.core import plants
from ptac_cosim.fmus.native.builder import C_DIR

pytestmark = pytest.mark.skipif(CC is None, reason="needs a C compiler (cc)")
D, INT, P = ctypes.c_double, ctypes.c_int, ctypes.POINTER
INF, NAN = math.inf, math.nan
KINDS = {"benchmark": 0, "wing-rock": 1}  # PTAC_PLANT_BENCHMARK, PTAC_PLANT_WING_ROCK


class PtacPlant(ctypes.Structure):
    _fields_ = [("kind", INT), ("data", D * 9)]  # PTAC_PLANT_MAX_DATA


@pytest.fixture(scope="module")
def lib(tmp_path_factory: pytest.TempPathFactory) -> ctypes.CDLL:
    out = tmp_path_factory.mktemp("c_statics_plant") / "plant.so"
    sources = [C_DIR / "ptac_plant.c", C_DIR / "ptac_dop853.c", C_DIR / "ptac_util.c"]
    cmd = [CC, *CFLAGS, f"-I{C_DIR}", *map(str, sources), "-lm", "-o", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0 and not res.stderr, res.stderr
    lib = ctypes.CDLL(str(out))
    lib.dynamics.argtypes, lib.dynamics.restype = [P(PtacPlant), D, P(D), D, D, P(D)], INT
    for name in ("py_sin", "py_cos"):
        getattr(lib, name).argtypes, getattr(lib, name).restype = [D, P(INT)], D
    lib.switch_range.argtypes, lib.switch_range.restype = [D, D, D, P(D), P(D), P(D)], INT
    lib.ptac_plant_defaults.argtypes = [P(PtacPlant), INT]
    return lib


def plant_of(lib: ctypes.CDLL, model: plants.PlantModel) -> PtacPlant:
    p = PtacPlant()
    lib.ptac_plant_defaults(ctypes.byref(p), KINDS[model.name])
    for i, value in enumerate(getattr(model, f.name) for f in fields(model)):
        p.data[i] = value
    return p


def test_py_sin_cos(lib: ctypes.CDLL) -> None:
    for a in (0.0, -0.0, 1.5, -2.25, 1e300, INF, -INF, NAN):
        for name, fn in (("py_sin", math.sin), ("py_cos", math.cos)):
            bad = INT(0)
            c = getattr(lib, name)(a, ctypes.byref(bad))
            py, raised = py_call(fn, a)
            assert bad.value == raised, (name, a)
            if not raised:
                assert close(c, py), (name, a, c, py)


def test_dynamics(lib: ctypes.CDLL) -> None:
    """dynamics vs the plants' dynamics_point (branch given, and None: the sign from sin(omega t))."""
    raised_cases = 0
    for model in (
        plants.get_plant("benchmark"),
        plants.get_plant("wing-rock"),
        plants.get_plant("wing-rock", {"b0": 3.0}),
    ):
        p = plant_of(lib, model)
        for t in (0.0, 0.37, 2.5, 1e3, INF):
            for x3 in ([0.3, -1.2, 0.8], [-2.0, 0.5, 1e-3], [0.0, 0.0, 0.0]):
                x = x3[: model.n]
                for u in (0.0, -1.5):
                    for branch in (None, 1.0, -1.0, 0.0):
                        dx = (D * model.n)()
                        bad = lib.dynamics(ctypes.byref(p), t, (D * 3)(*x), u, NAN if branch is None else branch, dx)
                        py, raised = py_call(model.dynamics_point, t, x, u, branch)
                        assert bad == raised, (model.name, t, x, u, branch)
                        raised_cases += raised
                        if not raised:
                            assert all(close(c, v) for c, v in zip(dx, py, strict=True)), (model.name, t, x, u, branch)
    assert raised_cases > 0


def test_switch_range(lib: ctypes.CDLL) -> None:
    """switch_range's (m0, m1, period) give plants._switches' instants (np.arange(m0, m1 + 1) * period, strictly
    inside); 0 exactly where _switches has nothing to range over (omega = 0 or t1 <= t0)."""
    for omega in (0.0, 3.0, -20.0, 0.5):
        for t0, t1 in ((0.0, 1.0), (0.2, 0.2), (1.0, 0.5), (-3.0, 4.0), (0.0, math.pi / 3.0), (100.0, 100.001)):
            m0, m1, period = D(), D(), D()
            status = lib.switch_range(omega, t0, t1, ctypes.byref(m0), ctypes.byref(m1), ctypes.byref(period))
            py = plants._switches(omega, t0, t1)
            if omega == 0 or t1 <= t0:
                assert status == 0 and py.size == 0, (omega, t0, t1)
                continue
            assert status == 1 and close(period.value, math.pi / abs(omega))
            ts = np.arange(m0.value, m1.value + 1.0) * period.value
            ts = ts[(ts > t0) & (ts < t1)]
            assert ts.size == py.size and all(close(a, b) for a, b in zip(ts, py, strict=True)), (omega, t0, t1)
    m0, m1, period = D(), D(), D()
    assert lib.switch_range(1.0, 0.0, 1e17, ctypes.byref(m0), ctypes.byref(m1), ctypes.byref(period)) == -1  # m > 2**53

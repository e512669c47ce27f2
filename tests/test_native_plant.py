"""The native plants (ptac_cosim/fmus/native/c/ptac_plant.c) against the Python they mirror.

ptac_plant.c + ptac_util.c + tests/c/plant_shim.c are compiled once per session into a shared
library and driven through ctypes:

* the data (names, defaults, the finiteness check and its message), the right-hand sides at
  random points and branches (bit-identical), the switching instants and branches;
* ``ptac_plant_step`` against :func:`ptac_cosim.core.stepping.plant_step` over random steps
  (both plants, non-default data, steps across many switches, tiny states) to 1e-12 relative,
  and the number of right-hand-side evaluations (the same decisions of DOP853);
* the budget of right-hand-side evaluations at its boundary, against the Python ``_Guarded``;
* the refusal messages against the pythonfmu plant FMUs' logs, character for character.

SciPy >= 1.17 runs its C translation of DOP853, whose rejected-step rule differs from
dop853.f's (see ptac_plant.c); the library is compiled for the SciPy installed, and the other
variant must *fail* the comparison (the test sees the integrator's decisions, not just its
order).
"""

from __future__ import annotations

import ctypes
import math
import random
import shutil
import subprocess
import warnings
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest
import scipy

from ptac_cosim.core.errors import ParameterError
from ptac_cosim.core.plants import Benchmark, PlantModel, WingRock
from ptac_cosim.core.stepping import plant_step

ROOT = Path(__file__).resolve().parents[1]
C_DIR = ROOT / "ptac_cosim" / "fmus" / "native" / "c"
SOURCES = [
    C_DIR / "ptac_plant.c", C_DIR / "ptac_dop853.c", C_DIR / "ptac_util.c", ROOT / "tests" / "c" / "plant_shim.c"
]
KIND = {Benchmark: 0, WingRock: 1}
MAX_EVALS = 200_000
MAX_SWITCHES = 10_000
NAN, INF = float("nan"), float("inf")
#: SciPy's DOP853 is its C translation from 1.17 on (dop853.f before).
SCIPY_C_DOP = tuple(int(v) for v in scipy.__version__.split(".")[:2]) >= (1, 17)
#: The largest relative differences seen (printed at the end of the module with -s).
LARGEST: dict[str, float] = {}

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")

D = ctypes.POINTER(ctypes.c_double)


# ---------------------------------------------------------------------------- the library
class NativePlant:
    """ctypes access to the shim's flat entry points."""

    def __init__(self, path: Path) -> None:
        lib = ctypes.CDLL(str(path))
        dbl, i, sz = ctypes.c_double, ctypes.c_int, ctypes.c_size_t
        lib.shim_sizeof_plant.restype = sz
        lib.shim_defaults.argtypes = [i, D]
        lib.shim_check.argtypes = [i, D, ctypes.c_char_p, sz]
        lib.shim_dynamics.argtypes = [i, D, dbl, D, dbl, dbl, D]
        lib.shim_switching_times.argtypes = [i, D, dbl, dbl, D, i]
        lib.shim_branch.argtypes = [i, D, dbl, dbl]
        lib.shim_branch.restype = dbl
        lib.shim_step.argtypes = [i, D, dbl, dbl, dbl, D, ctypes.c_char_p, sz]
        lib.shim_step_ex.argtypes = [i, D, dbl, dbl, dbl, D, ctypes.c_long, ctypes.POINTER(ctypes.c_long)]
        lib.shim_step_ex.argtypes += [ctypes.c_char_p, sz]
        for name in ("ptac_plant_n", "ptac_plant_ndata"):
            getattr(lib, name).argtypes = [i]
        lib.ptac_plant_data_name.argtypes = [i, i]
        lib.ptac_plant_data_name.restype = ctypes.c_char_p
        self.lib = lib

    @staticmethod
    def _data(plant: PlantModel):
        return (ctypes.c_double * 9)(*[float(getattr(plant, f.name)) for f in fields(plant)])

    def check(self, kind: int, values: list[float]) -> tuple[int, str]:
        msg = ctypes.create_string_buffer(1024)
        rc = self.lib.shim_check(kind, (ctypes.c_double * 9)(*values), msg, 1024)
        return rc, msg.value.decode()

    def dynamics(self, plant: PlantModel, t: float, x, u: float, branch: float | None) -> list[float]:
        dx = (ctypes.c_double * 3)()
        xs = (ctypes.c_double * 3)(*x)
        self.lib.shim_dynamics(KIND[type(plant)], self._data(plant), t, xs, u, NAN if branch is None else branch, dx)
        return list(dx)[: plant.n]

    def switching_times(self, plant: PlantModel, t0: float, t1: float, max_ts: int = 20_000) -> list[float] | int:
        ts = (ctypes.c_double * max_ts)()
        k = self.lib.shim_switching_times(KIND[type(plant)], self._data(plant), t0, t1, ts, max_ts)
        return k if k < 0 else list(ts[:k])

    def branch(self, plant: PlantModel, t0: float, t1: float) -> float:
        return self.lib.shim_branch(KIND[type(plant)], self._data(plant), t0, t1)

    def step(self, plant: PlantModel, t: float, h: float, x, u: float, budget: int = MAX_EVALS):
        """(status, x after, evaluations, message) of ptac_plant_step_ex."""
        xs = (ctypes.c_double * 3)(*x)
        evals = ctypes.c_long()
        msg = ctypes.create_string_buffer(1024)
        rc = self.lib.shim_step_ex(
            KIND[type(plant)], self._data(plant), t, h, u, xs, budget, ctypes.byref(evals), msg, 1024
        )
        return rc, list(xs)[: plant.n], evals.value, msg.value.decode()

    def step_plain(self, plant: PlantModel, t: float, h: float, x, u: float):
        """(status, x after, message) of ptac_plant_step (the MAX_EVALS budget)."""
        xs = (ctypes.c_double * 3)(*x)
        msg = ctypes.create_string_buffer(1024)
        rc = self.lib.shim_step(KIND[type(plant)], self._data(plant), t, h, u, xs, msg, 1024)
        return rc, list(xs)[: plant.n], msg.value.decode()


def compile_lib(out: Path, *defines: str) -> Path:
    cmd = [CC, "-std=c99", "-O2", "-fPIC", "-shared", f"-I{C_DIR}", *defines, *map(str, SOURCES), "-o", str(out), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out


@pytest.fixture(scope="module")
def libs(tmp_path_factory) -> dict[str, NativePlant]:
    """``native``: compiled for the installed SciPy; ``other``: the other DOP853 variant."""
    d = tmp_path_factory.mktemp("native_plant")
    scipy_c = compile_lib(d / "libplant_scipy_c.so")
    fortran = compile_lib(d / "libplant_fortran.so", "-DPTAC_DOP853_FORTRAN")
    native, other = (scipy_c, fortran) if SCIPY_C_DOP else (fortran, scipy_c)
    return {"native": NativePlant(native), "other": NativePlant(other)}


@pytest.fixture(scope="module")
def native(libs) -> NativePlant:
    return libs["native"]


def test_compiles_warning_free(tmp_path):
    cmd = [CC, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-O2", "-fPIC", "-shared", f"-I{C_DIR}", *map(str, SOURCES)]
    for extra in ([], ["-DPTAC_DOP853_FORTRAN"]):
        res = subprocess.run([*cmd, *extra, "-o", str(tmp_path / "lib.so"), "-lm"], capture_output=True, text=True)
        assert res.returncode == 0 and res.stderr == "", res.stderr


# ---------------------------------------------------------------------------- helpers
class Guarded:
    """The plant FMU's ``_Guarded`` (plants/ptac_plant.py) that also counts every call."""

    def __init__(self, model: PlantModel, budget: int = 10**9) -> None:
        self._model = model
        self.left = budget
        self.failure = ""
        self.calls = 0

    def __getattr__(self, name):
        return getattr(self._model, name)

    def dynamics_point(self, t, x, u, branch=None):
        self.calls += 1
        if self.left <= 0:
            return [math.nan] * len(x)
        self.left -= 1
        try:
            return self._model.dynamics_point(t, x, u, branch)
        except Exception as exc:  # noqa: BLE001 - as _Guarded
            self.failure = f"{type(exc).__name__}: {exc}"
            return [math.nan] * len(x)


def rel_diff(a, b) -> float:
    """max |a - b| / max(||b||_inf, 1e-300)."""
    b = np.asarray(b, dtype=float)
    return float(np.max(np.abs(np.asarray(a) - b)) / max(float(np.max(np.abs(b))), 1e-300))


def non_default(cls: type[PlantModel], rng: random.Random) -> PlantModel:
    """The plant with random data around the paper's (signs and scales varied)."""
    plant = cls()
    values = {}
    for f in fields(plant):
        sign = rng.choice([1, -1]) if f.name in ("omega", "w_sgn", "a_sgn") else 1
        values[f.name] = getattr(plant, f.name) * rng.uniform(0.3, 2.0) * sign
    return replace(plant, **values)


def random_case(rng: random.Random, k: int) -> tuple[PlantModel, float, float, list[float], float]:
    cls = (Benchmark, WingRock)[k % 2]
    plant = cls() if k % 4 < 2 else non_default(cls, rng)
    omega = abs(plant.switch_omega)
    kind = k % 7
    t = rng.uniform(0.0, 5.0)
    if kind == 0:  # start exactly on a switching instant
        t = rng.randint(1, 20) * math.pi / omega
    elif kind == 1:
        t = -t
    h = 10 ** rng.uniform(-5, 0.3)
    if kind == 2:  # across several switches
        h = rng.uniform(3, 12) * math.pi / omega
    scale = 1e-20 if kind == 3 else 1.0
    big = 3.0 if cls is Benchmark else 10.0
    x = [scale * rng.choice([1, -1]) * 10 ** rng.uniform(-3, math.log10(big)) for _ in range(plant.n)]
    if kind == 4:
        x[rng.randrange(plant.n)] = 0.0
    u = rng.uniform(-5, 5) * (scale if rng.random() < 0.8 else 1.0)  # unscaled: DOP853 fails (see below)
    if kind == 5:
        u = 0.0
    return plant, t, h, x, u


CASES = [random_case(random.Random(20261216 + k), k) for k in range(280)]


# ---------------------------------------------------------------------------- data
@pytest.mark.parametrize("cls", [Benchmark, WingRock])
def test_data_names_and_defaults(native, cls):
    kind = KIND[cls]
    names = [f.name for f in fields(cls)]
    assert native.lib.ptac_plant_n(kind) == cls.n
    assert native.lib.ptac_plant_ndata(kind) == len(names)
    assert [native.lib.ptac_plant_data_name(kind, i).decode() for i in range(len(names))] == names
    assert native.lib.ptac_plant_data_name(kind, len(names)) is None
    data = (ctypes.c_double * 9)()
    native.lib.shim_defaults(kind, data)
    assert list(data) == [float(getattr(cls(), n)) for n in names] + [0.0] * (9 - len(names))
    assert native.lib.shim_sizeof_plant() == 8 * 10  # int kind (padded) + 9 doubles: plain data


@pytest.mark.parametrize("cls", [Benchmark, WingRock])
@pytest.mark.parametrize("bad", [NAN, INF, -INF])
def test_check_messages_are_parameter_errors(native, cls, bad):
    names = [f.name for f in fields(cls)]
    defaults = [float(getattr(cls(), n)) for n in names]
    assert native.check(KIND[cls], defaults + [0.0] * (9 - len(names))) == (0, "")
    for i, name in enumerate(names):
        values = list(defaults)
        values[i] = bad
        if i + 1 < len(names):
            values[i + 1] = bad  # the first bad field is named, as __post_init__ does
        with pytest.raises(ParameterError) as info:
            cls(**dict(zip(names, values, strict=True)))
        assert native.check(KIND[cls], values + [0.0] * (9 - len(names))) == (-1, str(info.value))
        assert str(info.value) == f"{name} = {bad!r}: must be finite"


# ---------------------------------------------------------------------------- dynamics
@pytest.mark.parametrize("cls", [Benchmark, WingRock])
def test_dynamics_bit_identical(native, cls):
    rng = random.Random(7)
    for k in range(400):
        plant = cls() if k % 2 else non_default(cls, rng)
        t = rng.choice([0.0, rng.uniform(-20, 20), rng.randint(1, 9) * math.pi / plant.switch_omega])
        x = [rng.choice([1, -1]) * 10 ** rng.uniform(-25, 3) for _ in range(plant.n)]
        u = rng.uniform(-10, 10)
        for branch in (1.0, -1.0, 0.0, None):
            assert native.dynamics(plant, t, x, u, branch) == plant.dynamics_point(t, x, u, branch), (plant, t, x, u)


def test_dynamics_where_python_raises(native):
    """math.cos(inf) raises in Python (the FMU's _Guarded turns it into NaN); C gives NaN."""
    plant, x = Benchmark(), [1e307, 0.0, 0.0]  # w_cos * x1 overflows
    with pytest.raises(ValueError, match="math domain error"):
        plant.dynamics_point(1.0, x, 0.0, 1.0)
    assert math.isnan(native.dynamics(plant, 1.0, x, 0.0, 1.0)[0])


# ---------------------------------------------------------------------------- switching
@pytest.mark.parametrize("cls", [Benchmark, WingRock])
def test_switching_times_and_branch(native, cls):
    rng = random.Random(11)
    for k in range(300):
        plant = cls() if k % 3 else non_default(cls, rng)
        period = math.pi / abs(plant.switch_omega)
        t0 = rng.uniform(-10, 10)
        if k % 5 == 0:
            t0 = rng.randint(-30, 30) * period  # on an instant: not strictly inside
        t1 = t0 + rng.choice([rng.uniform(0, 0.5), rng.uniform(0, 30), 0.0, -1.0, rng.randint(1, 5) * period])
        expected = plant.switching_times(t0, t1).tolist()
        assert native.switching_times(plant, t0, t1) == expected, (plant, t0, t1)
        bounds = [t0, *expected, t1]
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            assert native.branch(plant, a, b) == plant.branch(a, b)
    plant = cls()
    assert native.switching_times(plant, 0.0, 100.0, max_ts=3) == -1  # more than max_ts
    assert native.switching_times(replace(plant, **{_omega_name(cls): 0.0}), 0.0, 100.0) == []


def _omega_name(cls: type[PlantModel]) -> str:
    return "w_sgn" if cls is Benchmark else "omega"


# ---------------------------------------------------------------------------- plant_step
def test_plant_step_matches_python(libs):
    """ptac_plant_step = stepping.plant_step (DOP853 at rtol 1e-12) to 1e-12 relative, with the
    same number of right-hand-side evaluations (SciPy >= 1.17 sometimes evaluates f(x, y) once
    more at the start of a step: its dp86co reads an uninitialised irtrn; the C never does)."""
    native, other = libs["native"], libs["other"]
    worst = worst_other = 0.0
    same_evals = more_in_python = failed = 0
    for plant, t, h, x, u in CASES:
        counted = Guarded(plant)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # "dop853: step size becomes too small"
                expected = plant_step(counted, t, h, np.array(x), u)
        except RuntimeError as exc:  # the C fails the same way, on the same piece
            rc, got, evals, msg = native.step(plant, t, h, x, u, budget=10**9)
            assert (rc, got) == (-1, x) and msg == f"{exc} over [{t!r}, {t!r} + {h!r}]"
            assert evals == counted.calls
            failed += 1
            continue
        rc, got, evals, msg = native.step(plant, t, h, x, u, budget=10**9)
        assert rc == 0 and msg == "", (plant, t, h, x, u, msg)
        d = rel_diff(got, expected)
        assert d <= 1e-12, (plant, t, h, x, u, got, expected.tolist())
        worst = max(worst, d)
        assert evals <= counted.calls, (plant, t, h, x, u)
        same_evals += evals == counted.calls
        more_in_python += evals < counted.calls
        rc, got_other, _, _ = other.step(plant, t, h, x, u, budget=10**9)
        worst_other = max(worst_other, rel_diff(got_other, expected) if rc == 0 else INF)
    LARGEST["plant_step"] = worst
    LARGEST["plant_step, the other DOP853 variant"] = worst_other
    assert failed <= 0.1 * len(CASES), failed  # the failures are compared, but most steps succeed
    assert same_evals >= 0.95 * (len(CASES) - failed), (same_evals, more_in_python)
    # the other rule for rejected steps is seen: the comparison checks DOP853's decisions
    assert worst_other > 1e-12


def test_cases_cover_what_they_claim():
    kinds = {"switches>=3": 0, "tiny": 0, "non-default": 0, "on-switch": 0}
    for plant, t, h, x, _u in CASES:
        kinds["switches>=3"] += len(plant.switching_times(t, t + h)) >= 3
        kinds["tiny"] += max(map(abs, x)) < 1e-15
        kinds["non-default"] += plant != type(plant)()
        kinds["on-switch"] += abs(t * plant.switch_omega / math.pi - round(t * plant.switch_omega / math.pi)) < 1e-9
    assert all(v >= 20 for v in kinds.values()), kinds


def test_plant_step_tiny_states_scale(native):
    """The absolute tolerance is relative to the state: a state of 2**-66 (1.4e-20) times x
    (u = 0, dynamics linear in x) takes exactly the steps of x, to the bit scaled, and matches
    the Python."""
    s = 2.0**-66
    for plant in (WingRock(), Benchmark(w_cos=0.0, a_sin=0.0)):
        x = [0.2, -0.1, 0.05][: plant.n]
        rc1, big, evals1, _ = native.step(plant, 0.3, 0.5, x, 0.0)
        rc2, tiny, evals2, _ = native.step(plant, 0.3, 0.5, [s * v for v in x], 0.0)
        assert rc1 == rc2 == 0 and evals1 == evals2
        assert [s * v for v in big] == tiny
        expected = plant_step(plant, 0.3, 0.5, np.array([s * v for v in x]), 0.0)
        assert rel_diff(tiny, expected) <= 1e-12


def test_plant_step_zero_and_empty(native):
    for plant in (Benchmark(), WingRock()):
        x = [0.1, -0.2, 0.3][: plant.n]
        assert native.step(plant, 1.0, 0.0, x, 1.0)[:2] == (0, x)  # h = 0: unchanged
        rc, got, _, _ = native.step(plant, 1.0, 0.01, [0.0] * plant.n, 0.0)
        assert rc == 0 and got == plant_step(plant, 1.0, 0.01, np.zeros(plant.n), 0.0).tolist() == [0.0] * plant.n


def test_plant_step_has_no_memory(native):
    """No state between calls (many instances in one process): a step's result does not depend
    on the steps before it, of this plant or another."""
    a, b = (WingRock(), 0.2, 0.05, [0.1, 0.3], 1.5), (Benchmark(b0=2.0), 1.1, 0.4, [0.2, 0.0, -0.2], -2.0)
    first = native.step(*a)
    native.step(*b)
    native.step(*CASES[3])
    assert native.step(*a) == first


# ---------------------------------------------------------------------------- the budget
def python_budgeted(plant: PlantModel, t: float, h: float, x, u: float, budget: int, calls: int):
    """plant_step through a Guarded(budget) that evaluates exactly ``calls`` times (retried: SciPy
    >= 1.17 may evaluate once more, see test_plant_step_matches_python): (x or None, left)."""
    for _ in range(5):
        guarded = Guarded(plant, budget)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                y = plant_step(guarded, t, h, np.array(x), u).tolist()
        except RuntimeError:
            y = None
        if guarded.calls == calls:
            return y, guarded.left
    raise AssertionError(f"the Python never evaluated {calls} times")


def test_budget_boundary_matches_guarded(native):
    """Around the evaluations a step takes (n), the C step and plant_step through _Guarded agree:
    a budget of n or n - 1 succeeds (the last evaluation, f at the end, is not used), n - 2 and
    fewer are refused with the budget message, x unchanged."""
    seen = set()
    for plant, t, h, x, u in CASES[:60:3]:
        rc, full, n, _ = native.step(plant, t, h, x, u, budget=10**9)
        if rc:
            continue
        for budget in (n, n - 1, n - 2, n - 12, n // 2, 1):
            rc, after, calls, msg = native.step(plant, t, h, x, u, budget=budget)
            y, left = python_budgeted(plant, t, h, x, u, budget, calls)
            if y is not None:  # PtacPlant.step accepts it
                assert (rc, after, msg) == (0, y, "") and y == full
            else:
                assert left <= 0 and (rc, after) == (-1, x)
                assert msg == (
                    f"plant needs more than {budget} right-hand-side evaluations (take smaller steps) "
                    f"over [{t!r}, {t!r} + {h!r}]"
                )
            seen.add((budget - n if budget >= n - 2 else "less", rc))
    assert seen == {(0, 0), (-1, 0), (-2, -1), ("less", -1)}, seen


# ---------------------------------------------------------------------------- vs the plant FMUs
@pytest.fixture(scope="module")
def plant_fmus(tmp_path_factory) -> dict[str, Path]:
    """The pythonfmu plant FMUs of both scenarios, built once."""
    from ptac_cosim.config.scenario import load_scenario
    from ptac_cosim.fmus.build import build_fmu
    from ptac_cosim.fmus.targets import plant_target

    out = tmp_path_factory.mktemp("plant_fmus")
    return {name: build_fmu(plant_target(load_scenario(name)), out).path for name in ("wing-rock", "benchmark")}


def fmu_messages(fmu: Path, start: dict, t: float, h: float, u: float) -> tuple[list[str], list[float] | None]:
    """(the Error messages logged, x after the step or None if it was refused)."""
    from fmpy.fmi1 import FMICallException

    from ptac_cosim.fmus.fmi import FmuInstance

    inst = FmuInstance(fmu, "native-plant-test")
    try:
        inst.initialize(start_values=start)
        inst.set({"u": u})
        names = [n for n in inst.names("output") if n[0] == "x"]
        try:
            inst.do_step(t, h)
            x = inst.get_real(names)
        except FMICallException as exc:
            assert exc.status == 2  # Discard
            x = None
        return [r.message for r in inst.log if r.status == 3], x
    finally:
        inst.free()


REFUSALS = {  # scenario, FMU start values, t, h, u
    "u=nan": ("wing-rock", {}, 0.0, 0.01, NAN),
    "u=-inf": ("benchmark", {}, 0.5, 0.01, -INF),
    "2**53": ("wing-rock", {}, 3.1e15, 0.01, 1.0),
    "2**53 at t+h": ("benchmark", {}, 2.0**53 / 20 - 0.5, 1.0, 1.0),
    "switches": ("wing-rock", {}, 0.0, 20_000.0, 1.0),
    "switches omega<0": ("wing-rock", {"omega": -7.5}, 1.0, 5000.0, 1.0),
    "switches benchmark": ("benchmark", {}, 2.0, 1571.0, 1.0),
    "work limit": ("benchmark", {"x0[1]": 1e6}, 1.0, 0.01, 0.0),
    "work limit 1e10": ("benchmark", {"x0[1]": 1e10, "x0[3]": 1.0}, 1.0, 0.01, 2.0),
    "domain error": ("benchmark", {"x0[1]": 1e307}, 1.0, 0.01, 0.0),
    # DOP853 fails (status -3) where plant_step does: on a piece one ulp long (the step starts
    # one ulp before a switching instant) and on a tiny state driven by an O(1) input (the
    # absolute tolerance is relative to the state at the piece's start)
    "one ulp before a switch": ("wing-rock", {}, math.nextafter(math.pi / 3.0, 0.0), 0.01, 1.0),
    "tiny state, u = 1": ("wing-rock", {"x0[1]": 1e-22, "x0[2]": 0.0}, 0.1, 0.01, 1.0),
}


@pytest.mark.parametrize("case", list(REFUSALS))
def test_refusals_match_the_pythonfmu_plant(native, plant_fmus, case):
    scenario, start, t, h, u = REFUSALS[case]
    errors, after = fmu_messages(plant_fmus[scenario], start, t, h, u)
    assert after is None and len(errors) == 1, errors
    plant = (Benchmark if scenario == "benchmark" else WingRock)(**{k: v for k, v in start.items() if "[" not in k})
    x = [start.get(f"x0[{i + 1}]", v) for i, v in enumerate(_x0(scenario))]
    rc, got, msg = native.step_plain(plant, t, h, x, u)
    assert rc == -1 and got == x
    assert errors[0] == f"doStep refused: {msg}"


def _x0(scenario: str) -> list[float]:
    from ptac_cosim.config.scenario import load_scenario

    return [float(v) for v in load_scenario(scenario).x0]


def test_refusal_texts(native):
    """The texts themselves (the FMU comparison above checks they are the pythonfmu ones)."""
    wr, bm = WingRock(), Benchmark()
    assert native.step_plain(wr, 0.0, 0.01, [0.2, 0.0], NAN)[2] == "u = nan: input must be finite"
    msg = native.step_plain(wr, 0.0, 20_000.0, [0.2, 0.0], 1.0)[2]
    assert msg == (
        "h = 20000.0: must hold at most 10000 switching instants of sgn(sin(omega t)) "
        "(omega = 3.0: 1.91e+04 in this step; take smaller steps)"
    )
    assert native.step_plain(bm, 1.0, 0.01, [1e6, 0.0, 0.0], 0.0)[2] == (
        "plant needs more than 200000 right-hand-side evaluations (take smaller steps) over [1.0, 1.0 + 0.01]"
    )
    at_bound = MAX_SWITCHES * math.pi / 3.0  # 10000 instants are allowed (then the work bound applies)
    assert native.step_plain(wr, 0.0, at_bound, [0.2, 0.0], 0.0)[2].startswith("plant needs more than 200000")


@pytest.mark.parametrize(
    ("scenario", "start"),
    [
        ("benchmark", {"b0": INF}),
        ("benchmark", {"theta0": NAN, "b_omega": INF}),
        ("wing-rock", {"theta1": -INF}),
        ("wing-rock", {"b_amp": NAN}),
    ],
)
def test_invalid_data_matches_the_pythonfmu_plant(native, plant_fmus, scenario, start):
    errors, _ = fmu_messages(plant_fmus[scenario], start, 0.0, 0.01, 0.0)
    cls = Benchmark if scenario == "benchmark" else WingRock
    values = [float(start.get(f.name, getattr(cls(), f.name))) for f in fields(cls)]
    rc, msg = native.check(KIND[cls], values + [0.0] * (9 - len(values)))
    assert rc == -1
    assert errors == [f"invalid parameter: {msg}", f"doStep refused: invalid parameter: {msg}"]


@pytest.mark.parametrize("scenario", ["wing-rock", "benchmark"])
def test_a_normal_step_matches_the_pythonfmu_plant(native, plant_fmus, scenario):
    cls = Benchmark if scenario == "benchmark" else WingRock
    for t, h, u in ((0.0, 0.01, 1.3), (0.7, 0.9, -2.0)):
        errors, after = fmu_messages(plant_fmus[scenario], {}, t, h, u)
        assert errors == [] and after is not None
        rc, got, msg = native.step_plain(cls(), t, h, _x0(scenario), u)
        assert rc == 0 and rel_diff(got, after) <= 1e-12, (got, after)
        LARGEST[f"FMU step {scenario}"] = max(LARGEST.get(f"FMU step {scenario}", 0.0), rel_diff(got, after))


def test_zz_report_largest():
    """Prints the largest differences seen (run with -s to see them)."""
    for name, value in LARGEST.items():
        print(f"largest relative difference, {name}: {value:.3g}")

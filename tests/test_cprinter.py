"""The C printer: the generated law unit compiles warning-free and computes what the Python
law module computes.

Each spec's ``ptac_law.c`` (from :func:`law_c_sources`) is compiled with a small shim (flat
arrays in, FE flags out) into a shared library, loaded with ctypes and compared with the
Python module's ``regressors_point`` / ``evaluate_point`` at random points, large states
included. The two printers print the same operations in the same order and both end in the
system libm, with one exception: at -O2 GCC folds ``pow(v, 2.0)`` into ``v*v``, the correctly
rounded square, where glibc's ``pow`` (and so Python's ``v**2``) is off by an ulp now and
then. So the comparison allows ``RTOL`` = 1e-12 relative (an exact 0 must stay 0); observed
(Debian 12, GCC 12, glibc 2.36) is at most 1.1e-14, after cancellation amplifies those ulps,
and with ``-fno-builtin-pow`` the C is bit for bit the Python (:func:`test_bit_for_bit_without_pow_folding`).
Where the Python point function raises (overflow, a domain error), the C must raise an FE flag
and give inf/nan exactly where numpy's elementwise ``evaluate`` does.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import shutil
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.synthesis import SYNTHESIS_VERSION, ControllerSpec, ccodegen, emit_c, law_c_sources, load_law_module
from ptac_cosim.synthesis.codegen import emit_module
from ptac_cosim.synthesis.cprinter import c_expression, c_number

RTOL = 1e-12
API_DIR = Path(__file__).resolve().parents[1] / "ptac_cosim" / "fmus" / "native" / "c"
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2"]
CC = shutil.which("cc")
pytestmark = pytest.mark.skipif(CC is None, reason="needs a C compiler (cc)")

_BENCHMARK = load_scenario("benchmark").controller_spec()
SPECS = {
    "benchmark": _BENCHMARK,  # strict-feedback, n = 3, q = 1
    "wing-rock": load_scenario("wing-rock").controller_spec(),  # normal, n = 2, q = 2
    "hua": ControllerSpec("hua", _BENCHMARK.n, _BENCHMARK.phi),
    "user-q2-n4": ControllerSpec(
        "strict-feedback",
        4,
        (("sin(x1)*x1", "abs(x1)"), ("x2", "x1*x2"), ("0", "x3**2"), ("tanh(x4)", "exp(x1)*x2")),
    ),
    "functions": ControllerSpec(
        "strict-feedback",
        2,
        (("log(1 + x1**2)", "cos(x1)*(1 + x1**2)**(1/3)"), ("tan(x1)*x2", "x2**3/sqrt(1 + x1**2)")),
    ),
    "linear": ControllerSpec("linear", 2, (("0",), ("x1",))),
}

# sha256 of emit_module's output (spec hash and synthesis version replaced by placeholders)
# as printed before the C printer existed: sharing the graph construction with the C printer
# must not change one byte of the Python module. Re-recorded for issue 21, whose synthesis adds the
# staged strict-feedback law (``HAS_STAGED``, ``evaluate_staged``, ``evaluate_point_staged``) and
# says so in the module docstring; the paper's functions print as before (their outputs are
# checked bit for bit by tests/test_sampled.py's emulation record).
PYTHON_MODULE_DIGESTS = {
    "benchmark": "4c72dac16f7a86185a48aba4d51109fe13b2283f47057bd29d15bda90e8e0f8e",
    "wing-rock": "f20d905cde87fe2a2448ea9a88e3adef403d33bbe757e2cd1b57f9673706c26b",
    "hua": "d7617a6afc7c79bcd38f6f4c5dab39eb5f1bbc70cb25160109241701a84ca9a4",
    "linear": "7335f88ef85ab78309e19d0201a8e1a061f25238d24989456290ced51942eba0",
}

SHIM = r"""
#include <fenv.h>
#include "ptac_law.h"

#define SHIM_FLAGS (FE_DIVBYZERO | FE_INVALID | FE_OVERFLOW)

int shim_n(void) { return PTAC_N; }
int shim_q(void) { return PTAC_Q; }
int shim_form(void) { return PTAC_FORM; }
int shim_mu_order(void) { return PTAC_MU_ORDER; }
int shim_has_evaluate(void) { return PTAC_HAS_EVALUATE; }
const char *shim_spec_hash(void) { return PTAC_SPEC_HASH; }

int shim_regressors(const double *x, double *phi)
{
    feclearexcept(FE_ALL_EXCEPT);
    ptac_law_regressors(x, (double (*)[PTAC_Q])phi);
    return fetestexcept(SHIM_FLAGS);
}

#if PTAC_HAS_EVALUATE
int shim_evaluate(const double *x, const double *theta_hat, double delta_hat, const double *mu,
                  const double *eps, const double *k, const double *Gamma, double gamma_delta,
                  double *out)
{
    double *z = out, *ubar = z + PTAC_N, *gain = ubar + 1, *thd = gain + 1;
    double *dhd = thd + PTAC_Q, *psi = dhd + 1, *wnwn = psi + 1;
    feclearexcept(FE_ALL_EXCEPT);
    ptac_law_evaluate(x, theta_hat, delta_hat, mu, eps, k, (const double (*)[PTAC_Q])Gamma,
                      gamma_delta, z, ubar, gain, thd, dhd, psi, wnwn);
    return fetestexcept(SHIM_FLAGS);
}
#endif
"""

_D = ctypes.POINTER(ctypes.c_double)
_FORMS = {"strict-feedback": 0, "normal": 1, "hua": 2, "linear": 3}


def compile_unit(header: Path, source: Path, out: Path, extra: tuple[str, ...] = ()) -> ctypes.CDLL:
    """Compile ``source`` (warnings are errors, ``extra`` flags appended) with the shim into
    ``out``/liblaw.so."""
    out.mkdir(parents=True, exist_ok=True)
    shim = out / "shim.c"
    shim.write_text(SHIM)
    includes = ["-I", str(API_DIR), "-I", str(header.parent)]
    objects = []
    for unit in (source, shim):
        obj = out / f"{unit.stem}.o"
        cmd = [CC, *CFLAGS, *extra, "-fPIC", *includes, "-c", str(unit), "-o", str(obj)]
        result = subprocess.run(cmd, capture_output=True, text=True)
        assert result.returncode == 0 and not result.stderr, result.stderr
        objects.append(str(obj))
    lib = out / "liblaw.so"
    subprocess.run([CC, "-shared", *objects, "-o", str(lib), "-lm"], check=True)
    return ctypes.CDLL(str(lib))


@dataclass
class Unit:
    spec: ControllerSpec
    module: ModuleType
    lib: ctypes.CDLL

    def regressors(self, x: np.ndarray) -> tuple[np.ndarray, int]:
        phi = np.zeros((self.spec.n, self.spec.q))
        flags = self.lib.shim_regressors(_ptr(x), _ptr(phi))
        return phi, flags

    def evaluate(self, args: tuple) -> tuple[list[float], int]:
        x, th, dh, mu, eps, k, gamma, gd = args
        out = np.zeros(self.spec.n + self.spec.q + 5)
        f = self.lib.shim_evaluate
        flags = f(_ptr(x), _ptr(th), dh, _ptr(mu), _ptr(eps), _ptr(k), _ptr(gamma), gd, _ptr(out))
        return list(out), flags


def _ptr(a: np.ndarray):
    assert a.dtype == np.float64 and a.flags.c_contiguous
    return a.ctypes.data_as(_D)


def _declare(lib: ctypes.CDLL) -> None:
    lib.shim_spec_hash.restype = ctypes.c_char_p
    lib.shim_regressors.argtypes = [_D, _D]
    if lib.shim_has_evaluate():
        d = ctypes.c_double
        lib.shim_evaluate.argtypes = [_D, _D, d, _D, _D, _D, _D, d, _D]


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("laws")


@pytest.fixture(scope="module")
def units(cache_dir: Path) -> dict[str, Unit]:
    built = {}
    for name, spec in SPECS.items():
        header, source = law_c_sources(spec, cache_dir)
        lib = compile_unit(header, source, cache_dir / "build" / name)
        _declare(lib)
        built[name] = Unit(spec, load_law_module(spec, cache_dir), lib)
    # the same law split into many small functions linked by a workspace (the large-law path)
    spec = SPECS["user-q2-n4"]
    header_text, source_text, _ = emit_c(spec, max_function=64)
    assert "static void ptac_law_evaluate_part1(" in source_text
    split = cache_dir / "split"
    split.mkdir()
    (split / "ptac_law.h").write_text(header_text)
    (split / "ptac_law.c").write_text(source_text)
    lib = compile_unit(split / "ptac_law.h", split / "ptac_law.c", split / "build")
    _declare(lib)
    built["user-q2-n4-split"] = Unit(spec, built["user-q2-n4"].module, lib)
    return built


def flat_point(values: tuple) -> list[float]:
    """evaluate_point's (z, ubar, gain, theta_hat_dot, delta_hat_dot, Psi, wnwn), flattened."""
    z, ubar, gain, thd, dhd, psi, wnwn = values
    return [*z, ubar, gain, *thd, dhd, psi, wnwn]


def same(c: float, p: float) -> bool:
    """c equals p to RTOL relative (an exact 0 stays 0); inf equals inf, nan matches nan."""
    if math.isnan(p):
        return math.isnan(c)
    if math.isinf(p):
        return c == p
    return abs(c - p) <= RTOL * abs(p)


def random_args(rng: np.random.Generator, spec: ControllerSpec, mu_order: int, scale: float) -> tuple:
    n, q = spec.n, spec.q
    x = rng.standard_normal(n) * scale
    th = rng.standard_normal(q) * 10 ** rng.uniform(-1, 1)
    tau = 10 ** rng.uniform(-3, 0.5)  # time to go, T − t
    rate, eps0 = rng.uniform(0.1, 2), 10 ** rng.uniform(-3, 0)
    mu = np.array([math.factorial(j) / tau ** (j + 1) for j in range(mu_order + 1)])
    eps = np.array([eps0 * (-rate) ** j * math.exp(-rate * rng.uniform(0, 5)) for j in range(mu_order + 1)])
    k = rng.uniform(0.5, 10, n)
    a = rng.standard_normal((q, q))
    gamma = np.ascontiguousarray(a @ a.T + 0.1 * np.eye(q))
    return x, th, float(abs(rng.standard_normal())), mu, eps, k, gamma, float(rng.uniform(0.01, 1))


def scales(rng: np.random.Generator, count: int) -> list[float]:
    """Ordinary states (1e-2..1e2) and large ones (up to 1e150)."""
    return [10 ** rng.uniform(-2, 2) for _ in range(count)] + [10 ** rng.uniform(2, 150) for _ in range(count // 2)]


# --- the Python module is unchanged -------------------------------------------------------


@pytest.mark.parametrize("name", sorted(PYTHON_MODULE_DIGESTS))
def test_python_module_is_byte_identical(name: str) -> None:
    spec = SPECS[name]
    source, _ = emit_module(spec)
    assert spec.spec_hash() in source and SYNTHESIS_VERSION in source
    normalised = source.replace(spec.spec_hash(), "<SPEC_HASH>").replace(SYNTHESIS_VERSION, "<SYNTHESIS_VERSION>")
    assert hashlib.sha256(normalised.encode()).hexdigest() == PYTHON_MODULE_DIGESTS[name]


# --- printer ------------------------------------------------------------------------------


def test_literals() -> None:
    import sympy

    assert c_number(sympy.Integer(2)) == "2.0"
    assert c_number(sympy.Integer(-3)) == "(-3.0)"
    assert c_number(sympy.Float(0.1)) == "0.1"
    assert c_number(sympy.Float(1e-5)) == "1e-05"
    assert c_number(sympy.Float(-1e22)) == "(-1e+22)"
    assert c_number(sympy.Rational(1, 3)) == repr(1 / 3)
    for value in (0.1, 1 / 3, 2.0**-1074, 1.7976931348623157e308, 123456789.123456789):
        assert float(c_number(value)) == value  # repr round-trips


def test_expressions() -> None:
    import sympy

    a, b, c = sympy.symbols("v1 v2 x1", real=True)
    assert c_expression(a - 2 * b + 0.5) in ("0.5 + v1 - 2.0*v2", "v1 - 2.0*v2 + 0.5")
    assert c_expression(-3 * a * b) == "(-3.0)*v1*v2"
    assert c_expression(a**2) == "pow(v1, 2.0)"
    assert c_expression(a**-2) == "pow(v1, (-2.0))"
    assert c_expression(a ** sympy.Rational(1, 2)) == "sqrt(v1)"
    assert c_expression(a ** sympy.Rational(-1, 2)) == "1.0/sqrt(v1)"
    assert c_expression(1 / a) == "1.0/v1"
    assert c_expression(a**b) == "pow(v1, v2)"
    assert c_expression(sympy.Abs(c)) == "fabs(x1)"
    assert c_expression(sympy.sign(c)) == "ptac_law_sign(x1)"
    with pytest.raises(TypeError):
        c_expression(sympy.atan(c))


# --- the unit: contract, warnings, values -------------------------------------------------


@pytest.mark.parametrize("name", sorted(SPECS))
def test_macros(units: dict[str, Unit], cache_dir: Path, name: str) -> None:
    unit = units[name]
    module, lib = unit.module, unit.lib
    assert (lib.shim_n(), lib.shim_q()) == (module.N, module.Q)
    assert lib.shim_form() == _FORMS[module.FORM]
    assert lib.shim_mu_order() == module.MU_ORDER
    assert lib.shim_spec_hash().decode() == module.SPEC_HASH
    assert lib.shim_has_evaluate() == int(hasattr(module, "evaluate_point"))
    source = law_c_sources(unit.spec, cache_dir)[1].read_text()
    includes = [line for line in source.splitlines() if line.startswith("#include")]
    assert includes == ["#include <math.h>", '#include "ptac_law.h"']


def _compare_regressors(unit: Unit, seed: int) -> tuple[int, int]:
    """(points compared, points where Python raised), asserting agreement."""
    rng = np.random.default_rng(seed)
    compared = raised = 0
    for scale in scales(rng, 200):
        x = rng.standard_normal(unit.spec.n) * scale
        phi, flags = unit.regressors(x)
        try:
            expected = unit.module.regressors_point(x.tolist())
        except (ArithmeticError, ValueError):
            raised += 1
            assert flags, x
            assert not np.all(np.isfinite(phi)), x
            continue
        compared += 1
        for c, p in zip(phi.ravel(), np.ravel(expected), strict=True):
            assert same(c, p), (x, c, p)
    return compared, raised


@pytest.mark.parametrize("name", sorted(SPECS))
def test_regressors_match_python(units: dict[str, Unit], name: str) -> None:
    compared, _ = _compare_regressors(units[name], seed=1)
    assert compared >= 200


def _compare_evaluate(
    unit: Unit, seed: int, *, check_overflow: bool = True, compare: Callable[[float, float], bool] = same
) -> dict[str, int]:
    """Counts of points: compared, raised (Python), nonfinite (Python returned inf/nan),
    mismatch (compared points where some output differs); asserts the overflow contract."""
    rng = np.random.default_rng(seed)
    counts = {"compared": 0, "raised": 0, "nonfinite": 0, "mismatch": 0}
    mu_order = unit.module.MU_ORDER
    for scale in scales(rng, 200):
        args = random_args(rng, unit.spec, mu_order, scale)
        got, flags = unit.evaluate(args)
        x, th, dh, mu, eps, k, gamma, gd = args
        try:
            expected = flat_point(
                unit.module.evaluate_point(
                    x.tolist(), th.tolist(), dh, mu.tolist(), eps.tolist(), k.tolist(), gamma.tolist(), gd
                )
            )
        except (ArithmeticError, ValueError):
            counts["raised"] += 1
            if check_overflow:
                assert flags, args
                _check_like_numpy(unit, args, got)
            continue
        counts["compared"] += 1
        if not all(math.isfinite(p) for p in expected):
            counts["nonfinite"] += 1
        if not all(compare(c, p) for c, p in zip(got, expected, strict=True)):
            counts["mismatch"] += 1
    return counts


def _check_like_numpy(unit: Unit, args: tuple, got: list[float]) -> None:
    """Where Python raised: C is inf/nan exactly where numpy's elementwise evaluate is."""
    with np.errstate(all="ignore"):
        out = unit.module.evaluate(*args)
    n, q = unit.spec.n, unit.spec.q
    expected = [*out["z"], out["ubar"], out["gain"], *out["theta_hat_dot"], out["delta_hat_dot"], out["Psi"]]
    finite_c = [math.isfinite(v) for v in got[: n + q + 4]]
    finite_np = [bool(np.isfinite(v)) for v in expected]
    assert finite_c == finite_np, (args, got, expected)
    assert not all(finite_c), (args, got)


@pytest.mark.parametrize("name", ["benchmark", "hua", "user-q2-n4", "user-q2-n4-split", "functions"])
def test_evaluate_matches_python(units: dict[str, Unit], name: str) -> None:
    counts = _compare_evaluate(units[name], seed=2)
    assert counts["mismatch"] == 0, counts
    assert counts["compared"] >= 150, counts
    assert counts["raised"] >= 1, counts  # the large states reach the overflow branch


def identical(c: float, p: float) -> bool:
    """The same double (nan matches nan)."""
    return c == p or (math.isnan(c) and math.isnan(p))


@pytest.mark.parametrize("name", ["user-q2-n4", "functions"])
def test_bit_for_bit_without_pow_folding(units: dict[str, Unit], cache_dir: Path, name: str) -> None:
    """With GCC's pow(v, 2.0) -> v*v folding off, C and Python compute the same doubles."""
    unit = units[name]
    header, source = law_c_sources(unit.spec, cache_dir)
    lib = compile_unit(header, source, cache_dir / "exact" / name, ("-fno-builtin-pow",))
    _declare(lib)
    counts = _compare_evaluate(Unit(unit.spec, unit.module, lib), seed=3, compare=identical)
    assert counts["mismatch"] == 0 and counts["compared"] >= 150, counts


def test_a_sign_error_is_caught(units: dict[str, Unit], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A printer that flips one subtraction into an addition fails the comparison."""
    spec = SPECS["user-q2-n4"]
    original = ccodegen.c_assignment
    flipped = []

    def wrong(symbol, expr):
        text = original(symbol, expr)
        if not flipped and " - " in text:
            flipped.append(symbol)
            return text.replace(" - ", " + ", 1)
        return text

    monkeypatch.setattr(ccodegen, "c_assignment", wrong)
    header_text, source_text, _ = emit_c(spec)
    assert flipped
    (tmp_path / "ptac_law.h").write_text(header_text)
    (tmp_path / "ptac_law.c").write_text(source_text)
    lib = compile_unit(tmp_path / "ptac_law.h", tmp_path / "ptac_law.c", tmp_path / "build")
    _declare(lib)
    counts = _compare_evaluate(Unit(spec, units["user-q2-n4"].module, lib), seed=2, check_overflow=False)
    assert counts["mismatch"] > counts["compared"] // 2, counts


# --- cache --------------------------------------------------------------------------------


def test_law_c_sources_is_cached(tmp_path: Path) -> None:
    spec = SPECS["benchmark"]
    lines: list[str] = []
    header, source = law_c_sources(spec, tmp_path, verbose=lines.append)
    assert len(lines) == 1 and header.parent == source.parent
    assert (header.name, source.name) == ("ptac_law.h", "ptac_law.c")
    stamp = source.stat().st_mtime_ns
    assert law_c_sources(spec, tmp_path, verbose=lines.append) == (header, source)
    assert len(lines) == 1 and source.stat().st_mtime_ns == stamp  # reused, not rewritten
    text = source.read_text()
    source.write_text(text.replace(spec.spec_hash(), "0" * 64))  # a stale (other-version) unit
    law_c_sources(spec, tmp_path, verbose=lines.append)
    assert len(lines) == 2 and source.read_text() == text
    assert header.read_text() == emit_c(spec)[0]

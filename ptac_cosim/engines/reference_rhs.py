"""The closed loop's right-hand side of the monolithic reference: compiled C, or Python floats.

The reference (:mod:`ptac_cosim.engines.reference`) integrates X = [x, θ̂, δ̂, ρ̂] with

    dX/ds = (dt/ds) [f(t, x, u), θ̂̇, δ̂̇, ρ̂̇],   u = ρ̂ ū,   ρ̂̇ = −γ_ρ sgn(b) z_n ū,

s = t, or s = τ = ln T − ln(T − t) in the prescribed-time phase (dt/dτ = T − t), with the law
off (u = 0, the estimators frozen) after it. Two implementations compute the same values:

* :class:`CompiledRHS` — ``native/c/ptac_ref.c`` compiled with the law's generated C unit
  (:func:`~ptac_cosim.synthesis.cache.law_c_sources`, the C printer's output) and the plant's C
  (``native/c/ptac_plant.c``, or a plant from equations' generated unit,
  :func:`~ptac_cosim.synthesis.plant_cache.plant_c_sources`) into one shared library, called
  through ctypes. It exists for the forms whose generated unit has ``ptac_law_evaluate``
  (``strict-feedback`` and ``hua``, :data:`COMPILED_FORMS`) and needs a C compiler (``cc``);
  the library is cached beside the law (``<cache>/c/ptac_ref_<hash>/``).
* :class:`PythonRHS` — the law's point path (``_evaluate_point``, Python floats) and the
  plant's ``dynamics_point``: what a machine without ``cc`` (or a normal-form or linear law)
  gets, about 5× the compiled one's cost per evaluation (``benchmarks/reference_rhs.py``).

Both take the gain μ^(j) of the prescribed mode from the remaining time T − t = T e^{−τ}
(exact to rounding) in the τ phase, not from t: T − t computed from t near T(1 − 1e-9) has a
relative error of eps·T/(T − t) ≈ 1e-7, a staircase in τ that no error control at rtol 1e-10
resolves (it cost the benchmark's reference 186,000 of its 201,570 evaluations, in its last
τ unit). Each evaluation counts against a budget (:class:`ReferenceBudgetError` past it).

The binding of the compiled law is the one call of ``ptac_law_evaluate`` in ``ptac_ref.c``
(function ``law``); the Python one is ``law._evaluate_point`` in :meth:`PythonRHS._law`.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import math
import os
import re
import tempfile
from dataclasses import fields
from pathlib import Path

import numpy as np

from ..core.gains import MODES
from ..core.law import AdaptiveLaw

__all__ = [
    "COMPILED_FORMS",
    "RHS_KINDS",
    "LoopRHS",
    "PythonRHS",
    "CompiledRHS",
    "ReferenceBudgetError",
    "compiled_library",
    "make_rhs",
    "rhs_kind",
]

#: ``rhs=`` values: ``auto`` (compiled where possible, else Python), ``c`` (compiled, or an error),
#: ``python``.
RHS_KINDS = ("auto", "c", "python")
#: The law forms whose generated C unit evaluates the whole law (``PTAC_HAS_EVALUATE``).
COMPILED_FORMS = ("strict-feedback", "hua")
#: Evaluations between two calls of :attr:`LoopRHS.monitor`.
MONITOR_EVERY = 5000
#: Part of the compiled library's hash: bump when the build (not the sources) changes.
BUILD_VERSION = "1"

_log = logging.getLogger(__name__)
_LAYOUT = ("n", "q", "dim", "nout", "gamma", "plant", "nplant", "signs", "nsigns", "len", "equations")
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.MULTILINE)
_LIBS: dict[str, ctypes.CDLL] = {}


class ReferenceBudgetError(RuntimeError):
    """The reference needed more right-hand-side evaluations than its budget.

    Attributes
    ----------
    budget, nfev : int
        The budget and the evaluations made.
    t_reached : float
        The latest time at which the right-hand side was evaluated.
    stop_time : float
        Where the reference was to end.
    """

    def __init__(self, budget: int, nfev: int, t_reached: float, stop_time: float) -> None:
        self.budget, self.nfev, self.t_reached, self.stop_time = budget, nfev, t_reached, stop_time
        super().__init__(
            f"reference refused: {nfev:,} right-hand-side evaluations, past its budget of {budget:,}, reached only "
            f"t = {t_reached:.6g} of {stop_time:g} (the closed loop is stiff or fast there); take a larger T, smaller "
            "gains k, a smaller ‖x(0)‖, or a larger budget ([reference] max_evaluations = N in the scenario)"
        )


def rhs_kind(scn, rhs: str = "auto") -> str:
    """Which implementation ``rhs`` gives for a scenario: ``"c"`` or ``"python"``.

    ``auto`` is ``c`` for a law of :data:`COMPILED_FORMS` when a C compiler is on PATH.

    Raises
    ------
    ValueError
        ``rhs`` is not one of :data:`RHS_KINDS`, or ``c`` for a form that has no compiled law.
    """
    if rhs not in RHS_KINDS:
        raise ValueError(f"rhs {rhs!r}: must be one of {', '.join(RHS_KINDS)}")
    if rhs == "python":
        return "python"
    compilable = scn.form in COMPILED_FORMS
    if rhs == "c":
        if not compilable:
            raise ValueError(
                f"rhs 'c': form {scn.form!r} has no compiled law (only {', '.join(COMPILED_FORMS)}); use 'auto'"
            )
        return "c"
    return "c" if compilable and _cc_path() is not None else "python"


def _cc_path() -> str | None:
    """The system C compiler's path (:func:`~ptac_cosim.fmus.native.compilers.system_cc`), or None."""
    from ..fmus.native.compilers import CompileError, system_cc

    try:
        return system_cc().command[0]
    except CompileError:
        return None


class LoopRHS:
    """The closed loop's right-hand side on one phase's clock, counting its evaluations.

    Parameters
    ----------
    scn : Scenario
        Its plant (a shipped model or from equations) and controller parameters.
    law : AdaptiveLaw
    max_evaluations : int
        The budget: the evaluation past it raises :class:`ReferenceBudgetError`.

    Notes
    -----
    :meth:`configure` sets the phase: the clock (``"t"`` or ``"tau"``), whether the law is on
    and the plant's sign(s) in force (a shipped plant's ``branch``, a plant from equations'
    frozen signs). A call ``rhs(s, X)`` returns dX/ds; :meth:`outputs` gives
    [u, μ, K, diag...] at a point (not counted).
    """

    kind = ""

    def __init__(self, scn, law: AdaptiveLaw, max_evaluations: int) -> None:
        self.scn, self.law, self.plant = scn, law, scn.plant
        self.n, self.q = law.n, law.q
        self.dim = self.n + self.q + 2
        self.T = scn.params.T
        self.prescribed = scn.is_prescribed
        self.budget = int(max_evaluations)
        self.nfev = 0
        self.stop_time = scn.stop_time
        self._t_reached = 0.0
        self._s_max = -math.inf
        self.clock, self.on, self.signs = "t", True, None
        #: Called as ``monitor(t, nfev)`` every :data:`MONITOR_EVERY` evaluations (progress).
        self.monitor = None

    def configure(self, clock: str, on: bool, signs) -> None:
        """Set the phase: ``clock`` ``"t"`` or ``"tau"``, the law ``on``, the plant's ``signs``."""
        self._note_reached()
        self.clock, self.on, self.signs = clock, bool(on), signs
        self._s_max = -math.inf

    def time_of(self, s: float) -> float:
        """t of the integration variable s (core/clock.time_of on the τ axis)."""
        return -self.T * math.expm1(-s) if self.clock == "tau" else s

    def _count(self, s: float) -> None:
        self.nfev += 1
        if s > self._s_max:
            self._s_max = s
        if self.nfev > self.budget:
            self._note_reached()
            raise ReferenceBudgetError(self.budget, self.nfev, self._t_reached, self.stop_time)
        if self.monitor is not None and not self.nfev % MONITOR_EVERY:
            self.monitor(self.t_reached, self.nfev)

    def _note_reached(self) -> None:
        if self._s_max > -math.inf:
            self._t_reached = max(self._t_reached, self.time_of(self._s_max))

    @property
    def t_reached(self) -> float:
        """The latest t at which the right-hand side was evaluated."""
        self._note_reached()
        return self._t_reached

    def __call__(self, s: float, X: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def outputs(self, s: float, X: np.ndarray) -> np.ndarray:
        """[u, μ, K, diag_1..] at (s, X) in the configured phase (zeros where the law is off)."""
        raise NotImplementedError

    def switches(self, s: float, X: np.ndarray) -> list[float]:
        """A plant from equations: its switching arguments g_k at (s, X), the signs frozen."""
        raise NotImplementedError


def prescribed_mu(rest: float, order: int) -> list[float]:
    """μ^(0..order) = j!/(T − t)^{j+1} of the prescribed mode from the remaining time ``rest``
    (:meth:`~ptac_cosim.core.gains.GainFunction.mu_point`'s loop, its operations in its order)."""
    mu = 1.0 / rest
    out, fact, power = [], 1.0, mu
    for j in range(order + 1):
        out.append(fact * power)
        fact *= j + 1
        power *= mu
    return out


class PythonRHS(LoopRHS):
    """The right-hand side in Python floats: the law's ``_evaluate_point`` (its vector path
    where the float one raises) and the plant's ``dynamics_point``."""

    kind = "python"

    def __init__(self, scn, law: AdaptiveLaw, max_evaluations: int) -> None:
        super().__init__(scn, law, max_evaluations)
        self._gain = scn.params.gain
        self._order = law.mu_order
        p = scn.params
        self._rho = -p.gamma_rho * p.b_sign
        self._zeros = [0.0] * (self.q + 2)

    def _clock(self, s: float) -> tuple[float, float, float]:
        if self.clock == "tau":
            rest = self.T * math.exp(-s)
            return -self.T * math.expm1(-s), rest, rest
        return s, 1.0, self.T - s

    def _law(self, t: float, rest: float, x: list[float], est: list[float]) -> tuple[float, list[float], list]:
        """u, the estimators' rates and [u, μ, K, diag...] at one point."""
        q, law, order = self.q, self.law, self._order
        mu = prescribed_mu(rest, order) if self.prescribed else self._gain.mu_point(t, order)
        eps = self._gain.eps_point(t, order)
        theta_hat, delta_hat, rho_hat = est[:q], est[q], est[q + 1]
        try:
            ubar, gain, diag, theta_dot, delta_dot, *_ = law._evaluate_point(x, theta_hat, delta_hat, mu, eps)
        except (ArithmeticError, ValueError):  # the IEEE values, as AdaptiveLaw.evaluate_point falls back
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                vec = law._evaluate(
                    np.asarray(x, float),
                    np.asarray(theta_hat, float),
                    np.asarray(delta_hat, float),
                    np.asarray(mu, float)[:, None],
                    np.asarray(eps, float)[:, None],
                )
            ubar, gain = float(np.ravel(vec[0])[0]), float(np.ravel(vec[1])[0])
            diag = [float(v) for v in np.ravel(vec[2])]
            theta_dot = [float(v) for v in np.ravel(vec[3])]
            delta_dot = float(np.ravel(vec[4])[0])
        u = rho_hat * ubar
        est_dot = [*theta_dot, delta_dot, self._rho * diag[-1] * ubar]
        return u, est_dot, [u, mu[0], gain, *diag]

    def __call__(self, s: float, X: np.ndarray) -> np.ndarray:
        self._count(s)
        t, dt_ds, rest = self._clock(s)
        n = self.n
        x = X[:n].tolist()
        if self.on:
            u, est_dot, _ = self._law(t, rest, x, X[n:].tolist())
        else:
            u, est_dot = 0.0, self._zeros
        dx = self.plant.dynamics_point(t, x, u, self.signs)
        out = np.array([*dx, *est_dot])
        return out * dt_ds if dt_ds != 1.0 else out

    def outputs(self, s: float, X: np.ndarray) -> np.ndarray:
        if not self.on:
            return np.zeros(3 + len(self.law.diagnostic_names))
        t, _, rest = self._clock(s)
        return np.array(self._law(t, rest, X[: self.n].tolist(), X[self.n :].tolist())[2])

    def switches(self, s: float, X: np.ndarray) -> list[float]:
        t, _, rest = self._clock(s)
        n = self.n
        x = X[:n].tolist()
        u = self._law(t, rest, x, X[n:].tolist())[0] if self.on and self.plant.switches_use_u else 0.0
        return self.plant.switches_point(t, x, u, self.signs)


class CompiledRHS(LoopRHS):
    """The right-hand side of the compiled library (:func:`compiled_library`), through ctypes."""

    kind = "c"

    def __init__(self, scn, law: AdaptiveLaw, max_evaluations: int, lib: ctypes.CDLL) -> None:
        super().__init__(scn, law, max_evaluations)
        raw = (ctypes.c_int * 16)()
        lib.ptac_ref_layout(raw)
        self.layout = dict(zip(_LAYOUT, raw[: len(_LAYOUT)], strict=True))
        lay = self.layout
        if (lay["n"], lay["q"]) != (self.n, self.q):
            raise RuntimeError(f"compiled reference library: n, q = {lay['n']}, {lay['q']}, not {self.n}, {self.q}")
        if lay["gamma"] != 10 + self.n:  # k[n] follows the ten scalars (ptac_ref.h: PTAC_REF_K)
            raise RuntimeError(f"compiled reference library: Gamma at {lay['gamma']}, not {10 + self.n}")
        self.nout = lay["nout"]
        p = scn.params
        ctx = np.zeros(lay["len"])
        ctx[2:10] = [
            p.T,
            MODES.index(p.mode),
            p.gain.rate,
            p.gain.eps0,
            p.gain.eps_decay,
            p.gamma_delta,
            p.gamma_rho,
            p.b_sign,
        ]
        ctx[10 : 10 + self.n] = p.k
        ctx[lay["gamma"] : lay["gamma"] + self.q * self.q] = np.asarray(p.gamma_matrix, float).ravel()
        data = _plant_data(scn.plant)
        if len(data) > lay["nplant"]:
            raise RuntimeError(f"compiled reference library: {len(data)} plant values, room for {lay['nplant']}")
        ctx[lay["plant"] : lay["plant"] + len(data)] = data
        self.ctx = ctx
        self._ctx_ptr = ctx.ctypes.data
        self._fn = lib.ptac_ref_rhs
        self._fn.restype = ctypes.c_int
        self._fn.argtypes = (ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
        self._sw = lib.ptac_ref_switches
        self._sw.restype = ctypes.c_int
        self._sw.argtypes = (ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p)
        self._out = np.zeros(self.nout)
        self._X = np.zeros(self.dim)

    def configure(self, clock: str, on: bool, signs) -> None:  # noqa: D102 (see base class)
        super().configure(clock, on, signs)
        lay, ctx = self.layout, self.ctx
        ctx[0] = 1.0 if clock == "tau" else 0.0
        ctx[1] = 1.0 if on else 0.0
        base = lay["signs"]
        if lay["equations"]:
            values = list(signs) if signs is not None else []
            ctx[base : base + lay["nsigns"]] = 0.0
            ctx[base : base + len(values)] = values
        else:
            ctx[base] = math.nan if signs is None else float(signs)

    def __call__(self, s: float, X: np.ndarray) -> np.ndarray:
        self._count(s)
        buf = self._X
        buf[:] = X
        dX = np.empty(self.dim)
        self._fn(self._ctx_ptr, s, buf.ctypes.data, dX.ctypes.data, None)
        return dX

    def outputs(self, s: float, X: np.ndarray) -> np.ndarray:
        self._X[:] = X
        scratch = np.empty(self.dim)
        self._fn(self._ctx_ptr, s, self._X.ctypes.data, scratch.ctypes.data, self._out.ctypes.data)
        return self._out.copy()

    def switches(self, s: float, X: np.ndarray) -> list[float]:
        self._X[:] = X
        g = np.zeros(max(self.layout["nsigns"], 1))
        self._sw(self._ctx_ptr, s, self._X.ctypes.data, g.ctypes.data)
        return g[: self.plant.switch_count].tolist()


def _plant_data(plant) -> list[float]:
    """The plant's values in the order its C takes them: a shipped plant's dataclass fields, a
    plant from equations' parameters (``plant.p``)."""
    if hasattr(plant, "p"):
        return [float(v) for v in plant.p]
    return [float(getattr(plant, f.name)) for f in fields(plant)]


def make_rhs(scn, law: AdaptiveLaw, *, rhs: str = "auto", max_evaluations: int) -> tuple[LoopRHS, str]:
    """The right-hand side of ``rhs`` (:func:`rhs_kind`) for a scenario, and a note on it.

    Returns
    -------
    LoopRHS, str
        The implementation, and why it is the Python one where ``auto`` wanted C (the compiler
        failed, or none is on PATH; ``""`` otherwise).
    """
    kind = rhs_kind(scn, rhs)
    if kind == "c":
        try:
            return CompiledRHS(scn, law, max_evaluations, _library(scn)), ""
        except (OSError, RuntimeError) as exc:  # CompileError is a RuntimeError
            if rhs == "c":
                raise
            note = f"the compiled right-hand side failed ({str(exc).splitlines()[0]}); Python floats instead"
            _log.warning(note)
            return PythonRHS(scn, law, max_evaluations), note
    why = "" if scn.form in COMPILED_FORMS or rhs == "python" else f"form {scn.form} has no compiled law"
    if rhs == "auto" and scn.form in COMPILED_FORMS:
        why = "no C compiler on PATH"
    return PythonRHS(scn, law, max_evaluations), why


def _library(scn) -> ctypes.CDLL:
    """The loaded library of a scenario's compiled right-hand side; one that does not load, or
    holds another law, is rebuilt once."""
    spec_hash = scn.controller_spec().spec_hash()
    for attempt in range(2):
        path = compiled_library(scn)
        lib = _LIBS.get(str(path))
        if lib is not None:
            return lib
        try:
            lib = ctypes.CDLL(str(path))
            lib.ptac_ref_spec_hash.restype = ctypes.c_char_p
            if lib.ptac_ref_spec_hash().decode() == spec_hash:
                _LIBS[str(path)] = lib
                return lib
            problem = f"{path} holds another law"
        except (OSError, AttributeError) as exc:
            problem = f"{path} does not load ({exc})"
        if attempt == 0:
            _log.warning("%s: rebuilt", problem)
            path.unlink(missing_ok=True)
    raise RuntimeError(problem)


def _unit(scn) -> tuple[dict[str, str], list[str], tuple[str, ...]]:
    """The files of a scenario's compiled right-hand side (name → text), the C files among them
    and the extra compiler flags."""
    from ..fmus.native.builder import C_DIR
    from ..fmus.native.ctable import PLANT_KINDS
    from ..synthesis import law_c_sources

    files = {path.name: path.read_text() for path in law_c_sources(scn.controller_spec())}
    if scn.equations is not None:
        from ..synthesis.plant_cache import plant_c_sources

        files.update({path.name: path.read_text() for path in plant_c_sources(scn.equations)})
        c_files = ["ptac_ref.c", "ptac_law.c", "ptac_eqplant_model.c"]
        flags: tuple[str, ...] = ("-DPTAC_REF_EQUATIONS",)
    else:
        kind = PLANT_KINDS.get(scn.plant.name)
        if kind is None:
            raise RuntimeError(f"plant {scn.plant.name!r} has no C model (known: {', '.join(PLANT_KINDS)})")
        c_files = ["ptac_ref.c", "ptac_law.c", "ptac_plant.c", "ptac_dop853.c", "ptac_util.c"]
        flags = (f"-DPTAC_REF_PLANT_KIND={kind}",)
    todo, seen = list(c_files), set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        if name not in files:
            path = C_DIR / name
            if not path.is_file():
                if name.endswith(".h"):  # included under a condition this build does not meet
                    continue
                raise RuntimeError(f"C file {name} not found in {C_DIR}")
            files[name] = path.read_text()
        todo += _INCLUDE.findall(files[name])
    return files, c_files, flags


def compiled_library(scn, cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """The shared library of a scenario's compiled right-hand side, built only if missing.

    It lands in ``<cache>/c/ptac_ref_<hash[:16]>/ptac_ref.so``, the hash over every source file,
    the flags, the compiler's identity and :data:`BUILD_VERSION`; it is compiled in a temporary
    folder and renamed into place (concurrent builds never load half a file).

    Raises
    ------
    ptac_cosim.fmus.native.compilers.CompileError
        No C compiler, or it failed.
    """
    from ..fmus.native.compilers import FLAGS, system_cc
    from ..synthesis.cache import default_cache_dir

    files, c_files, flags = _unit(scn)
    cc = system_cc()
    h = hashlib.sha256(f"ptac_ref|{BUILD_VERSION}|{cc.identity()}|{' '.join((*FLAGS, *flags))}".encode())
    for name in sorted(files):
        h.update(name.encode() + b"\0" + files[name].encode() + b"\0")
    base = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    folder = base / "c" / f"ptac_ref_{h.hexdigest()[:16]}"
    lib = folder / f"ptac_ref{cc.suffix}"
    if lib.is_file():
        return lib
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".build.", dir=folder) as tmp:
        work = Path(tmp)
        for name, text in files.items():
            (work / name).write_text(text)
        out = work / lib.name
        cc.compile([work / c for c in c_files], work, out, extra=flags)
        os.replace(out, lib)
    return lib

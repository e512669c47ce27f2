"""The fast reference (issue 23 part B): ``ptac-cosim run`` with its reference against the run without,
the right-hand side's cost per evaluation, the accuracy against a tight reference, and why the old
reference needed 201,570 evaluations.

Parts (``--parts``, default all):

* ``commands`` — wall time of the command line, each a subprocess (``python -m ptac_cosim.cli``)
  from a scratch folder, the FMUs built beforehand into ``--fmu-dir`` (untimed), taking turns
  repeat after repeat (``--repeat``, medians reported):

  - ``no reference``: ``run SCENARIO --no-reference`` with the law already synthesised;
  - ``cold``: ``run SCENARIO`` with a fresh cache folder (``PTAC_COSIM_CACHE``) that holds only
    the synthesised law module: the law's C unit is printed, the right-hand side compiled, the
    reference integrated and stored;
  - ``warm``: the same command again on that folder (the reference read from the cache);
  - ``empty`` (both with and without the reference): a cache folder with nothing in it (the law
    synthesised too);
  - ``reference cold`` / ``reference warm``: ``reference SCENARIO`` likewise.

  It prints the ratios cold / no reference and warm / no reference (targets ≤ 4 and ≤ 1.5).
* ``rhs`` — one evaluation of the closed loop's right-hand side in three forms, at the same
  point (µs, median of 5 × 20,000 calls): compiled (``ptac_ref.c`` with the law's C unit, through
  ctypes), Python floats (the law's ``_evaluate_point``), numpy (``law.evaluate`` on 0-d arrays,
  what the old reference's interconnected systems called); and the whole default reference
  (compiled and Python right-hand sides, cache off) with its evaluations and its cost per one.
* ``accuracy`` — ‖x‖₂ at the experiment's checkpoints and max|u| of the default reference
  (compiled and Python) against a tight one (Python right-hand side, rtol 1e-12, atol 1e-16,
  τ-phase atol 1e-30), relative differences; with ``--old-csv`` the old reference's CSV (from
  ``ptac-cosim reference`` of the code before) against the same tight reference.
* ``sweep`` — the reference at rtol 1e-8..1e-12 and τ-phase atol 1e-30, 1e-24, 1e-20 (compiled
  right-hand side): evaluations, wall time, the same differences from the tight reference.
* ``cause`` — the Python right-hand side with μ computed from t (as the old reference did) and
  with μ from the remaining time: evaluations per unit of τ, and the reference's evaluations with
  its output grid against with only its exact times (the dense output's share).

Usage::

    python benchmarks/reference_speed.py [--scenario benchmark] [--repeat 3] [--fmu-dir build/fmus]
                                         [--parts commands,rhs,accuracy,sweep,cause] [--old-csv FILE]
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

from ptac_cosim.config.experiment import experiment
from ptac_cosim.engines.reference import simulate_reference
from ptac_cosim.engines.reference_rhs import PythonRHS, make_rhs
from ptac_cosim.fmus.build import DEFAULT_OUT
from ptac_cosim.synthesis.cache import default_cache_dir

PARTS = ("commands", "rhs", "accuracy", "sweep", "cause")


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def cli(args: list[str], cache: Path, cwd: Path) -> tuple[float, str]:
    """Run ``python -m ptac_cosim.cli ARGS``; (wall seconds, stdout)."""
    env = {**os.environ, "PTAC_COSIM_CACHE": str(cache)}
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "ptac_cosim.cli", *args], cwd=cwd, env=env, capture_output=True, text=True
    )
    wall = time.perf_counter() - start
    if proc.returncode not in (0, 1):
        raise RuntimeError(f"ptac-cosim {' '.join(args)} exited {proc.returncode}:\n{proc.stderr}")
    return wall, proc.stdout


def commands(name: str, repeat: int, fmu_dir: Path) -> None:
    work = Path(tempfile.mkdtemp(prefix="ptac_refspeed_"))
    try:
        seed = work / "seed"
        seed.mkdir()
        log(f"{name}: building the FMUs and the law (untimed)")
        cli(["run", name, "--no-reference", "--fmu-dir", str(fmu_dir), "--out", str(work / "out")], seed, work)
        laws = [p for p in seed.iterdir() if p.suffix == ".py"]
        walls: dict[str, list[float]] = {}
        lines: dict[str, str] = {}
        run = ["run", name, "--fmu-dir", str(fmu_dir), "--out", str(work / "out")]
        for r in range(repeat):
            cold = work / f"cold{r}"
            cold.mkdir()
            for path in laws:
                shutil.copy(path, cold / path.name)
            empty, empty_ref = work / f"empty{r}", work / f"empty_ref{r}"
            ref_cold = work / f"refcold{r}"
            ref_cold.mkdir()
            for path in laws:
                shutil.copy(path, ref_cold / path.name)
            steps = [
                ("no reference", [*run, "--no-reference"], seed),
                ("cold", run, cold),
                ("warm", run, cold),
                ("empty, no reference", [*run, "--no-reference"], empty),
                ("empty", run, empty_ref),
                ("reference cold", ["reference", name, "--out", str(work / "out")], ref_cold),
                ("reference warm", ["reference", name, "--out", str(work / "out")], ref_cold),
            ]
            for label, args, cache in steps:
                log(f"{name}: repeat {r + 1}/{repeat}: {label}")
                wall, out = cli(args, cache, work)
                walls.setdefault(label, []).append(wall)
                lines[label] = next((line for line in out.splitlines() if line.startswith("reference: ")), "")
        med = {k: statistics.median(v) for k, v in walls.items()}
        print(f"### `ptac-cosim run {name}` with and without its reference\n")
        print(f"Subprocesses from a scratch folder, FMUs built beforehand; median of {repeat} (each run's walls).\n")
        print("| command | cache | wall [s] (median) | every run [s] | the reference's line |")
        print("|---|---|---:|---|---|")
        what = {
            "no reference": (f"run {name} --no-reference", "law synthesised"),
            "cold": (f"run {name}", "law only (no C unit, no compiled RHS, no reference)"),
            "warm": (f"run {name}", "after the cold run"),
            "empty, no reference": (f"run {name} --no-reference", "empty"),
            "empty": (f"run {name}", "empty"),
            "reference cold": (f"reference {name}", "law only"),
            "reference warm": (f"reference {name}", "after the cold run"),
        }
        for label, (command, cache) in what.items():
            runs = ", ".join(f"{w:.2f}" for w in walls[label])
            print(f"| `{command}` | {cache} | {med[label]:.2f} | {runs} | {lines[label][:110]} |")
        base = med["no reference"]
        print()
        print(
            f"- cold / no reference = {med['cold']:.2f} / {base:.2f} = **{med['cold'] / base:.2f}** "
            f"(target ≤ 4: {'met' if med['cold'] <= 4 * base else 'missed'})"
        )
        print(
            f"- warm / no reference = {med['warm']:.2f} / {base:.2f} = **{med['warm'] / base:.2f}** "
            f"(target ≤ 1.5: {'met' if med['warm'] <= 1.5 * base else 'missed'})"
        )
        print(
            f"- empty cache: {med['empty']:.2f} s with the reference against {med['empty, no reference']:.2f} s "
            f"without (**{med['empty'] / med['empty, no reference']:.2f}**)"
        )
        print()
    finally:
        shutil.rmtree(work, ignore_errors=True)


def rhs_costs(name: str) -> None:
    exp = experiment(name)
    scn = exp.scenario
    law = scn.build_law()
    rng = np.random.default_rng(3)
    X = rng.normal(size=scn.plant.n + law.q + 2) * 0.1
    ways = {}
    try:
        compiled, _ = make_rhs(scn, law, rhs="c", max_evaluations=10**12)
        ways["compiled (ctypes)"] = compiled
    except (ValueError, RuntimeError) as exc:
        log(f"{name}: no compiled right-hand side ({exc})")
    ways["Python floats"] = PythonRHS(scn, law, 10**12)
    for fn in ways.values():
        fn.configure("tau", True, scn.plant.branch(0.0, 0.01) if scn.equations is None else (1.0,))

    def numpy_way():
        out = law.evaluate(1.0, X[: scn.plant.n], X[scn.plant.n :])
        return np.concatenate([scn.plant.dynamics(1.0, X[: scn.plant.n], out.u, 1.0), out.est_dot])

    calls = {label: (lambda fn=fn: fn(3.0, X)) for label, fn in ways.items()}
    calls["numpy (law.evaluate, 0-d arrays)"] = numpy_way
    print(f"### The right-hand side, one evaluation ({name})\n")
    print("| form | µs per evaluation |")
    print("|---|---:|")
    for label, call in calls.items():
        number = 20_000 if "numpy" not in label else 2_000
        per = min(timeit.repeat(call, number=number, repeat=5)) / number * 1e6
        print(f"| {label} | {per:.2f} |")
    print()
    print("| reference (cache off) | wall [s] (best of 3) | RHS evaluations | µs per evaluation, all included |")
    print("|---|---:|---:|---:|")
    import control  # noqa: F401 - imported once before the timing

    for rhs in ("c", "python"):
        try:
            best, ref = math.inf, None
            for _ in range(3):
                start = time.perf_counter()
                ref = simulate_reference(exp, rhs=rhs, cache=False)
                best = min(best, time.perf_counter() - start)
        except ValueError as exc:
            log(f"{name}: rhs {rhs}: {exc}")
            continue
        nfev = ref.stats["nfev"]
        print(f"| {rhs} right-hand side | {best:.3f} | {nfev} | {best / nfev * 1e6:.1f} |")
    print()


def _measures(exp, ref) -> tuple[np.ndarray, float]:
    return np.array([ref.norm_at(t) for _, t in exp.checkpoints]), float(np.max(np.abs(ref.data["u"])))


def _tight(exp):
    log(f"{exp.name}: tight reference (Python RHS, rtol 1e-12, atol 1e-16, τ-phase atol 1e-30)")
    start = time.perf_counter()
    tight = simulate_reference(exp, rhs="python", rtol=1e-12, atol=1e-16, atol_tau=1e-30, cache=False)
    return tight, time.perf_counter() - start


def accuracy(name: str, old_csv: Path | None) -> None:
    exp = experiment(name)
    tight, tight_wall = _tight(exp)
    tx, tu = _measures(exp, tight)
    rows = []
    for rhs in ("c", "python"):
        try:
            ref = simulate_reference(exp, rhs=rhs, cache=False)
        except ValueError:
            continue
        label = f"default reference, {rhs} right-hand side ({ref.stats['nfev']} evaluations)"
        rows.append((label, *_measures(exp, ref)))
    if old_csv is not None:
        from fmpy.util import read_csv

        from ptac_cosim.results.trajectory import Trajectory

        old = Trajectory(read_csv(str(old_csv)), engine="reference", experiment=exp)
        rows.append((f"old default reference ({old_csv.name})", *_measures(exp, old)))
    labels = [label for label, _ in exp.checkpoints]
    print(f"### Accuracy against a tight reference ({name})\n")
    print(
        f"Tight: Python right-hand side, rtol 1e-12, atol 1e-16, τ-phase atol 1e-30 ({tight.stats['nfev']} "
        f"evaluations, {tight_wall:.2f} s). Relative differences of ‖x‖₂ at the checkpoints and of max|u|.\n"
    )
    print("| reference | " + " | ".join(labels) + " | max\\|u\\| |")
    print("|---|" + "---:|" * (len(labels) + 1))
    print("| tight: ‖x‖₂ | " + " | ".join(f"{v:.6e}" for v in tx) + f" | {tu:.9g} |")
    for label, x, u in rows:
        diffs = np.abs(x - tx) / tx
        print(f"| {label} | " + " | ".join(f"{v:.1e}" for v in diffs) + f" | {abs(u - tu) / tu:.1e} |")
    print()


def sweep(name: str) -> None:
    exp = experiment(name)
    tight, _ = _tight(exp)
    tx, tu = _measures(exp, tight)
    print(f"### Solver settings against the tight reference ({name}, compiled right-hand side where there is one)\n")
    print(
        "| rtol | τ-phase atol | RHS evaluations | wall [s] | max rel. diff. of ‖x‖₂ (checkpoints) "
        "| rel. diff. of max\\|u\\| |"
    )
    print("|---:|---:|---:|---:|---:|---:|")
    for rtol in (1e-8, 1e-9, 1e-10, 1e-11, 1e-12):
        for atol_tau in (1e-30, 1e-24, 1e-20):
            start = time.perf_counter()
            ref = simulate_reference(exp, rtol=rtol, atol_tau=atol_tau, cache=False)
            wall = time.perf_counter() - start
            x, u = _measures(exp, ref)
            mark = " (default)" if (rtol, atol_tau) == (1e-10, 1e-30) else ""
            print(
                f"| {rtol:g}{mark} | {atol_tau:g} | {ref.stats['nfev']} | {wall:.2f} | "
                f"{np.max(np.abs(x - tx) / tx):.1e} | {abs(u - tu) / tu:.1e} |"
            )
    print()


class _MuFromT(PythonRHS):
    """The Python right-hand side with μ from t (T − t rounded), as the old reference had it."""

    def _law(self, t, rest, x, est):
        return super()._law(t, self.T - t, x, est)


def cause(name: str) -> None:
    import ptac_cosim.engines.reference as reference

    exp = experiment(name)
    T = exp.T
    print(f"### Why the old reference needed 201,570 evaluations ({name})\n")
    counts = {}
    for label, cls in (("μ from t (the old reference)", _MuFromT), ("μ from T − t = T e^(−τ) (now)", PythonRHS)):

        class Counting(cls):
            taus: list[float] = []

            def __call__(self, s, X):
                if self.clock == "tau":
                    self.taus.append(s)
                return super().__call__(s, X)

        original = reference.make_rhs

        def make(scn, law, *, rhs="auto", max_evaluations, cls=Counting):
            return cls(scn, law, max_evaluations), ""

        reference.make_rhs = make
        try:
            start = time.perf_counter()
            ref = simulate_reference(exp, cache=False)
            wall = time.perf_counter() - start
        finally:
            reference.make_rhs = original
        hist = np.histogram(Counting.taus, bins=np.arange(0.0, math.ceil(-math.log(exp.delta)) + 1.0))[0]
        counts[label] = (ref.stats["nfev"], wall, hist)
    units = len(next(iter(counts.values()))[2])
    print("| μ | RHS evaluations | wall [s] | " + " | ".join(f"τ ∈ [{k}, {k + 1})" for k in range(units)) + " |")
    print("|---|---:|---:|" + "---:|" * units)
    for label, (nfev, wall, hist) in counts.items():
        print(f"| {label} | {nfev} | {wall:.2f} | " + " | ".join(str(int(h)) for h in hist) + " |")
    t = -T * math.expm1(-20.5)
    print(
        f"\nAt τ = 20.5 (t = {t!r}), T − t computed from t is {T - t!r}, the remaining time itself "
        f"T e^(−τ) = {T * math.exp(-20.5)!r}: relative {abs((T - t) / (T * math.exp(-20.5)) - 1):.1e}; t's spacing "
        f"there, {np.spacing(t):.1e}, is {np.spacing(t) / (T * math.exp(-20.5)):.1e} of T − t, so μ = 1/(T − t) "
        "moves in steps of that size along τ.\n"
    )
    full = simulate_reference(exp, cache=False)
    sparse = simulate_reference(exp, cache=False, points_per_tau=0, points_t=0)
    print(
        f"The output grid: {full.stats['nfev']} evaluations with its {len(full.data)} points, {sparse.stats['nfev']} "
        f"with only its {len(sparse.data)} exact times (DOP853's dense output costs 3 evaluations a step that "
        f"holds an output point): {1 - sparse.stats['nfev'] / full.stats['nfev']:.0%} of the evaluations.\n"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="benchmark")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--fmu-dir", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--parts", default=",".join(PARTS))
    ap.add_argument("--old-csv", type=Path, help="the old reference's CSV of the scenario, for the accuracy table")
    args = ap.parse_args(argv)
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    if set(parts) - set(PARTS):
        ap.error(f"--parts: each must be one of {', '.join(PARTS)}")
    log(f"law cache: {default_cache_dir()}")
    print("## The fast reference (`benchmarks/reference_speed.py`)\n")
    if "commands" in parts:
        commands(args.scenario, args.repeat, args.fmu_dir.resolve())
    if "rhs" in parts:
        rhs_costs(args.scenario)
    if "accuracy" in parts:
        accuracy(args.scenario, args.old_csv)
    if "sweep" in parts:
        sweep(args.scenario)
    if "cause" in parts:
        cause(args.scenario)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

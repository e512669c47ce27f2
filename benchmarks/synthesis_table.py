"""Cost of Theorem 1 synthesis and of the generated law (Python and C), as a Markdown table.

For n = 1..6 (``--max-n``) and three regressor sets (q = 1, 1, 2) it prints, for the Python
module: the synthesis time, the number of emitted SSA assignments, the size of the module
(bytes and lines), the time to import (compile) it, and the cost of one ``evaluate`` call
(numpy) and one ``evaluate_point`` call (Python floats) at a scalar point (µs, ``timeit``);
for the C law unit (``emit_c``, the same graph printed as C): its synthesis time, the size of
``ptac_law.c``, the time ``cc -std=c99`` takes to compile it at -O1 and at -O2, and the cost of
one ``ptac_law_evaluate`` call at the same point, timed in C by a small harness compiled with
it (µs, best of 3 runs of an auto-ranged loop).

Where the law overflows at the sample point (numpy gives inf/nan, ``evaluate_point`` raises,
the C gives inf/nan) the cell says ``overflow`` instead of a time. A time marked ``¹`` is one where an
intermediate overflowed (numpy's ``evaluate`` raises under ``errstate`` over, invalid and
divide "raise"; the C raises FE_OVERFLOW, FE_INVALID or FE_DIVBYZERO) although every output
is finite: Python's float multiplication overflows to inf silently, so ``evaluate_point``
computes the same and is marked too.

Regressor sets:

* ``benchmark``: φ1 = x1, φ_i = 0 for i > 1 (the paper's Example 1, generalised to order n);
* ``squares``:   φ_i = x_i**2 for every i (every step has its own nonlinear regressor);
* ``q2``:        φ_i = [sin(x1)*x_i, x_i**2] (q = 2).

Each synthesis (Python, C) runs in a fresh child process; one that takes longer than
``--timeout`` seconds (default 300; it applies to each synthesis and to each compilation) is
stopped and reported as such. Progress goes to stderr.

Usage: ``python benchmarks/synthesis_table.py [--max-n 6] [--sets benchmark squares q2]
[--timeout 300]``
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import timeit
import types
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from ptac_cosim.synthesis import ControllerSpec
from ptac_cosim.synthesis.ccodegen import emit_c
from ptac_cosim.synthesis.codegen import emit_module

SETS = {
    "benchmark": lambda n: (("x1",),) + (("0",),) * (n - 1),
    "squares": lambda n: tuple((f"x{i}**2",) for i in range(1, n + 1)),
    "q2": lambda n: tuple((f"sin(x1)*x{i}", f"x{i}**2") for i in range(1, n + 1)),
}
API_DIR = Path(__file__).resolve().parents[1] / "ptac_cosim" / "fmus" / "native" / "c"
OVERFLOW = "overflow"
COLUMNS = (
    "regressors",
    "n",
    "q",
    "synthesis (s)",
    "assignments",
    "source (bytes)",
    "source (lines)",
    "import (ms)",
    "evaluate (µs)",
    "evaluate_point (µs)",
    "C synthesis (s)",
    "C source (bytes)",
    "cc -O1 (s)",
    "cc -O2 (s)",
    "C -O1 (µs)",
    "C -O2 (µs)",
)

# The sample point of the evaluation, in C: the same values as sample_args().
HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <fenv.h>
#include <math.h>
#include <stdio.h>
#include <time.h>

#include "ptac_law.h"

static double x[PTAC_N], th[PTAC_Q], mu[PTAC_MU_ORDER + 1], eps[PTAC_MU_ORDER + 1], k[PTAC_N];
static double G[PTAC_Q][PTAC_Q], z[PTAC_N], thd[PTAC_Q], ubar, gain, dhd, psi, wnwn;
static volatile double sink;

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void run(long count)
{
    long i;
    for (i = 0; i < count; i++) {
        ptac_law_evaluate(x, th, 0.1, mu, eps, k, (const double (*)[PTAC_Q])G, 0.01, z, &ubar, &gain, thd,
                          &dhd, &psi, &wnwn);
        sink = ubar;
    }
}

int main(void)
{
    int i, j, flags, finite = 1;
    long count = 1;
    double t, best = HUGE_VAL;
    for (i = 0; i < PTAC_N; i++) {
        x[i] = 0.1;
        k[i] = 6.0;
    }
    for (i = 0; i < PTAC_Q; i++)
        for (j = 0; j < PTAC_Q; j++)
            G[i][j] = i == j ? 0.01 : 0.0;
    for (i = 0; i < PTAC_Q; i++)
        th[i] = 0.2;
    for (j = 0; j <= PTAC_MU_ORDER; j++) {
        mu[j] = 1.0 / pow(1.0 - 0.5, j + 1);
        eps[j] = j == 0 ? 0.1 : 0.0;
    }
    feclearexcept(FE_ALL_EXCEPT);
    run(1);
    flags = fetestexcept(FE_DIVBYZERO | FE_INVALID | FE_OVERFLOW) != 0;
    for (i = 0; i < PTAC_N; i++)
        finite = finite && isfinite(z[i]);
    for (i = 0; i < PTAC_Q; i++)
        finite = finite && isfinite(thd[i]);
    finite = finite && isfinite(ubar) && isfinite(gain) && isfinite(dhd) && isfinite(psi) && isfinite(wnwn);
    for (;;) {
        t = now();
        run(count);
        t = now() - t;
        if (t >= 0.2)
            break;
        count *= 2;
    }
    for (i = 0; i < 3; i++) {
        t = now();
        run(count);
        t = now() - t;
        best = t < best ? t : best;
    }
    printf("%.17g %d %d\n", 1e6 * best / (double)count, flags, finite);
    return 0;
}
"""


def _child(phi: tuple[tuple[str, ...], ...], printer: str, conn: Connection) -> None:
    spec = ControllerSpec("strict-feedback", len(phi), phi)
    conn.send(emit_module(spec) if printer == "python" else emit_c(spec))
    conn.close()


def synthesise(phi: tuple[tuple[str, ...], ...], printer: str, timeout: float) -> tuple | None:
    """``emit_module`` (``printer`` "python") or ``emit_c`` ("c") of the regressors ``phi``,
    from a fresh child process (so neither synthesis profits from sympy caches the other
    filled), or None if it took longer than ``timeout``."""
    parent, child = mp.Pipe(duplex=False)
    process = mp.Process(target=_child, args=(phi, printer, child), daemon=True)
    process.start()
    child.close()
    try:
        return parent.recv() if parent.poll(timeout) else None
    finally:
        if process.is_alive():
            process.terminate()
        process.join()


def sample_args(n: int, q: int) -> tuple:
    """The scalar sample point of every evaluation (the harness builds the same in C)."""
    return (
        np.full(n, 0.1),
        np.full(q, 0.2),
        0.1,
        np.array([1.0 / (1.0 - 0.5) ** (j + 1) for j in range(n + 1)]),
        np.r_[0.1, np.zeros(n)],
        np.full(n, 6.0),
        0.01 * np.eye(q),
        0.01,
    )


def _best_us(call) -> float:
    timer = timeit.Timer(call)
    number, _ = timer.autorange()
    return 1e6 * min(timer.repeat(repeat=3, number=number)) / number


def evaluation_cost(source: str, n: int, q: int) -> tuple[float, float | None, float | None, bool]:
    """(import time in ms, µs per scalar ``evaluate``, µs per ``evaluate_point``, whether an
    intermediate overflowed); a cost is None where the law overflows at the sample point."""
    start = time.perf_counter()
    module = types.ModuleType("law_under_benchmark")
    exec(compile(source, "<generated law>", "exec"), module.__dict__)
    import_ms = 1e3 * (time.perf_counter() - start)
    args = sample_args(n, q)
    with np.errstate(all="ignore"):
        out = module.evaluate(*args)
    evaluate_us = None
    intermediate = False
    if all(np.all(np.isfinite(v)) for v in out.values()):
        evaluate_us = _best_us(lambda: module.evaluate(*args))
        try:
            with np.errstate(over="raise", invalid="raise", divide="raise"):
                module.evaluate(*args)
        except FloatingPointError:
            intermediate = True
    point_args = [a.tolist() if isinstance(a, np.ndarray) else a for a in args]
    try:
        values = module.evaluate_point(*point_args)
    except (ArithmeticError, ValueError):
        return import_ms, evaluate_us, None, intermediate
    flat = [u for v in values for u in (v if isinstance(v, list) else [v])]
    finite = all(math.isfinite(u) for u in flat)
    point_us = _best_us(lambda: module.evaluate_point(*point_args)) if finite else None
    return import_ms, evaluate_us, point_us, intermediate


def c_cost(header: str, source: str, opt: str, timeout: float) -> tuple[float | None, float | None, bool]:
    """(seconds ``cc -std=c99 <opt> -c ptac_law.c`` takes, µs per ``ptac_law_evaluate`` call at
    the sample point or None if an output is inf/nan, whether an FE flag was raised);
    (None, None, False) if the compilation was stopped."""
    cc = shutil.which("cc")
    if cc is None:
        raise RuntimeError("no C compiler (cc) on PATH")
    with tempfile.TemporaryDirectory(prefix="ptac_law_bench_") as tmp:
        d = Path(tmp)
        (d / "ptac_law.h").write_text(header)
        (d / "ptac_law.c").write_text(source)
        (d / "harness.c").write_text(HARNESS)
        flags = ["-std=c99", opt, "-I", str(API_DIR), "-I", str(d)]
        start = time.perf_counter()
        try:
            subprocess.run(
                [cc, *flags, "-c", str(d / "ptac_law.c"), "-o", str(d / "law.o")], check=True, timeout=timeout
            )
        except subprocess.TimeoutExpired:
            return None, None, False
        seconds = time.perf_counter() - start
        exe = d / "harness"
        subprocess.run([cc, *flags, str(d / "harness.c"), str(d / "law.o"), "-o", str(exe), "-lm"], check=True)
        fields = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()
        us, raised, finite = float(fields[0]), fields[1] == "1", fields[2] == "1"
        return seconds, (us if finite else None), raised


def _cost(value: float | None, digits: int = 1, intermediate: bool = False) -> str:
    if value is None:
        return OVERFLOW
    return f"{value:.{digits}f}" + ("¹" if intermediate else "")


def row(name: str, n: int, q: int, python: tuple | None, c: tuple | None, timeout: float) -> str:
    """One Markdown row (``> timeout (stopped)`` where a stage did not finish)."""
    stopped = f"> {timeout:.0f} (stopped)"
    cells: list[str] = [name, str(n), str(q)]
    if python is None:
        return "| " + " | ".join(cells + [stopped] + [""] * (len(COLUMNS) - 4)) + " |"
    source, stats = python
    import_ms, evaluate_us, point_us, intermediate = evaluation_cost(source, n, q)
    cells += [f"{stats.seconds:.3f}", str(stats.assignments), str(stats.source_bytes), str(stats.source_lines)]
    cells += [f"{import_ms:.1f}", _cost(evaluate_us, 1, intermediate), _cost(point_us, 1, intermediate)]
    if c is None:
        return "| " + " | ".join(cells + [stopped, "", "", "", "", ""]) + " |"
    header, csource, cstats = c
    cells += [f"{cstats.seconds:.3f}", str(cstats.source_bytes)]
    results = {}
    for opt in ("-O1", "-O2"):
        print(f"  cc {opt} ...", file=sys.stderr, flush=True)
        results[opt] = c_cost(header, csource, opt, timeout)
    for opt in ("-O1", "-O2"):
        seconds = results[opt][0]
        cells.append(stopped if seconds is None else f"{seconds:.2f}")
    for opt in ("-O1", "-O2"):
        seconds, us, raised = results[opt]
        cells.append("" if seconds is None else _cost(us, 2, raised))
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-n", type=int, default=6)
    parser.add_argument("--sets", nargs="+", choices=sorted(SETS), default=list(SETS), help="regressor sets")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds per synthesis or compilation")
    args = parser.parse_args(argv)
    cc_version = subprocess.run(["cc", "--version"], capture_output=True, text=True).stdout.splitlines()[:1]
    print("## Theorem 1 synthesis cost (`benchmarks/synthesis_table.py`)\n")
    print(f"Python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, ", end="")
    print(f"{' '.join(cc_version) or 'cc'}, {os.cpu_count()} logical cores (shared).")
    print("Regressors: benchmark = (x1, 0, ..., 0); squares = (x1**2, ..., xn**2);")
    print("q2 = ([sin(x1)*xi, xi**2])_i. Evaluation: one scalar point, best of 3 timed runs;")
    print("`overflow`: the law gives inf/nan at that point (evaluate_point raises). C: `ptac_law.c`")
    print("from `emit_c`, compiled by `cc -std=c99 -O1|-O2 -c`, timed in C by a harness.")
    print("¹ an intermediate overflows to inf at that point (numpy raises under errstate, the C")
    print("raises FE_OVERFLOW) although the outputs are finite.\n")
    print("| " + " | ".join(COLUMNS) + " |")
    print("|" + "---|" * len(COLUMNS))
    for name in args.sets:
        make = SETS[name]
        for n in range(1, args.max_n + 1):
            phi = make(n)
            q = len(phi[0])
            print(f"synthesising {name} n={n} ...", file=sys.stderr, flush=True)
            python = synthesise(phi, "python", args.timeout)
            print(f"synthesising {name} n={n} in C ...", file=sys.stderr, flush=True)
            c = synthesise(phi, "c", args.timeout)
            print(row(name, n, q, python, c, args.timeout), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

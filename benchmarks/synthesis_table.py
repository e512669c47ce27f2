"""Cost of Theorem 1 synthesis and of the generated law, as a Markdown table.

For n = 1..6 and three regressor sets (q = 1, 1, 2) it prints the synthesis time, the number of
emitted SSA assignments, the size of the emitted module (bytes and lines), the time to import
(compile) it, and the cost of one ``evaluate`` call at a scalar point (µs, ``timeit``).

Regressor sets:

* ``benchmark``: φ1 = x1, φ_i = 0 for i > 1 (the paper's Example 1, generalised to order n);
* ``squares``:   φ_i = x_i**2 for every i (every step has its own nonlinear regressor);
* ``q2``:        φ_i = [sin(x1)*x_i, x_i**2] (q = 2).

Each synthesis runs in a child process; one that takes longer than ``--timeout`` seconds
(default 300) is stopped and reported as such. Progress goes to stderr.

Usage: ``python benchmarks/synthesis_table.py [--max-n 6] [--timeout 300]``
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import platform
import sys
import time
import timeit
import types
from multiprocessing.connection import Connection

import numpy as np

from ptac_cosim.synthesis import ControllerSpec
from ptac_cosim.synthesis.codegen import emit_module

SETS = {
    "benchmark": lambda n: (("x1",),) + (("0",),) * (n - 1),
    "squares": lambda n: tuple((f"x{i}**2",) for i in range(1, n + 1)),
    "q2": lambda n: tuple((f"sin(x1)*x{i}", f"x{i}**2") for i in range(1, n + 1)),
}


def _child(phi: tuple[tuple[str, ...], ...], conn: Connection) -> None:
    source, stats = emit_module(ControllerSpec("strict-feedback", len(phi), phi))
    conn.send((source, stats))
    conn.close()


def synthesise(phi: tuple[tuple[str, ...], ...], timeout: float):
    """(source, stats) from a child process, or None if it took longer than ``timeout``."""
    parent, child = mp.Pipe(duplex=False)
    process = mp.Process(target=_child, args=(phi, child), daemon=True)
    process.start()
    child.close()
    try:
        if not parent.poll(timeout):
            return None
        return parent.recv()
    finally:
        if process.is_alive():
            process.terminate()
        process.join()


def evaluation_cost(source: str, n: int, q: int) -> tuple[float, float]:
    """(import time in ms, µs per scalar ``evaluate`` call)."""
    start = time.perf_counter()
    module = types.ModuleType("law_under_benchmark")
    exec(compile(source, "<generated law>", "exec"), module.__dict__)
    import_ms = 1e3 * (time.perf_counter() - start)
    args = (
        np.full(n, 0.1),
        np.full(q, 0.2),
        0.1,
        np.array([1.0 / (1.0 - 0.5) ** (j + 1) for j in range(n + 1)]),
        np.r_[0.1, np.zeros(n)],
        np.full(n, 6.0),
        0.01 * np.eye(q),
        0.01,
    )
    out = module.evaluate(*args)
    assert all(np.all(np.isfinite(v)) for v in out.values())
    timer = timeit.Timer(lambda: module.evaluate(*args))
    number, _ = timer.autorange()
    best = min(timer.repeat(repeat=3, number=number)) / number
    return import_ms, 1e6 * best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-n", type=int, default=6)
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds per synthesis")
    args = parser.parse_args(argv)
    print("## Theorem 1 synthesis cost (`benchmarks/synthesis_table.py`)\n")
    print(f"Python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}.")
    print("Regressors: benchmark = (x1, 0, ..., 0); squares = (x1**2, ..., xn**2);")
    print("q2 = ([sin(x1)*xi, xi**2])_i. Evaluation: one scalar point, best of 3 timeit runs.\n")
    print("| regressors | n | q | synthesis (s) | assignments | source (bytes) | source (lines) |", end="")
    print(" import (ms) | evaluate (µs) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, make in SETS.items():
        for n in range(1, args.max_n + 1):
            phi = make(n)
            q = len(phi[0])
            print(f"synthesising {name} n={n} ...", file=sys.stderr, flush=True)
            result = synthesise(phi, args.timeout)
            if result is None:
                print(f"| {name} | {n} | {q} | > {args.timeout:.0f} (stopped) | | | | | |", flush=True)
                continue
            source, stats = result
            import_ms, eval_us = evaluation_cost(source, n, q)
            print(
                f"| {name} | {n} | {q} | {stats.seconds:.3f} | {stats.assignments} | "
                f"{stats.source_bytes} | {stats.source_lines} | {import_ms:.1f} | {eval_us:.1f} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

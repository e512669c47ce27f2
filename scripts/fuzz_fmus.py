"""Long-run fuzzing of the FMUs: N random FMI call sequences across the four FMUs.

Each sequence is drawn from the grammar of ``tests/fuzz_harness.py`` with a
:class:`random.Random` seeded from (seed, index), so a run is reproducible and sequence i is
the same whatever the number of workers. Sequence i goes to FMU ``MODELS[i % 4]``; the
sequences are played in chunks of one FMU each by worker subprocesses (one FMU model per
process), ``--workers`` at a time. Progress (rate, ETA) goes to stderr; the counts to stdout:
sequences, calls, statuses, refusals by kind (Discard vs Error) and by rule and variable,
crashes (a worker exit status ≠ 0, a hang, a Fatal), non-finite outputs and other property
violations.

``--backend native`` fuzzes the self-contained C FMUs of the native target instead of the
pythonfmu ones, with the same sequences (the grammar follows each FMU's model description) and
the same checks (where the back ends differ by design, see ``tests/fuzz_harness.py``); the
counts then add the native calls that logged an Error yet returned fmi2OK. ``--backend native3``
fuzzes the native FMI 3.0 FMUs (instantiated with ``earlyReturnAllowed``) the same way.

Exit status 1 if any crash or non-finite output occurred (with ``--strict``, also on any other
violation or harness error).

Examples
--------
``python scripts/fuzz_fmus.py``                       (10,000 sequences, seed 0, 2 workers)
``python scripts/fuzz_fmus.py -n 200 --seed 7 --models WingRock``
``python scripts/fuzz_fmus.py --backend native --sequences 10000``
``python scripts/fuzz_fmus.py --backend native3 --sequences 10000``
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from fuzz_harness import BACKENDS, MODELS, RandomChooser, Worker, generate, prepare  # noqa: E402


def sequence(seed: int, index: int, info, max_ops: int) -> list[list]:
    """Sequence ``index`` of the run with ``seed`` (independent of chunking and workers)."""
    return generate(RandomChooser(random.Random(f"ptac-fuzz:{seed}:{index}")), info, max_ops=max_ops)


class Tally:
    """The counts of a run (thread-safe :meth:`add`)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.sequences = 0
        self.ops = 0
        self.calls = 0
        self.statuses: Counter = Counter()
        self.refusal_kinds: Counter = Counter()
        self.by_rule: Counter = Counter()
        self.by_var: Counter = Counter()
        self.per_model: Counter = Counter()
        self.crashes: list[dict] = []
        self.fatal = 0
        self.nonfinite: list[str] = []
        self.violations: list[str] = []
        self.harness_errors: list[str] = []
        self.ok_with_error: Counter = Counter()
        self.seconds = 0.0

    def add(self, report: dict) -> None:
        """Count one report (or crash record) of a worker."""
        with self.lock:
            self.sequences += 1
            self.per_model[report.get("model")] += 1
            if "crash" in report:
                crash = report["crash"]
                self.crashes.append(
                    {
                        "id": report.get("id"),
                        "model": report.get("model"),
                        "kind": crash["kind"],
                        "returncode": crash["returncode"],
                        "stderr": crash["stderr"][-1500:],
                    }
                )
                return
            self.ops += report.get("ops", 0)
            self.calls += report.get("calls", 0)
            self.seconds += report.get("seconds", 0.0)
            self.statuses.update(report.get("statuses", {}))
            self.ok_with_error.update(report.get("ok_with_error", {}))
            if report.get("fatal"):
                self.fatal += 1
            for r in report.get("refusals", []):
                self.refusal_kinds[r["kind"]] += 1
                self.by_rule[(r["kind"], r["rule"], r["detail"])] += 1
                self.by_var[(r["kind"], report["model"], r["var"])] += 1
            tag = f"[{report.get('model')} #{report.get('id')}] "
            for v in report.get("violations", []):
                (self.nonfinite if "non-finite output" in v else self.violations).append(tag + v)
            if report.get("harness_error"):
                self.harness_errors.append(tag + report["harness_error"])

    def failed(self, strict: bool = False) -> bool:
        """Whether the run failed: a crash or a non-finite output (with ``strict``, any violation)."""
        if self.crashes or self.fatal or self.nonfinite:
            return True
        return strict and bool(self.violations or self.harness_errors)

    def summary(self, wall: float, top: int) -> str:
        """The counts, as printed at the end of a run."""
        models = ", ".join(f"{m} {n}" for m, n in sorted(self.per_model.items()))
        statuses = ", ".join(f"{k} {self.statuses.get(k, 0)}" for k in ("OK", "Warning", "Discard", "Error", "Fatal"))
        kinds = self.refusal_kinds
        rate = self.sequences / wall if wall > 0 else 0.0
        lines = [
            f"sequences            {self.sequences}  ({models})",
            f"FMI calls            {self.calls}  ({self.ops} sequence steps; the rest are the output reads and checks)",
            f"statuses             {statuses}",
            f"refusals             {sum(kinds.values())}  (Discard {kinds.get('Discard', 0)},"
            f" Error {kinds.get('Error', 0)}; logged Errors, by the status of the call)",
            f"crashes              {len(self.crashes) + self.fatal}  (worker exit != 0 or hang {len(self.crashes)},"
            f" fmi2Fatal {self.fatal})",
            f"non-finite outputs   {len(self.nonfinite)}",
            f"other violations     {len(self.violations)}",
            f"harness errors       {len(self.harness_errors)}",
            f"OK with an Error     {sum(self.ok_with_error.values())}  (native: refusals logged as Error by a call"
            " that returned fmi2OK)",
            f"wall time            {wall:.1f} s  ({rate:.1f} sequences/s; {self.seconds:.1f} s inside the workers)",
            "",
            "refusals by kind, rule (numbers as #):",
        ]
        for (kind, rule, detail), n in sorted(self.by_rule.items(), key=lambda kv: (-kv[1], kv[0]))[:top]:
            lines.append(f"  {n:8d}  {kind:<7} {rule:<22} {detail[:90]}")
        lines.append("refusals by kind, FMU, variable (or call):")
        for (kind, model, var), n in sorted(self.by_var.items(), key=lambda kv: (-kv[1], kv[0]))[:top]:
            lines.append(f"  {n:8d}  {kind:<7} {model:<20} {var}")
        if self.ok_with_error:
            lines.append("native calls that logged an Error yet returned fmi2OK, by rule:")
            for rule, n in self.ok_with_error.most_common(top):
                lines.append(f"  {n:8d}  {rule[:100]}")
        for title, items in (
            ("crashes", [json.dumps(c) for c in self.crashes]),
            ("non-finite outputs", self.nonfinite),
            ("violations", self.violations),
            ("harness errors", self.harness_errors),
        ):
            if items:
                lines.append(f"{title} (first {min(len(items), top)} of {len(items)}):")
                lines += [f"  {item[:2000]}" for item in items[:top]]
        return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-n", "--sequences", type=int, default=10_000, help="number of sequences (default 10000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the run (default 0)")
    parser.add_argument("--workers", type=int, default=2, help="worker subprocesses at a time (default 2)")
    parser.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS, help="FMUs to fuzz")
    parser.add_argument("--chunk", type=int, default=250, help="sequences per worker process (default 250)")
    parser.add_argument("--max-ops", type=int, default=30, help="calls after initialisation, at most (default 30)")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds a sequence may take (default 120)")
    parser.add_argument("--build-dir", type=Path, help="where the FMUs are built and extracted (default: a temp dir)")
    parser.add_argument("--json", type=Path, help="also write the counts and findings as JSON here")
    parser.add_argument("--top", type=int, default=25, help="lines of each table and list (default 25)")
    parser.add_argument("--strict", action="store_true", help="exit status 1 on any violation, not only crashes")
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="pythonfmu",
        help="the FMUs to fuzz: pythonfmu (default), native, or native3 (the native FMI 3.0 FMUs)",
    )
    args = parser.parse_args(argv)

    wall = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="ptac_fuzz_") as tmp:
        root = args.build_dir or Path(tmp)
        fmu_dir, unzip_dir, infos = prepare(root, args.models, args.backend)
        models = list(args.models)
        by_model: dict[str, list[int]] = {m: [] for m in models}
        for i in range(args.sequences):
            by_model[models[i % len(models)]].append(i)
        chunks = [(m, ids[k : k + args.chunk]) for m, ids in by_model.items() for k in range(0, len(ids), args.chunk)]
        chunks.sort(key=lambda c: c[1][0])
        tally = Tally()
        pending = list(reversed(chunks))
        lock = threading.Lock()

        def work() -> None:
            while True:
                with lock:
                    if not pending:
                        return
                    model, ids = pending.pop()
                worker = Worker(fmu_dir, unzip_dir, timeout=args.timeout, backend=args.backend)
                for i in ids:
                    job = {"id": i, "model": model, "ops": sequence(args.seed, i, infos[model], args.max_ops)}
                    tally.add(worker.run(job))
                rc = worker.close()
                if rc != 0:
                    with tally.lock:
                        tally.crashes.append(
                            {
                                "id": ids[-1],
                                "model": model,
                                "kind": "exit at close",
                                "returncode": rc,
                                "stderr": worker.stderr_tail()[-1500:],
                            }
                        )

        threads = [threading.Thread(target=work, daemon=True) for _ in range(max(1, args.workers))]
        for t in threads:
            t.start()
        last = 0.0
        while any(t.is_alive() for t in threads):
            time.sleep(0.2)
            now = time.perf_counter()
            if now - last >= 2.0 or not any(t.is_alive() for t in threads):
                last = now
                done, elapsed = tally.sequences, now - wall
                rate = done / elapsed if elapsed > 0 else 0.0
                eta = (args.sequences - done) / rate if rate > 0 else float("inf")
                bad = len(tally.crashes) + tally.fatal + len(tally.nonfinite) + len(tally.violations)
                print(
                    f"\r{done}/{args.sequences} sequences  {rate:6.1f}/s  ETA {eta:6.0f} s  problems {bad}",
                    end="",
                    file=sys.stderr,
                    flush=True,
                )
        print(file=sys.stderr)
        wall = time.perf_counter() - wall
    backend = f" --backend {args.backend}" if args.backend != "pythonfmu" else ""
    print(f"python scripts/fuzz_fmus.py -n {args.sequences} --seed {args.seed} --workers {args.workers}{backend}")
    print(tally.summary(wall, args.top))
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "sequences": tally.sequences,
                    "calls": tally.calls,
                    "statuses": dict(tally.statuses),
                    "refusals": dict(tally.refusal_kinds),
                    "refusals_by_rule": [[*k, n] for k, n in tally.by_rule.most_common()],
                    "refusals_by_variable": [[*k, n] for k, n in tally.by_var.most_common()],
                    "crashes": tally.crashes,
                    "fatal": tally.fatal,
                    "nonfinite_outputs": tally.nonfinite,
                    "violations": tally.violations,
                    "harness_errors": tally.harness_errors,
                    "ok_with_error": dict(tally.ok_with_error),
                    "backend": args.backend,
                    "wall_seconds": wall,
                },
                indent=1,
            )
        )
    return 1 if tally.failed(args.strict) else 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Run the performance suite (issue 5) and write its tables, with date and machine, to RESULTS.md.

Runs every benchmark script behind one of the issue's figures, each as a subprocess of this
interpreter from the repository root, captures its stdout (Markdown) and writes one file:

* ``steps_to_T.py`` — communication steps to T(1 − δ): τ-uniform, hinted, fixed step;
* ``wall_time.py`` — co-simulation vs python-control reference vs solve_ivp, with accuracy;
* ``fmu_step_cost.py`` — controller FMU step cost vs a trivial pythonfmu FMU;
* ``synthesis_table.py --max-n 6`` — Theorem 1 synthesis cost for n = 1..6;
* ``campaign_throughput.py`` — campaign runs/s, 1 and 2 workers (skipped if the script is absent);
* ``discretisation.py`` — the step-aware and the emulated law on the nominal runs, against the
  continuous reference, and what the step prediction costs;
* ``fixed_step_guard.py`` — both laws in a fixed-step importer, guard on and off.

The output starts with the date (UTC), the git commit, the machine (``platform.platform()``,
CPU model from ``/proc/cpuinfo``, core count, RAM from ``/proc/meminfo``) and the versions of
Python, numpy, scipy, fmpy, pythonfmu and python-control; then a summary (status and wall time
per script) and, per script, a section with its command, wall time and output (its headings
moved one level down). A script that fails or runs past ``--timeout`` gets its exit status and
the tail of its stderr in its section; the others still run.

``--quick`` runs each script with fewer repetitions where it has an option for that: ``--quick``
itself if a script offers it, else ``wall_time.py --repeat 1``, ``fmu_step_cost.py --steps
500``, ``campaign_throughput.py --runs 40``, ``steps_to_T.py --budget 20`` (its fixed-step
search's wall budget per cell); an option is passed only if the script's ``--help`` lists it.
Every script's stderr (its progress) is passed through to stderr, each line prefixed by the
script's name.

Usage::

    python benchmarks/run_all.py [--only NAME ...] [--keep NAME ...] [--out benchmarks/RESULTS.md] [--quick]
                                 [--timeout 3600]

``--keep NAME`` runs NAME not again but copies its section — command, date-independent wall time
and output — from the existing ``--out`` (a long script, e.g. ``synthesis_table`` to n = 8, run
once on its own), marked "kept from the previous run" in the summary.

NAME is a script's name with or without ``.py`` (``wall_time``, ``steps_to_T``, ...).
"""

from __future__ import annotations

import argparse
import collections
import datetime
import importlib.metadata
import math
import os
import platform
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: (script, fixed arguments, the options that make it quicker, in order of preference).
SCRIPTS: tuple[tuple[str, tuple[str, ...], tuple[tuple[str, ...], ...]], ...] = (
    ("steps_to_T", (), (("--quick",), ("--budget", "20"))),
    ("wall_time", (), (("--quick",), ("--repeat", "1"))),
    ("fmu_step_cost", (), (("--quick",), ("--steps", "500"))),
    ("synthesis_table", ("--max-n", "6"), (("--quick",),)),
    ("campaign_throughput", (), (("--quick",), ("--runs", "40"))),
    ("discretisation", (), (("--quick",), ("--draws", "20"))),
    ("fixed_step_guard", (), (("--quick",), ("--divisions", "100,1000"))),
)
PACKAGES = ("numpy", "scipy", "fmpy", "pythonfmu", "control", "ptac-cosim")


def log(msg: str) -> None:
    print(f"[run_all] {msg}", file=sys.stderr, flush=True)


@dataclass
class Outcome:
    name: str
    command: list[str]
    status: str = "not run"
    returncode: int | None = None
    wall: float = 0.0
    stdout: str = ""
    stderr_tail: list[str] = field(default_factory=list)


def machine() -> list[tuple[str, str]]:
    """(label, value) rows describing this machine and the software versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    ram = "unknown"
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                ram = f"{int(line.split()[1]) / 1024**2:.1f} GiB"
                break
    except (OSError, ValueError, IndexError):
        pass
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    cores = f"{os.cpu_count()} logical" + (f" ({affinity} usable)" if affinity and affinity != os.cpu_count() else "")
    rows = [
        ("platform", platform.platform()),
        ("CPU", cpu),
        ("cores", cores),
        ("RAM", ram),
        ("Python", f"{platform.python_version()} ({sys.executable})"),
    ]
    for pkg in PACKAGES:
        try:
            rows.append((pkg, importlib.metadata.version(pkg)))
        except importlib.metadata.PackageNotFoundError:
            rows.append((pkg, "not installed"))
    return rows


def git_description() -> str:
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return f"{sha}" + (" with uncommitted changes" if dirty else "")


def script_help(path: Path) -> str:
    try:
        res = subprocess.run(
            [sys.executable, str(path), "--help"], cwd=ROOT, capture_output=True, text=True, timeout=120
        )
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return res.stdout


def quick_args(path: Path, candidates: tuple[tuple[str, ...], ...]) -> list[str]:
    """The first candidate option group whose option the script's --help lists."""
    text = script_help(path)
    for group in candidates:
        if re.search(rf"(?<![\w-]){re.escape(group[0])}(?![\w-])", text):
            return list(group)
    return []


def run_script(name: str, command: list[str], timeout: float) -> Outcome:
    out = Outcome(name=name, command=command)
    tail: collections.deque[str] = collections.deque(maxlen=25)
    start = time.perf_counter()
    proc = subprocess.Popen(
        command,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: a timeout stops the script and its children
    )

    def forward() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            tail.append(line.rstrip("\n"))
            sys.stderr.write(f"[{name}] {line}")
            sys.stderr.flush()

    reader = threading.Thread(target=forward, daemon=True)
    reader.start()
    chunks: list[str] = []

    def collect() -> None:
        assert proc.stdout is not None
        chunks.append(proc.stdout.read())

    collector = threading.Thread(target=collect, daemon=True)
    collector.start()
    try:
        proc.wait(timeout=timeout)
        out.status = "ok" if proc.returncode == 0 else "failed"
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        out.status = f"stopped after {timeout:g} s"
    collector.join(timeout=10)
    reader.join(timeout=10)
    out.wall = time.perf_counter() - start
    out.returncode = proc.returncode
    out.stdout = "".join(chunks)
    out.stderr_tail = list(tail)
    return out


def demote_headings(text: str) -> str:
    """Move Markdown headings one level down (a script's ``##`` becomes ``###``)."""
    return "\n".join(("#" + line) if line.startswith("#") else line for line in text.splitlines())


def _display(command: list[str]) -> str:
    shown = []
    for i, c in enumerate(command):
        if i == 0:
            shown.append("python")
        elif c.startswith(str(ROOT) + os.sep):
            shown.append(str(Path(c).relative_to(ROOT)))
        else:
            shown.append(c)
    return " ".join(shown)


def previous_sections(path: Path) -> dict[str, str]:
    """The per-script sections of an earlier results file (``## `name.py``` to the next one)."""
    if not path.is_file():
        return {}
    sections: dict[str, str] = {}
    name = None
    for line in path.read_text().splitlines():
        m = re.fullmatch(r"## `(\w+)\.py`", line)
        if m:
            name = m.group(1)
            sections[name] = ""
        elif line.startswith("## "):
            name = None
        elif name is not None:
            sections[name] += line + "\n"
    return sections


def kept_outcome(name: str, section: str) -> Outcome:
    """An :class:`Outcome` standing for a section kept from an earlier file (``--keep``)."""
    m = re.search(r"Wall time ([0-9.]+) s", section)
    out = Outcome(name=name, command=[], status="kept from the previous run")
    out.wall = float(m.group(1)) if m else math.nan
    out.stdout = section
    return out


def write_results(path: Path, outcomes: list[Outcome], argv: list[str], started: datetime.datetime) -> None:
    lines = [
        "# ptac-cosim performance suite — results",
        "",
        f"Written by `python benchmarks/run_all.py{' ' + ' '.join(argv) if argv else ''}` on "
        f"{started.strftime('%Y-%m-%d %H:%M UTC')}, commit {git_description()}.",
        "",
        "## Machine",
        "",
        "| | |",
        "|---|---|",
        *(f"| {k} | {v} |" for k, v in machine()),
        "",
        "## Summary",
        "",
        "| script | status | wall time [s] |",
        "|---|---|---:|",
        *(f"| `{o.name}.py` | {o.status} | {o.wall:.1f} |" for o in outcomes),
        "",
    ]
    for o in outcomes:
        lines += [f"## `{o.name}.py`", ""]
        if o.status.startswith("kept"):
            lines += [o.stdout.strip("\n"), ""]
            continue
        if o.status == "not run":
            lines += ["Not run: the script is not in `benchmarks/`.", ""]
            continue
        lines += [
            "```",
            _display(o.command),
            "```",
            "",
            f"Wall time {o.wall:.1f} s, exit status {o.returncode}"
            + ("" if o.status == "ok" else f" ({o.status})")
            + ".",
            "",
        ]
        if o.stdout.strip():
            lines += [demote_headings(o.stdout.strip()), ""]
        if o.status != "ok":
            lines += ["Last lines of its stderr:", "", "```", *o.stderr_tail, "```", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    names = [s[0] for s in SCRIPTS]
    ap.add_argument("--only", nargs="+", metavar="NAME", help=f"run only these ({', '.join(names)})")
    ap.add_argument("--out", type=Path, default=HERE / "RESULTS.md", help="output file (default benchmarks/RESULTS.md)")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions where a script has an option for it")
    ap.add_argument(
        "--timeout", type=float, default=3600.0, help="stop a script after this many seconds (default 3600)"
    )
    ap.add_argument(
        "--keep",
        nargs="+",
        metavar="NAME",
        default=[],
        help="do not run these: copy their sections (with their own command and wall time) from the existing --out",
    )
    raw = sys.argv[1:] if argv is None else argv
    args = ap.parse_args(raw)
    keep = {n.removesuffix(".py") for n in args.keep}
    previous = previous_sections(args.out)
    missing = sorted(keep - set(previous))
    if missing:
        ap.error(f"--keep: no section for {', '.join(missing)} in {args.out}")
    only = None
    if args.only:
        only = {n.removesuffix(".py") for n in args.only}
        unknown = sorted(only - set(names))
        if unknown:
            ap.error(f"--only: unknown script(s) {', '.join(unknown)} (known: {', '.join(names)})")
    started = datetime.datetime.now(datetime.UTC)
    outcomes = []
    for name, fixed, quick in SCRIPTS:
        if only is not None and name not in only:
            continue
        if name in keep:
            log(f"{name}.py: kept from {args.out}")
            outcomes.append(kept_outcome(name, previous[name]))
            continue
        path = HERE / f"{name}.py"
        if not path.is_file():
            log(f"{name}.py: not present, skipped")
            outcomes.append(Outcome(name=name, command=[]))
            continue
        command = [sys.executable, str(path), *fixed]
        if args.quick:
            command += quick_args(path, quick)
        log(f"running {_display(command)}")
        o = run_script(name, command, args.timeout)
        log(f"{name}.py: {o.status} in {o.wall:.1f} s")
        outcomes.append(o)
    write_results(args.out, outcomes, raw, started)
    log(f"wrote {args.out}")
    return 0 if all(o.status in ("ok", "not run") or o.status.startswith("kept") for o in outcomes) else 1


if __name__ == "__main__":
    raise SystemExit(main())

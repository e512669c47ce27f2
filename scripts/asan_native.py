"""The native FMUs' C code under AddressSanitizer and UndefinedBehaviorSanitizer.

Builds the four native FMUs (``ptac_cosim.fmus.build``, ``backend="native"``), then recompiles
each one's shared library from the C sources the FMU ships (``sources/``, the files its model
description lists in ``<SourceFiles>``) with

    cc -std=c99 -ffp-contract=off -shared -fPIC -g -O1 -fno-omit-frame-pointer \
       -fsanitize=address,undefined -fno-sanitize-recover=all

into the unzipped copy's ``binaries/linux64/`` (the ``.fmu`` files stay as built), compiles the
C test host ``tests/c/ptac_host.c`` with the same sanitizers, and runs

1. the closed loop of each scenario in the host (wing rock, benchmark), with LeakSanitizer on:
   the FMUs must free everything they allocate;
2. the host's fuzzer on each scenario's controller and plant (``--sequences`` in all): random
   fmi2 calls, odd and non-finite values, NaN inputs, unknown value references, calls in the
   wrong state, FMU states saved / restored / freed, serialized and deserialized with garbled,
   truncated, extended and random bytes (half of them with the checksum rewritten, so that the
   garbage reaches the state checks);
3. the Python fuzz harness (``tests/fuzz_harness.py``, the grammar and the oracle of
   ``scripts/fuzz_fmus.py``) over the sanitized libraries, in worker processes with the ASan
   runtime preloaded (``LD_PRELOAD``; leak detection off there: the interpreter's own
   allocations are not the FMUs').

The same for the FMI 3.0 builds (``--fmi-version 3``; the default ``both`` runs FMI 2.0, then
3.0): the FMUs built with ``fmi_version=3``, their sources as ``sources/buildDescription.xml``
lists them, compiled into ``binaries/x86_64-linux/``; the FMI 3.0 host ``tests/c/ptac_host3.c``
runs each closed loop twice (the τ grid, and a fixed step of T/100 with early return) and its
fuzzer (instances with and without ``earlyReturnAllowed``); the harness plays ``native3``.

Any sanitizer report (``ERROR: AddressSanitizer``, ``ERROR: LeakSanitizer``, ``runtime
error:``), crash, Fatal status or non-finite output fails the run: exit status 1, the reports
printed. To repeat it::

    python scripts/asan_native.py                          # per FMI version: 10,000 host, 1,000 harness sequences
    python scripts/asan_native.py --fmi-version 3 --sequences 20000 --harness-sequences 2000 --seed 3
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "scripts"))

from fuzz_fmus import Tally, sequence  # noqa: E402
from fuzz_harness import MODELS, Worker, prepare  # noqa: E402
from native_host import (  # noqa: E402
    HOST3_SOURCE,
    HOST_SOURCE,
    compile_host,
    fmi_include_dir,
    host_config,
    loop_settings,
    run_host,
)

SANITIZE = ("-g", "-O1", "-fno-omit-frame-pointer", "-fsanitize=address,undefined", "-fno-sanitize-recover=all")
#: scenario -> (controller model, plant model)
PAIRS = {"wing-rock": ("WingRockController", "WingRock"), "benchmark": ("BenchmarkController", "Benchmark")}
REPORT = re.compile(r"ERROR: (?:Address|Leak)Sanitizer|runtime error:|SUMMARY: \w+Sanitizer")
ASAN_OPTIONS = "halt_on_error=1:abort_on_error=0:detect_stack_use_after_return=1:strict_string_checks=1"
UBSAN_OPTIONS = "print_stacktrace=1:halt_on_error=1"


#: Per FMI version: the fuzz harness's backend, the binaries folder, the host's source.
VERSIONS = {2: ("native", "linux64", HOST_SOURCE), 3: ("native3", "x86_64-linux", HOST3_SOURCE)}


def source_files(unzipped: Path) -> list[Path]:
    """The C files an importer compiles: FMI 2.0's ``<SourceFiles>`` in the model description, or
    FMI 3.0's ``sources/buildDescription.xml``."""
    import xml.etree.ElementTree as ET

    build = unzipped / "sources" / "buildDescription.xml"
    if build.is_file():
        names = [f.get("name", "") for f in ET.parse(build).getroot().iter("SourceFile")]
    else:
        root = ET.parse(unzipped / "modelDescription.xml").getroot()
        names = [f.get("name", "") for f in root.findall("./CoSimulation/SourceFiles/File")]
    if not names:
        raise SystemExit(f"{unzipped.name}: no source files listed (<SourceFiles> or buildDescription.xml)")
    return [unzipped / "sources" / name for name in names]


def sanitized_library(unzipped: Path, model: str, cc: str, folder: str = "linux64") -> Path:
    """Compile the FMU's sources with the sanitizers over its ``binaries/<folder>/<model>.so``."""
    lib = unzipped / "binaries" / folder / f"{model}.so"
    cmd = [cc, "-std=c99", "-ffp-contract=off", "-shared", "-fPIC", *SANITIZE]
    cmd += [f"-I{unzipped / 'sources'}", f"-I{fmi_include_dir()}"]
    cmd += [str(p) for p in source_files(unzipped)] + ["-o", str(lib), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{model}: the sanitized build failed:\n{' '.join(cmd)}\n{proc.stderr}")
    undefined = subprocess.run(["nm", "-D", "--undefined-only", str(lib)], capture_output=True, text=True).stdout
    if "__asan_report_" not in undefined or "__ubsan_handle_" not in undefined:
        raise SystemExit(f"{model}: {lib} is not instrumented (no __asan_report_*/__ubsan_handle_* references)")
    return lib


def reports(text: str) -> list[str]:
    """The sanitizer report lines in a process's output."""
    return [line for line in text.splitlines() if REPORT.search(line)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sequences", type=int, default=10_000, help="host fuzzer sequences in all (default 10000)")
    parser.add_argument("--harness-sequences", type=int, default=1000, help="Python harness sequences (default 1000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--ops", type=int, default=40, help="calls a host sequence makes, at most (default 40)")
    parser.add_argument("--cc", default="cc", help="the C compiler (gcc or clang; default cc)")
    parser.add_argument("--build-dir", type=Path, help="where the FMUs are built (default: a temp dir)")
    parser.add_argument(
        "--fmi-version", choices=("2", "3", "both"), default="both", help="which builds (default both: 2, then 3)"
    )
    args = parser.parse_args(argv)

    failures: list[str] = []
    start = time.perf_counter()
    versions = (2, 3) if args.fmi_version == "both" else (int(args.fmi_version),)
    with tempfile.TemporaryDirectory(prefix="ptac_asan_") as tmp:
        root = args.build_dir or Path(tmp)
        for version in versions:
            print(f"FMI {version}.0")
            failures += run_version(version, args, root / f"fmi{version}")
    print(f"wall time {time.perf_counter() - start:.1f} s")
    for failure in failures:
        print("\n" + failure)
    print("sanitizer run: " + ("FAILED" if failures else "no error"))
    return 1 if failures else 0


def run_version(version: int, args: argparse.Namespace, root: Path) -> list[str]:
    """The three parts of the run for the FMI ``version`` builds; the failures."""
    backend, folder, host_source = VERSIONS[version]
    failures: list[str] = []
    fmu_dir, unzip_dir, _ = prepare(root, MODELS, backend)
    for model in MODELS:
        sanitized_library(unzip_dir / model, model, args.cc, folder)
    print(f"sanitized libraries  {', '.join(MODELS)}  ({' '.join(SANITIZE)})")
    host = compile_host(root / "ptac_host_asan", compiler=(args.cc,), flags=SANITIZE, source=host_source)
    env = {"ASAN_OPTIONS": f"{ASAN_OPTIONS}:detect_leaks=1", "UBSAN_OPTIONS": UBSAN_OPTIONS}

    # 1, 2: the C host
    for scenario, (ctrl, plant) in PAIRS.items():
        dirs = {"controller": unzip_dir / ctrl, "plant": unzip_dir / plant}
        runs = [
            ("loop", loop_settings(scenario)),
            ("fuzz", {"sequences": args.sequences // len(PAIRS), "seed": args.seed, "ops": args.ops}),
        ]
        if version == 3:  # a fixed-step importer with early return
            fixed = {**loop_settings(scenario), "early_return": 1}
            fixed["fixed"] = fixed["T"] / 100
            runs.insert(1, ("loop", fixed))
        for command, settings in runs:
            config = root / f"{scenario}-{command}{'-fixed' if 'fixed' in settings else ''}.cfg"
            config.write_text(host_config(dirs, settings))
            proc, out = run_host(host, command, config, env=env, timeout=3600)
            found = reports(proc.stderr)
            ok = proc.returncode == 0 and not found
            if command == "loop":
                figures = (
                    f"steps {out.get('steps')}, ‖x(T(1-1e-6))‖/‖x0‖ = {out.get('ratio_at_1e-6')}, "
                    f"logged errors {out.get('logged_errors')}"
                )
                if "fixed" in settings:
                    figures += f", fixed step T/100, early returns {out.get('early_returns')}"
            else:
                figures = (
                    f"sequences {out.get('sequences')}, calls {out.get('calls')}, "
                    f"OK {out.get('status_OK')}, Warning {out.get('status_Warning')}, "
                    f"Discard {out.get('status_Discard')}, Error {out.get('status_Error')}, "
                    f"Fatal {out.get('fatal')}, non-finite outputs {out.get('nonfinite_outputs')}"
                )
            status = f"exit {proc.returncode}, sanitizer reports {len(found)}"
            print(f"host {command:<4} {scenario:<10} {status}: {figures}")
            if not ok:
                failures.append(f"host {command} {scenario}: exit {proc.returncode}\n{proc.stderr[-6000:]}")

    # 3: the Python harness over the sanitized libraries
    preload = subprocess.run([args.cc, "-print-file-name=libasan.so"], capture_output=True, text=True)
    libasan = preload.stdout.strip()
    if not os.path.isabs(libasan):
        failures.append(f"no libasan.so from {args.cc} -print-file-name=libasan.so")
    else:
        worker_env = {
            "LD_PRELOAD": libasan,
            "ASAN_OPTIONS": f"{ASAN_OPTIONS}:detect_leaks=0",
            "UBSAN_OPTIONS": UBSAN_OPTIONS,
        }
        from fuzz_harness import ModelInfo

        infos = {m: ModelInfo.read(fmu_dir / f"{m}.fmu", backend) for m in MODELS}
        tally = Tally()
        stderr_reports: list[str] = []
        for k, model in enumerate(MODELS):
            worker = Worker(fmu_dir, unzip_dir, timeout=600, backend=backend, env=worker_env, stderr_limit=200_000)
            for i in range(k, args.harness_sequences, len(MODELS)):
                job = {"id": i, "model": model, "ops": sequence(args.seed, i, infos[model], 30)}
                report = worker.run(job)
                tally.add(report)
                if "crash" in report:  # the whole report, from its first line
                    text = report["crash"]["stderr"]
                    stderr_reports += reports(text)
                    failures.append(f"harness {model} sequence {i} (seed {args.seed}) crashed:\n{text[:8000]}")
            stderr_reports += reports(worker.stderr_tail())
            rc = worker.close()
            stderr_reports += reports(worker.stderr_tail())
            if rc != 0:
                failures.append(f"harness worker {model}: exit {rc}\n{worker.stderr_tail()}")
        print(
            f"harness {tally.sequences} sequences, {tally.calls} calls, crashes {len(tally.crashes)}, "
            f"Fatal {tally.fatal}, non-finite outputs {len(tally.nonfinite)}, other violations "
            f"{len(tally.violations)}, sanitizer reports {len(stderr_reports)}"
        )
        for v in tally.violations[:10]:  # the oracle's other findings: reported, not a sanitizer error
            print(f"  violation: {v[:400]}")
        if tally.crashes or tally.fatal or tally.nonfinite or stderr_reports:
            failures.append(tally.summary(0.0, 10) + "\n" + "\n".join(stderr_reports))
    return failures


if __name__ == "__main__":
    raise SystemExit(main())

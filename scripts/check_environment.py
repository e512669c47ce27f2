"""The suite in a fresh venv with the newest dependencies, or with the floors; the CI lock's refresh.

    python scripts/check_environment.py newest              # what `pip install '.[test]'` resolves today
    python scripts/check_environment.py floors              # the lowest versions pyproject.toml allows
    python scripts/check_environment.py lock                # refresh requirements/test.lock (needs uv)
    python scripts/check_environment.py floors --venv DIR -- -x -q tests/test_reference.py

``newest`` and ``floors`` each build a venv in a temporary folder (removed afterwards; ``--venv
DIR`` builds it in a new folder DIR and keeps it), upgrade pip in it, install the project with its
test extras from the repository root -- ``pip install '.[test]'``, the README's command, which a
fresh venv resolves to the newest versions the registry serves; for ``floors`` with ``-c
requirements/floors.txt``, the lowest version pyproject.toml allows for every direct dependency and
test extra (the versions of their own dependencies are then the newest that fit) -- print the
version resolved for each direct dependency beside its floor, run ``pytest`` (arguments after
``--`` are passed on) with a fresh synthesised-law cache, and print the outcome. The exit status
is pytest's (2 when the floors file and pyproject.toml disagree, or for bad input).

``lock`` rewrites ``requirements/test.lock``, which ``.ci/run`` installs from (hash-checked): the
newest versions of the test environment -- the test extras, the build backend (pyproject.toml's
``[build-system] requires``, so that CI builds the project without a download) and pip -- for
CPython 3.11 on linux x86_64, each pinned with the SHA-256 of its files
(``uv pip compile --generate-hashes --upgrade``; ``pip install uv`` first). Review the diff, run
``bash .ci/run``, commit.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLOORS = ROOT / "requirements" / "floors.txt"
LOCK = ROOT / "requirements" / "test.lock"
#: The target of the lock: CI's interpreter and platform.
LOCK_PYTHON, LOCK_PLATFORM = "3.11", "x86_64-manylinux_2_28"
LOCK_COMMAND = "python scripts/check_environment.py lock"

_REQUIREMENT = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(\[[^\]]*\])?\s*(.*?)\s*(;.*)?$")


def canonical(name: str) -> str:
    """A distribution name in PEP 503 normal form (``Foo_Bar`` -> ``foo-bar``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def pyproject_floors(pyproject: Path = ROOT / "pyproject.toml") -> dict[str, str]:
    """{name: floor} of every direct dependency and test extra, from their ``>=`` specifiers.

    Raises ``ValueError`` for a requirement without exactly one ``>=`` bound (a floor that
    nothing could test).
    """
    project = tomllib.loads(pyproject.read_text())["project"]
    floors: dict[str, str] = {}
    for requirement in [*project["dependencies"], *project["optional-dependencies"]["test"]]:
        match = _REQUIREMENT.match(requirement)
        spec = match.group(3) if match else ""
        if not match or not re.fullmatch(r">=\s*[0-9][0-9A-Za-z.]*", spec):
            raise ValueError(f"pyproject.toml requirement {requirement!r} has no single '>=' floor")
        floors[canonical(match.group(1))] = spec[2:].strip()
    return floors


def pins(path: Path) -> dict[str, str]:
    """{name: version} of the ``name==version`` lines of a constraints or lock file."""
    found = {}
    for line in path.read_text().splitlines():
        match = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)", line)
        if match:
            found[canonical(match.group(1))] = match.group(2)
    return found


def floor_problems() -> list[str]:
    """Where requirements/floors.txt and pyproject.toml's floors disagree (empty when they agree)."""
    floors, listed = pyproject_floors(), pins(FLOORS)
    problems = [
        f"{name}: pyproject.toml's floor is {floor}, {FLOORS.name} has {listed.get(name)}"
        for name, floor in floors.items()
        if listed.get(name) != floor
    ]
    problems += [
        f"{name}: in {FLOORS.name} but not a dependency in pyproject.toml" for name in listed.keys() - floors.keys()
    ]
    return problems


def _run(cmd: list[str], **kwargs) -> None:
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, **kwargs)


def installed(python: Path) -> dict[str, str]:
    """{name: version} of what the venv of ``python`` holds."""
    out = subprocess.run(
        [str(python), "-m", "pip", "list", "--format=json"], capture_output=True, text=True, check=True
    )
    return {canonical(d["name"]): d["version"] for d in json.loads(out.stdout)}


def run_pytest(venv: Path, args: list[str], cache: Path) -> tuple[int, str]:
    """``pytest ARGS`` in the venv from the repository root, streamed; (exit status, its summary line)."""
    env = dict(os.environ, VIRTUAL_ENV=str(venv), PTAC_COSIM_CACHE=str(cache))
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env.pop("PYTHONPATH", None)
    cmd = [str(venv / "bin" / "pytest"), *args]
    print("$", " ".join(cmd), flush=True)
    summary = ""
    with subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) as proc:
        assert proc.stdout is not None
        for line in proc.stdout:
            sys.stdout.write(line)
            if re.search(r"\d+ (passed|failed|error|errors|skipped|deselected)\b|no tests ran", line):
                summary = line.strip().strip("=").strip()
    return proc.returncode, summary


def check(which: str, venv_dir: Path | None, pytest_args: list[str], run_tests: bool) -> int:
    """Build the venv (``newest`` or ``floors``), install, print the versions, run the suite."""
    floors = pyproject_floors()
    with tempfile.TemporaryDirectory(prefix=f"ptac-{which}-") as tmp:
        venv = venv_dir or Path(tmp) / "venv"
        start = time.perf_counter()
        _run([sys.executable, "-m", "venv", str(venv)])
        python = venv / "bin" / "python"
        _run([str(python), "-m", "pip", "install", "-q", "--upgrade", "pip"])
        constraints = ["-c", str(FLOORS)] if which == "floors" else []
        cmd = [str(python), "-m", "pip", "install", *constraints, ".[test]"]
        print("$", " ".join(cmd), flush=True)
        pip = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if pip.returncode != 0:  # pip's own account of the conflict, then the verdict
            print("\n".join((pip.stdout + pip.stderr).splitlines()[-40:]))
            print(f"\n{which}: FAILED: pip install exited {pip.returncode}; nothing was tested")
            return 1
        installed_at = time.perf_counter()
        versions = installed(python)
        print(
            f"\n{which}: Python {sys.version.split()[0]}, the direct dependencies resolved (floor in pyproject.toml):"
        )
        for name, floor in floors.items():
            print(f"  {name:<12} {versions.get(name, 'NOT INSTALLED'):<12} (>= {floor})")
        print(f"  everything: {' '.join(f'{n}=={v}' for n, v in sorted(versions.items()))}\n", flush=True)
        if not run_tests:
            return 0
        status, summary = run_pytest(venv, pytest_args, Path(tmp) / "cache")
        end = time.perf_counter()
        verdict = "passed" if status == 0 else f"FAILED (pytest exit status {status})"
        print(
            f"\n{which}: {verdict}: {summary or 'no summary line'}; "
            f"install {installed_at - start:.0f} s, suite {end - installed_at:.0f} s"
        )
        return status


def lock() -> int:
    """Rewrite requirements/test.lock with ``uv pip compile --generate-hashes --upgrade``."""
    uv = shutil.which("uv") or str(Path(sys.executable).parent / "uv")
    if not Path(uv).exists():
        print("error: the lock is compiled with uv, which is not installed (pip install uv)", file=sys.stderr)
        return 2
    build = tomllib.loads((ROOT / "pyproject.toml").read_text())["build-system"]["requires"]
    extra = "\n".join([*build, "pip"]) + "\n"  # the build backend and pip, read from stdin ("-")
    cmd = [
        uv,
        "pip",
        "compile",
        "pyproject.toml",
        "-",
        "--extra",
        "test",
        "--generate-hashes",
        "--upgrade",
        "--python-version",
        LOCK_PYTHON,
        "--python-platform",
        LOCK_PLATFORM,
        "--custom-compile-command",
        LOCK_COMMAND,
        "-o",
        str(LOCK.relative_to(ROOT)),
    ]
    print("$", " ".join(cmd), flush=True)
    return subprocess.run(cmd, cwd=ROOT, input=extra, text=True).returncode


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("which", choices=("newest", "floors", "lock"), help="what to do (see the module's docstring)")
    parser.add_argument("--venv", type=Path, help="build the venv in this new folder and keep it")
    parser.add_argument("--no-tests", action="store_true", help="install and print the versions only")
    parser.add_argument("pytest_args", nargs="*", help="after --: arguments for pytest")
    args = parser.parse_args(argv)
    if args.which == "lock":
        return lock()
    try:
        problems = floor_problems()
    except ValueError as err:
        problems = [str(err)]
    if problems:
        print(
            f"error: {FLOORS.relative_to(ROOT)} disagrees with pyproject.toml: {'; '.join(problems)}", file=sys.stderr
        )
        return 2
    if args.venv is not None and args.venv.exists():
        print(f"error: --venv {args.venv} exists; give a new folder", file=sys.stderr)
        return 2
    return check(args.which, args.venv.resolve() if args.venv else None, args.pytest_args, not args.no_tests)


if __name__ == "__main__":
    sys.exit(main())

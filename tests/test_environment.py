"""The files that pin the test environment agree with pyproject.toml: the floors' constraints list
every floor, and the CI lock (which ``.ci/run`` installs hash-checked) holds a version of every
requirement that pyproject.toml allows, so raising a floor without refreshing the lock fails here."""

import importlib.util
import re
import sys
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("check_environment", ROOT / "scripts" / "check_environment.py")
env = importlib.util.module_from_spec(spec)
sys.modules.setdefault(spec.name, env)
spec.loader.exec_module(env)

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def requirements() -> list[Requirement]:
    project = PYPROJECT["project"]
    build = PYPROJECT["build-system"]["requires"]
    return [Requirement(r) for r in [*project["dependencies"], *project["optional-dependencies"]["test"], *build]]


def test_the_floors_file_lists_every_floor_of_pyproject():
    assert env.floor_problems() == []
    floors = env.pyproject_floors()
    assert {"numpy", "scipy", "control", "pytest", "ruff"} <= floors.keys()
    assert env.pins(env.FLOORS) == floors


def test_every_requirement_has_a_floor(tmp_path):
    bad = tmp_path / "pyproject.toml"
    bad.write_text('[project]\ndependencies = ["numpy"]\n[project.optional-dependencies]\ntest = ["pytest>=8"]\n')
    try:
        env.pyproject_floors(bad)
    except ValueError as err:
        assert str(err) == "pyproject.toml requirement 'numpy' has no single '>=' floor"
    else:
        raise AssertionError("a requirement without a floor was accepted")


def test_the_lock_satisfies_pyproject_and_pins_every_file_by_hash():
    text = env.LOCK.read_text()
    locked = env.pins(env.LOCK)
    for req in requirements():
        name = env.canonical(req.name)
        assert name in locked, f"{req} is not in {env.LOCK.name}: refresh it ({env.LOCK_COMMAND})"
        assert Version(locked[name]) in req.specifier, f"{env.LOCK.name} has {name}=={locked[name]}, not {req}"
    assert "pip" in locked
    entries = re.split(r"\n(?=[A-Za-z0-9])", text.split("\n", 2)[2].strip())
    assert len(entries) == len(locked)
    assert all("--hash=sha256:" in entry for entry in entries), "a locked package without its hashes"


def test_ci_installs_from_the_lock_in_a_temporary_venv():
    lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    install = "python -m pip install -q --require-hashes --no-deps -r requirements/test.lock"
    assert install in lines
    assert 'tmp="$(mktemp -d)"' in lines and "trap 'rm -rf \"$tmp\"' EXIT" in lines
    assert lines.index(install) < lines.index("pip install '.[test]' && pytest")

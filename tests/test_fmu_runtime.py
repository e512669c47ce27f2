"""What the FMUs need in an FMI user's Python: numpy, scipy and the standard library only.

Each built FMU is extracted and its slave class driven in a fresh interpreter
(``python -I -S``) whose ``sys.path`` is exactly: the standard library directories, the FMU's
``resources/`` (which holds pythonfmu's own copy, the bundled core and law modules) and a
directory holding nothing but links to numpy and scipy. That sympy, fmpy, python-control and
ptac_cosim cannot even be imported there proves the isolation; a few steps with finite
outputs prove that nothing else is needed.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest
import scipy
from fmpy import extract

from ptac_cosim.fmus.build import build_all

MODELS = ["WingRockController", "WingRock", "BenchmarkController", "Benchmark"]
FORBIDDEN = ("sympy", "fmpy", "control", "ptac_cosim", "matplotlib")

#: Runs in the isolated interpreter; argv: resources dir, JSON {input name: value}.
CHILD = r"""
import importlib, json, math, sys
resources, inputs = sys.argv[1], json.loads(sys.argv[2])
for name in ("sympy", "fmpy", "control", "ptac_cosim"):
    try:
        importlib.import_module(name)
    except ImportError:
        continue
    raise SystemExit(f"isolation broken: {name} importable from {sys.path}")
import pythonfmu
assert pythonfmu.__file__.startswith(resources), pythonfmu.__file__
with open(resources + "/slavemodule.txt") as f:
    module = importlib.import_module(f.read().strip())
classes = [c for c in vars(module).values() if isinstance(c, type) and issubclass(c, pythonfmu.Fmi2Slave)
           and c.__module__ == module.__name__]
assert len(classes) == 1, classes
slave = classes[0](instance_name="iso", resources=resources)
slave.setup_experiment(0.0, None, None)
slave.enter_initialization_mode()
slave.exit_initialization_mode()
by_name = {v.name: vr for vr, v in slave.vars.items()}
kinds = {v.name: v.causality.name for v in slave.vars.values()}
assert sorted(n for n, c in kinds.items() if c == "input") == sorted(inputs), kinds
slave.set_real([by_name[n] for n in inputs], list(inputs.values()))
outputs = [vr for vr, v in slave.vars.items() if v.causality.name == "output"]
h = 0.01
for k in range(5):
    ok = slave.do_step(k * h, h)
    assert ok is True, (k, [m.msg for m in slave.log_queue])
values = slave.get_real(outputs)
assert len(values) == len(outputs) and all(math.isfinite(v) for v in values), values
problems = [m.msg for m in slave.log_queue if int(m.status) >= 2]
assert not problems, problems
loaded = sorted(m for m in sys.modules if m.split(".")[0].startswith(FORBIDDEN))
assert not loaded, loaded
print(json.dumps({"outputs": dict(zip([slave.vars[vr].name for vr in outputs], values)),
                  "modules": sorted(m.split(".")[0] for m in sys.modules)}))
""".replace("FORBIDDEN", repr(FORBIDDEN))


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("runtime-fmus")
    build_all(out, progress=None)
    return out


@pytest.fixture(scope="module")
def numeric_only(tmp_path_factory) -> Path:
    """A directory holding only links to numpy and scipy (and their bundled libraries)."""
    site = Path(np.__file__).parent.parent
    assert Path(scipy.__file__).parent.parent == site
    root = tmp_path_factory.mktemp("numeric-only")
    for name in ("numpy", "scipy", "numpy.libs", "scipy.libs"):
        if (site / name).is_dir():
            (root / name).symlink_to(site / name, target_is_directory=True)
    return root


def stdlib_dirs() -> list[str]:
    paths = sysconfig.get_paths()
    dirs = [paths["stdlib"], paths["platstdlib"]]
    dirs += [p for p in sys.path if Path(p).name == "lib-dynload"]
    dirs.append(os.path.join(paths["stdlib"], "lib-dynload"))
    return [d for i, d in enumerate(dirs) if Path(d).is_dir() and d not in dirs[:i]]


def input_values(model: str) -> dict[str, float]:
    if not model.endswith("Controller"):
        return {"u": -0.8}
    n = 2 if model.startswith("WingRock") else 3
    return {f"x{i + 1}": 0.2 - 0.1 * i for i in range(n)}


@pytest.mark.parametrize("model", MODELS)
def test_fmu_runs_with_numpy_and_scipy_only(fmus, numeric_only, tmp_path, model):
    unzip = Path(extract(str(fmus / f"{model}.fmu"), unzipdir=str(tmp_path / model)))
    resources = unzip / "resources"
    path = [*stdlib_dirs(), str(resources), str(numeric_only)]
    setup = f"import sys; sys.path[:] = {path!r}\n"
    proc = subprocess.run(
        [sys.executable, "-I", "-S", "-c", setup + CHILD, str(resources), json.dumps(input_values(model))],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env={"PATH": os.environ.get("PATH", ""), "LANG": "C.UTF-8"},
    )
    assert proc.returncode == 0, (
        f"{model}: isolated run failed (rc {proc.returncode})\nsys.path = {path}\n"
        f"--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"
    )
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "numpy" in report["modules"]
    assert not any(m.startswith(FORBIDDEN) for m in report["modules"]), report["modules"]
    assert all(np.isfinite(v) for v in report["outputs"].values())
    if model.endswith("Controller"):
        assert report["outputs"]["u"] != 0.0

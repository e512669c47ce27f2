"""Parity of the two FMU targets in the closed loop: the native (C) FMUs give the pythonfmu FMUs'
trajectories on the same communication grid — u, every estimate, the diagnostics, μ, K,
h_next and the plant states — to 1e-9 relative.

Cases (issue 16): both examples; all four wing-rock modes; Hua et al.'s reduction and the
linear (LQR) baseline of ``compare``; a user spec with q = 2 (the wing-rock plant written as a
strict-feedback system, φ_1 = 0, φ_2 = [x1, x2]); the emulated law beside the step-aware one.
Each case runs ``cosim.run`` once per target on the scenario's own schedule; the τ schedule does
not depend on the FMUs, the hinted one follows h_next (so the grids agree only if h_next does:
the test checks the time columns are identical).
"""

from __future__ import annotations

import csv
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from ptac_cosim.compare.run import controller_variant
from ptac_cosim.config.experiment import experiment
from ptac_cosim.engines import run as cosim
from ptac_cosim.fmus.build import backend_dir
from ptac_cosim.results import reports

#: Relative tolerance of the comparison, and the absolute floor as a fraction of a signal's peak
#: (where a signal is at the last bits of its own scale — the states near T are 1e-24 of their
#: peak — a relative comparison of two roundings says nothing).
RTOL, FLOOR = 1e-9, 1e-13

USER_SPEC = """
[controller]
form = "strict-feedback"
n = 2
phi = [["0", "0"], ["x1", "x2"]]   # the wing-rock plant as a strict-feedback system, q = 2
"""


def _user_scenario(tmp_path: Path) -> Path:
    text = (resources.files("ptac_cosim.data.scenarios") / "wing-rock.toml").read_text()
    head, rest = text.split("[controller]\n", 1)
    rest = rest.split("[controller.params]", 1)[1]
    path = tmp_path / "wing-rock-sf.toml"
    head = head.replace('name = "wing-rock"', 'name = "wing-rock-sf"')
    path.write_text(head + USER_SPEC + "\n[controller.params]" + rest)
    return path


def _case(name: str, tmp_path: Path):
    """The experiment of a case (the FMUs built from the scenario file's own values)."""
    short = [("simulation.stop_time", 1.5)]  # the infinite-horizon modes: long enough to see them act
    if name.startswith("wing-rock:"):
        mode = name.split(":", 1)[1]
        return experiment("wing-rock", mode=mode, overrides=short if mode != "prescribed" else [])
    if name in ("hua", "lqr"):
        return controller_variant(experiment("wing-rock"), name)
    if name == "benchmark":
        return experiment("benchmark")
    if name == "benchmark:large":  # a large-state draw: |u(0)| ~ 1e4+, the staged law and the hint at work
        return experiment("benchmark", overrides=[("plant.x0", list(LARGE_X0))])
    if name == "benchmark:emulation":
        return experiment("benchmark", overrides=[("cosim.discretisation", "emulation")])
    if name == "user-q2":
        return experiment(_user_scenario(tmp_path))
    raise AssertionError(name)


#: The benchmark's large-state draw of issue 21 (the continuous law's |u(0)| is above 1e4).
LARGE_X0 = (6.0, -5.0, 4.0)

CASES = [
    "wing-rock:prescribed",
    "wing-rock:exponential",
    "wing-rock:super-exponential",
    "wing-rock:asymptotic",
    "benchmark",
    "benchmark:large",
    "benchmark:emulation",
    "hua",
    "lqr",
    "user-q2",
]


@pytest.mark.parametrize("case", CASES)
def test_native_fmus_give_the_pythonfmu_trajectory(case, fmu_dir, tmp_path):
    exp = _case(case, tmp_path)
    runs = {target: cosim.run(exp.with_settings(target=target), fmu_dir=fmu_dir) for target in ("pythonfmu", "native")}
    py, nat = runs["pythonfmu"], runs["native"]
    assert py.ok and nat.ok, (reports.status_lines(py), reports.status_lines(nat))
    assert nat.experiment.settings.target == "native" and py.experiment.settings.target == "pythonfmu"
    assert nat.fmu_files == py.fmu_files  # the same models, one build of each in its own folder
    assert all((backend_dir(fmu_dir, "native") / f).is_file() for f in nat.fmu_files.values())
    a, b = py.data, nat.data
    assert a.dtype.names == b.dtype.names
    assert len(a) == len(b) > 20
    np.testing.assert_array_equal(a["time"], b["time"])  # the same grid (the hinted one follows h_next)
    names = [n for n in a.dtype.names if n != "time"]
    assert {"u", "h_next", "rho_hat", "x1", "x2"} <= set(names)
    for n in names:
        x, y = a[n], b[n]
        floor = FLOOR * max(float(np.max(np.abs(x))), 1e-300)
        excess = np.abs(x - y) - (RTOL * np.maximum(np.abs(x), np.abs(y)) + floor)
        k = int(np.argmax(excess))
        assert excess[k] <= 0, f"{case}: {n} differs at t = {a['time'][k]!r}: {x[k]!r} vs {y[k]!r}"
    assert np.any(a["u"] != 0)  # the controller acted ...
    if case != "lqr":  # ... and, but for the fixed linear feedback, its estimators moved
        assert any(np.any(a[n] != a[n][0]) for n in names if n.startswith("theta_hat"))


def test_mixed_system_native_controller_beside_a_pythonfmu_plant(fmu_dir):
    """A native controller runs beside a plant FMU of another build (``--plant``): the same loop."""
    plant = fmu_dir / "WingRock.fmu"  # the pythonfmu plant of the session's FMUs
    mixed = cosim.run("wing-rock", fmu_dir=fmu_dir, target="native", plant=plant)
    pure = cosim.run("wing-rock", fmu_dir=fmu_dir, target="pythonfmu")
    assert mixed.ok and mixed.experiment.settings.target == "native"
    assert len(mixed.data) == len(pure.data)
    for n in ("u", "x1", "x2", "rho_hat", "h_next"):
        np.testing.assert_allclose(mixed.data[n], pure.data[n], rtol=RTOL, atol=FLOOR * np.max(np.abs(pure.data[n])))


CAMPAIGN = """
[campaign]
name = "native-mc"
scenario = "wing-rock"
samples = 6
seed = 5
tol = 1e-6

[set]
"simulation.stop_time" = 0.5

[vary.x0]
kind = "ball"
center = [0.0, 0.0]
radius = 5.0
"""


def test_cli_target_native_on_validate_and_campaign(fmu_dir, tmp_path, capsys):
    """``--target native`` reaches the FMUs of ``validate`` and ``campaign``: built into
    ``<fmu dir>/native``, and the campaign's rows are the pythonfmu campaign's."""
    from ptac_cosim.cli import main

    assert main(["validate", "wing-rock", "--target", "native", "--fmu-dir", str(fmu_dir)]) == 0
    assert "7 passed, 0 failed" in capsys.readouterr().out
    spec = tmp_path / "native-mc.toml"
    spec.write_text(CAMPAIGN)
    rows = {}
    for target in ("native", "pythonfmu"):
        out = tmp_path / target
        args = ["campaign", str(spec), "--workers", "1", "--out", str(out), "--fmu-dir", str(tmp_path / "fmus")]
        assert main([*args, "--target", target, "--no-progress"]) == 0
        with (out / "runs.csv").open() as f:
            table = [{k: v for k, v in r.items() if k not in ("wall_time", "worker")} for r in csv.DictReader(f)]
        # rows are appended in completion order (docs/campaigns.md): the table is compared run by run
        rows[target] = sorted(table, key=lambda r: int(r["run"]))
    assert (tmp_path / "fmus" / "native" / "WingRockController.fmu").is_file()
    assert len(rows["native"]) == 6 and all(r["met"] == "True" for r in rows["native"])
    assert rows["native"] == rows["pythonfmu"]

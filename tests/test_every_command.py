"""Every CLI command on every kind of scenario (issue 22): a shipped one, a plant from equations of
one's own (n = 2 here; docs/examples/cart-motor.toml is n = 3) and a ``[plant] fmu`` scenario — each
command exits 0 or 1 with its usual outputs and no traceback, or refuses in one line (exit 2) where
it cannot work (the reference of a plant FMU). Lean: short runs, two draws per campaign.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from ptac_cosim.cli import main

ROOT = Path(__file__).resolve().parents[1]

OWN_PLANT = """
name = "pendulum"
[plant]
states = ["theta", "omega"]
inputs = ["torque"]
x0 = [0.5, -0.2]
[plant.parameters]
g_l = 9.81
c = 0.4
mu_c = 0.3
b0 = 2.0
b_amp = 0.3
[plant.equations]
theta = "omega"
omega = "-g_l*sin(theta) - c*omega - mu_c*tanh(20*omega) + (b0 + b_amp*sign(sin(2*t)))*torque"
[controller]
form = "normal"
n = 2
phi_n = ["sin(x1)", "x2"]
[controller.params]
T = 0.5
k = [3.0, 3.0]
Gamma = [1.0, 1.0]
theta_hat0 = [0.0, 0.0]
b_lower = 1.7
b_upper = 2.3
b_sign = 1
[simulation]
stop_time = 0.7
[cosim]
dtau = 0.3
h_max = 0.02
[validation]
band_signals = ["x1", "u"]
h_max = 0.005
[compare]
theta_nominal = [-9.81, -0.4]
b_nominal = 2.0
"""

FMU_SCENARIO = """
name = "roll"
[plant]
fmu = "{fmu}"
connect = ["roll=x1", "roll_rate=x2", "u=aileron"]
[plant.start]
roll0 = 0.3
[controller]
form = "normal"
n = 2
phi_n = ["x1", "x2"]
[controller.params]
T = 0.5
k = [3.0, 3.0]
Gamma = [1.0, 1.0]
theta_hat0 = [0.0, 0.0]
b_lower = 1.8
b_sign = 1
[simulation]
stop_time = 0.7
[cosim]
dtau = 0.3
h_max = 0.02
"""

CAMPAIGN = """
[campaign]
scenario = "{scenario}"
samples = 2
[vary.{name}]
kind = "uniform"
low = -0.3
high = 0.3
"""


@pytest.fixture(scope="module")
def kinds(tmp_path_factory) -> dict[str, tuple[str, str]]:
    """Each kind's scenario and the name a campaign varies: shipped, equations, FMU."""
    import sys

    from pythonfmu.builder import FmuBuilder

    sys.path.insert(0, str(ROOT / "tests"))
    from roll_plant import roll_plant_source

    folder = tmp_path_factory.mktemp("kinds")
    own = folder / "pendulum.toml"
    own.write_text(textwrap.dedent(OWN_PLANT))
    src = folder / "src"
    src.mkdir()
    (src / "every_command_roll.py").write_text(roll_plant_source("EveryCommandRoll", "a user's roll plant", roll0=True))
    fmu = Path(FmuBuilder.build_FMU(src / "every_command_roll.py", dest=folder))
    scenario = folder / "roll.toml"
    scenario.write_text(textwrap.dedent(FMU_SCENARIO).replace("{fmu}", fmu.name))
    return {"shipped": ("wing-rock", "theta1"), "equations": (str(own), "b_amp"), "fmu": (str(scenario), "roll0")}


def _cli(capsys, *args: str) -> tuple[int, str, str]:
    code = main([str(a) for a in args])  # an uncaught exception — a traceback — fails the test here
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


SHORT = ["--set", "simulation.stop_time=0.7"]


@pytest.mark.parametrize("kind", ["shipped", "equations", "fmu"])
def test_every_command_on_every_kind_of_scenario(kind, kinds, capsys, tmp_path, fmu_dir):
    scenario, varied = kinds[kind]
    out_dir, fmus = tmp_path / "out", ["--fmu-dir", fmu_dir]
    code, out, err = _cli(capsys, "run", scenario, *SHORT, *fmus, "--out", out_dir)
    assert code in (0, 1) and "verdict:" in out, out + err
    assert ("no reference comparison" in out) == (kind == "fmu"), out
    code, out, err = _cli(capsys, "reference", scenario, *SHORT, "--delta", "1e-4", "--out", out_dir)
    if kind == "fmu":  # no monolithic model of a plant FMU: one line, exit 2
        assert code == 2 and len(err.strip().splitlines()) == 1 and "plant FMU" in err, err
    else:
        assert code == 0 and "_reference.csv" in out, out + err
    code, out, err = _cli(capsys, "compare", scenario, *SHORT, *fmus, "--out", out_dir)
    assert code == 0, out + err
    # all four; the plant FMU's scenario has no [compare] nominal theta and b: Hua's and the LQR left out, said so
    four = ("ptac", "asymptotic") if kind == "fmu" else ("ptac", "hua", "lqr", "asymptotic")
    assert [c for c in ("ptac", "hua", "lqr", "asymptotic") if f"\n  {c} " in out] == list(four), out
    assert ("note: left out hua, lqr: a plant FMU has no nominal theta and b" in out) == (kind == "fmu"), out
    assert ("no monolithic reference" in out) == (kind == "fmu"), out
    code, out, err = _cli(capsys, "validate", scenario, *SHORT, *fmus)
    assert code in (0, 1) and " passed, " in out, out + err
    assert ("reference bands" in out) == (kind != "fmu"), out
    spec = tmp_path / "campaign.toml"
    path = Path(scenario).as_posix() if kind != "shipped" else scenario
    spec.write_text(textwrap.dedent(CAMPAIGN).replace("{scenario}", path).replace("{name}", varied))
    backends = [[]] if kind == "shipped" else [[], ["--scheduler", "local"]]  # dask: test_campaign covers shipped
    for i, backend in enumerate(backends):
        camp = tmp_path / f"campaign{i}"
        code, out, err = _cli(capsys, "campaign", spec, "--workers", "2", *backend, "--out", camp, "--fmu-dir", fmu_dir)
        assert code in (0, 1) and (camp / "runs.csv").is_file(), out + err
        rows = (camp / "runs.csv").read_text().strip().splitlines()
        assert len(rows) == 3 and "finished" in rows[1] + rows[2], rows
    ssp = tmp_path / "system.ssp"
    code, out, err = _cli(capsys, "export-ssp", scenario, *SHORT, "--fmu-dir", fmu_dir, "--out", ssp)
    assert code == 0 and ssp.is_file(), out + err
    code, out, err = _cli(capsys, "run", ssp, "--out", out_dir)
    assert code in (0, 1) and "verdict:" in out, out + err
    if kind != "fmu":
        code, out, err = _cli(capsys, "build", "--controller", scenario, "--out", tmp_path / "built")
        assert code == 0, out + err
        built = sorted(p.name for p in (tmp_path / "built").glob("*.fmu"))
        assert len(built) == (2 if kind == "equations" else 1), built


def test_an_own_n3_plant_from_equations_runs_on_the_native_target(capsys, tmp_path, fmu_dir):
    scenario = ROOT / "docs" / "examples" / "cart-motor.toml"  # (wing rock's equation form: test_equations_plant)
    code, out, err = _cli(
        capsys, "run", scenario, "--target", "native", "--no-reference", "--fmu-dir", fmu_dir, "--out", tmp_path
    )
    assert code == 0 and "verdict: met" in out, out + err
    # its SSP (the native controller's mode is an Enumeration: written as its value, read back by name)
    ssp = tmp_path / "cart.ssp"
    code, out, err = _cli(capsys, "export-ssp", scenario, "--target", "native", "--fmu-dir", fmu_dir, "--out", ssp)
    assert code == 0, out + err
    code, out, err = _cli(capsys, "run", ssp, "--out", tmp_path)
    assert code == 0 and "verdict: met" in out and "schedule tau" in out, out + err

"""What a new user meets first: the run's verdict and exit status, input refused before any
FMU runs, the FMUs' warnings shown once (and a third-party warning never printed raw), a plant
FMU of one's own described by a scenario, and the README's Python snippet in an empty folder.
"""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from fmpy.util import read_csv

from ptac_cosim.cli import main

ROOT = Path(__file__).resolve().parents[1]


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(code: int, err: str, *parts: str) -> str:
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ptac-cosim: error: "), err
    for part in parts:
        assert part in lines[0], (part, lines[0])
    return lines[0]


# ---------------------------------------------------------------------------- verdict and exit status
def test_failing_fixed_step_run_exits_1_with_verdict_and_guard_warning(capsys, fmu_dir, tmp_path):
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--schedule", "fixed", "--h", "0.1",
        "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert code == 1, out + err
    verdict = [line for line in out.splitlines() if line.startswith("verdict:")]
    assert len(verdict) == 1 and verdict[0].startswith("verdict: NOT met"), out
    assert "> tol = 1e-09" in verdict[0], verdict[0]  # was "> x_tol = 1e-09"
    # the held u of h = 0.1 overshoots the reference's max|u| (9.6) by far more than 10 %
    above = r"max\|u\| [0-9.]+ against the reference's 9\.59855: \+\d+\.\d%, more than 10% above it"
    assert re.search(above, verdict[0]), verdict[0]
    # the guard's warning, logged by the controller FMU, is printed once by the CLI, with its FMU
    guard = [line for line in err.splitlines() if "fixed-step guard" in line]
    assert len(guard) == 1, err
    assert guard[0].startswith("ptac-cosim: controller FMU (WingRockController.fmu) warning: fixed-step guard: at t = ")
    # the checkpoints the fixed grid jumps over are not printed as if reached
    labels = ("0.9T", "0.99T", "T(1-1e-3)", "T(1-1e-6)", "T(1-δ)")
    rows = {line.split()[0]: line for line in out.splitlines() if line.strip().split(" ")[0] in labels}
    for label in labels:
        assert "not reached" in rows[label], rows
    assert (tmp_path / "wing-rock_cosim.csv").is_file()


def test_met_run_exits_0_with_verdict(capsys, fmu_dir, tmp_path):
    code, out, err = run_cli(capsys, "run", "wing-rock", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path))
    assert code == 0, out + err
    verdict = out.strip().splitlines()[-1]
    # was "verdict: met — ‖x‖∞ at T(1 − δ) = " and "≤ x_tol = 1e-09" (the norm is ‖x‖₂ now, against max(1, ‖x(0)‖₂))
    assert verdict.startswith("verdict: met — ‖x‖₂ at T(1 − δ) = "), verdict
    assert "·max(1, ‖x(0)‖₂) ≤ tol = 1e-09" in verdict and "at most 10% above it" in verdict
    assert "settings: schedule tau ([cosim]), dtau 0.2 ([cosim]), h_max 0.01 ([cosim])" in out
    # one line per signal that says what being outside the band means
    assert re.search(r"theta_hat_1 +\d+ of \d+ samples outside the band, off by up to .*held over each step", out)
    # the note on the last checkpoint says which loop ends closer to 0, as its row shows
    note = re.search(r"at (\S+) both are below x_tol.*decays (faster|slower) near T than the continuous one", out)
    assert note, out
    row = next(line.split() for line in out.splitlines() if line.strip().startswith(note.group(1) + " "))
    cosim_norm, reference_norm = float(row[2]), float(row[3])
    assert note.group(2) == ("faster" if cosim_norm < reference_norm else "slower"), (row, note.group(0))
    assert "warning" not in err


def test_api_result_has_the_verdict(fmu_dir):
    from ptac_cosim.engines import run as cosim

    r = cosim.run("wing-rock", schedule="fixed", h=0.1, fmu_dir=fmu_dir)
    v = r.verdict()
    assert r.ok and not v.met
    assert [c[0] for c in v.checks] == ["property"]
    assert any("fixed-step guard" in m for m in r.fmu_messages())


# ---------------------------------------------------------------------------- refused before any FMU runs
def test_condition_violation_is_one_line_exit_2_nothing_written(capsys, fmu_dir, tmp_path):
    out_dir = tmp_path / "out"
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--set", "k=[0.5,3]", "--fmu-dir", str(fmu_dir), "--out", str(out_dir)
    )
    line = one_error_line(code, err, "k[1] = 0.5")
    assert line.endswith("Theorem condition k_1 > 2 violated"), line
    assert out == "" and not out_dir.exists()


def test_dimension_mismatch_is_one_line_exit_2_nothing_written(capsys, fmu_dir, tmp_path):
    out_dir = tmp_path / "out"
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--plant", str(fmu_dir / "Benchmark.fmu"),
        "--fmu-dir", str(fmu_dir), "--out", str(out_dir),
    )  # fmt: skip
    one_error_line(code, err, "Benchmark.fmu has 3 outputs (x1, x2, x3)", "n = 2", "x3")
    assert out == "" and not out_dir.exists()


def test_record_list_does_not_take_the_scenario(capsys, fmu_dir, tmp_path):
    code, out, err = run_cli(
        capsys, "run", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path), "--no-reference", "--record", "x1", "u",
        "wing-rock",
    )  # fmt: skip
    assert code == 0, out + err
    assert set(read_csv(str(tmp_path / "wing-rock_cosim.csv")).dtype.names) == {"time", "x1", "x2", "u", "h"}


# ---------------------------------------------------------------------------- warnings inside an FMU
CAPTURE = """
import sys
from ptac_cosim.fmus.fmi import FmuInstance

inst = FmuInstance(sys.argv[1], "plant")
inst.initialize(0.0, 1.0, {"x0[1]": 1.0, "x0[2]": 1.0})
inst.set({"u": 1e300})  # so stiff that DOP853's step size underflows
try:
    inst.do_step(0.0, 0.01)
except Exception as exc:  # fmpy's FMICallException: the step is refused (Discard)
    print("refused:", type(exc).__name__)
for rec in inst.log:
    print("LOG", rec.status, rec.message)
inst.free()
"""


def test_third_party_warning_inside_an_fmu_goes_to_its_log_not_stderr(fmu_dir):
    proc = subprocess.run(
        [sys.executable, "-W", "default", "-c", CAPTURE, str(fmu_dir / "WingRock.fmu")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "UserWarning" not in proc.stderr and "dop853" not in proc.stderr, proc.stderr
    assert "LOG 1 UserWarning: dop853: step size becomes too small" in proc.stdout, proc.stdout
    assert "refused:" in proc.stdout


# ---------------------------------------------------------------------------- a plant of one's own
#: A user's third-order plant (q1' = q2, q2' = q3, q3' = force - 2 q1), initial state q0[1..3].
USER_PLANT = """
import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class UserTriplePlant(Fmi2Slave):
    author = "a user"
    description = "a chain of three integrators with a position feedback, the user's own names"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.force = 0.0
        self.q = [0.0, 0.0, 0.0]
        self.q0 = [0.0, 0.0, 0.0]
        cont = Fmi2Variability.continuous
        self.register_variable(Real("force", causality=Fmi2Causality.input, variability=cont))
        for i in range(3):
            self.register_variable(
                Real(
                    f"q0[{i + 1}]",
                    causality=Fmi2Causality.parameter,
                    variability=Fmi2Variability.fixed,
                    getter=lambda i=i: self.q0[i],
                    setter=lambda v, i=i: self._set_q0(i, v),
                )
            )
            self.register_variable(
                Real(
                    f"q{i + 1}",
                    causality=Fmi2Causality.output,
                    variability=cont,
                    initial=Fmi2Initial.exact,
                    getter=lambda i=i: self.q[i],
                )
            )

    def _set_q0(self, i, v):
        self.q0[i] = float(v)
        self.q[i] = float(v)

    def _f(self, q):
        return [q[1], q[2], self.force - 2.0 * q[0]]

    def do_step(self, current_time, step_size):
        n = max(1, math.ceil(step_size / 1e-4))
        h = step_size / n
        q = list(self.q)
        for _ in range(n):
            k1 = self._f(q)
            k2 = self._f([a + 0.5 * h * b for a, b in zip(q, k1)])
            k3 = self._f([a + 0.5 * h * b for a, b in zip(q, k2)])
            k4 = self._f([a + h * b for a, b in zip(q, k3)])
            q = [a + h / 6.0 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(q, k1, k2, k3, k4)]
        self.q = q
        return all(math.isfinite(v) for v in q)
"""

USER_SCENARIO = """
name = "triple"
description = "a user's third-order plant FMU, no shipped model"

[plant]
fmu = "{fmu}"
connect = ["q1=x1", "q2=x2", "q3=x3", "u=force"]

[controller]
form = "normal"
n = 3
phi_n = ["x1"]

[controller.params]
mode = "prescribed"
T = 1.0
k = [4.0, 3.0, 3.0]
Gamma = [1.0]
gamma_delta = 0.01
gamma_rho = 0.01
eps0 = 0.1
eps_decay = 0.0
theta_hat0 = [0.0]
delta_hat0 = 0.0
rho_hat0 = 1.0
{b_lower}b_sign = 1

[simulation]
stop_time = 1.2
delta = 1e-9

[cosim]
schedule = "tau"
dtau = 0.1
h_max = 0.005

[validation]
x_tol = 1e-4
"""


@pytest.fixture(scope="module")
def user_plant(tmp_path_factory) -> Path:
    """The user's plant FMU, built once."""
    from pythonfmu.builder import FmuBuilder

    src = tmp_path_factory.mktemp("user_src")
    script = src / "user_triple_plant.py"
    script.write_text(textwrap.dedent(USER_PLANT).lstrip())
    out = tmp_path_factory.mktemp("user_fmus")
    return Path(FmuBuilder.build_FMU(script, dest=out))


def write_scenario(folder: Path, fmu: Path, *, b_lower: bool = True) -> Path:
    path = folder / "triple.toml"
    text = USER_SCENARIO.replace("{fmu}", str(fmu)).replace("{b_lower}", "b_lower = 1.0\n" if b_lower else "")
    path.write_text(text)
    return path


def test_user_plant_fmu_from_a_scenario_with_set_initial_state(capsys, user_plant, fmu_dir, tmp_path):
    scenario = write_scenario(tmp_path, user_plant)
    code, out, err = run_cli(
        capsys, "run", str(scenario), "--set", "q0=[0.3,-0.2,0.1]", "--fmu-dir", str(fmu_dir),
        "--out", str(tmp_path / "out"),
    )  # fmt: skip
    assert "Traceback" not in out + err
    data = read_csv(str(tmp_path / "out" / "triple_cosim.csv"))
    assert (data["x1"][0], data["x2"][0], data["x3"][0]) == (0.3, -0.2, 0.1)
    assert "status finished" in out and "no reference comparison" in out
    assert code == 0, out + err
    assert out.strip().splitlines()[-1].startswith("verdict: met"), out
    # an unknown FMU variable is refused by name, with the FMU's own names
    code, out, err = run_cli(
        capsys, "run", str(scenario), "--set", "plant.nope=1", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path)
    )
    one_error_line(code, err, "plant.nope", "q0[1], q0[2], q0[3]")
    code, out, err = run_cli(
        capsys, "run", str(scenario), "--set", "q0=[1,2]", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path)
    )
    one_error_line(code, err, "q0 = [1, 2]", "3 numbers")


def test_user_plant_scenario_without_b_lower(capsys, user_plant, fmu_dir, tmp_path):
    scenario = write_scenario(tmp_path, user_plant, b_lower=False)
    code, out, err = run_cli(capsys, "run", str(scenario), "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "o"))
    one_error_line(code, err, "needs b_lower", "plant FMU")
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------------- the README
def readme_python_snippet() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Python API", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, blocks
    return blocks[0]


def test_readme_snippet_runs_in_an_empty_folder(tmp_path):
    work = tmp_path / "empty"
    work.mkdir()
    proc = subprocess.run(
        [sys.executable, "-c", readme_python_snippet()], capture_output=True, text=True, cwd=work, timeout=600
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "verdict: met" in proc.stdout
    assert (work / "out" / "wing-rock.csv").is_file() and (work / "out" / "wing-rock.png").is_file()
    assert (work / "build" / "fmus" / "WingRockController.fmu").is_file()


def test_readme_links_stay_inside_the_repository():
    text = (ROOT / "README.md").read_text()
    targets = re.findall(r"\]\(([^)\s]+)", text)
    assert targets, "no links found"
    for target in targets:
        assert "://" not in target and not target.startswith(".."), target
        assert (ROOT / target.split("#", 1)[0]).exists(), target
    assert "issue" not in text.lower()
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


# ---------------------------------------------------------------------------- while the run goes
def test_step_far_over_the_hint_warns_once(capsys, fmu_dir, tmp_path):
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--schedule", "fixed", "--h", "0.2", "--no-reference",
        "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert code == 1
    hints = [line for line in err.splitlines() if "recommended h_next" in line]
    assert len(hints) == 1 and hints[0].startswith("ptac-cosim: warning: the master's step h = 0.2 at t = 0.2")


def test_an_interrupted_run_keeps_its_trajectory(fmu_dir, tmp_path, monkeypatch):
    from ptac_cosim.engines import run as cosim
    from ptac_cosim.fmus import fmi
    from ptac_cosim.results import progress

    def interrupt(self, t):
        self.steps += 1
        if self.steps == 50:
            raise KeyboardInterrupt

    monkeypatch.setattr(progress.RunProgress, "__call__", interrupt)
    before = set(fmi._HANDLERS)
    csv = tmp_path / "partial" / "run.csv"
    with pytest.raises(KeyboardInterrupt):
        cosim.run("wing-rock", fmu_dir=fmu_dir, progress=True, csv=csv)
    assert set(fmi._HANDLERS) == before  # the instances were freed
    data = read_csv(str(csv))
    assert len(data) == 50 and data["time"][0] == 0.0 and data["time"][-1] > 0
    assert {"x1", "x2", "u", "h_next", "h"} <= set(data.dtype.names)


def test_mode_ordering_gives_the_reason_where_it_does_not_hold():
    import numpy as np

    from ptac_cosim.cli import _ordering

    class Run:
        def __init__(self, norm, mu):
            self.data = np.array([(0.0, mu), (3.0, mu)], dtype=[("time", float), ("mu", float)])
            self._norm = norm

        def norm_at(self, t):
            return self._norm

    runs = [("prescribed", Run(1e-3, 2.0)), ("super-exponential", Run(1e-4, 2.7)), ("exponential", Run(1e-2, 1.0))]
    text = _ordering(runs, 0.25, T=0.5)
    assert text.startswith("does not hold — prescribed 0.001 > super-exponential 0.0001: the super-exponential law")
    assert "∫μ dt = 0.675 against 0.5; μ(t) = 2.7 against 2)" in text
    runs[1] = ("super-exponential", Run(1e-4, 1.5))
    assert "with less accumulated gain (∫μ dt = 0.375 against 0.5)" in _ordering(runs, 0.25, T=0.5)
    assert "after T the prescribed-time law is off" in _ordering(runs, 2.0, T=0.5)
    assert _ordering([("prescribed", Run(1e-5, 2.0)), ("exponential", Run(1e-2, 1.0))], 0.25, T=0.5) == "holds"


# ---------------------------------------------------------------------------- figures
def _drawn_figure(monkeypatch, draw):
    """Run ``draw()`` and return the matplotlib figure it saved."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    saved = []
    original = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: (saved.append(self), original(self, *a, **k))[1])
    draw()
    assert len(saved) == 1
    return saved[0]


def test_cosim_figure_labels_steps_reference_and_estimate_axes(monkeypatch, fmu_dir, tmp_path):
    from ptac_cosim import simulate
    from ptac_cosim.engines import run as cosim

    r = cosim.run("wing-rock", fmu_dir=fmu_dir)
    ref = simulate(r.experiment, engine="reference")
    fig = _drawn_figure(monkeypatch, lambda: r.plot(tmp_path / "f.png", reference=ref))
    axes = {ax.get_ylabel(): ax for ax in fig.get_axes()}
    assert {"x1: roll angle φ [rad]", "x2: roll rate p [rad/s]", "u: aileron input C_δA [–]", "h [s]"} <= set(axes)
    u_ax = axes["u: aileron input C_δA [–]"]
    assert any(line.get_drawstyle() == "steps-post" for line in u_ax.get_lines())  # u is drawn held
    for ax in (axes["x1: roll angle φ [rad]"], u_ax):
        assert "reference (monolithic)" in [t.get_text() for t in ax.get_legend().get_texts()]
        assert any(t.get_text() == "T = 0.5 s" for t in ax.texts)  # T marked and labelled
    estimates = [ax for label, ax in axes.items() if "estimate" in label]
    assert len(estimates) == 4  # theta_hat_1, theta_hat_2, delta_hat, rho_hat: one axis each
    assert any("‖x‖₂" in label for label in axes)  # the norm is named (was "‖x‖∞")


def test_modes_figure_window_and_long_run(monkeypatch, tmp_path):
    import numpy as np

    from ptac_cosim.results.plotting import plot_modes

    t = np.linspace(0, 10, 1001)
    names = ["time", "x1", "x2", "u", "rho_hat"]
    runs = []
    for mode, rate in (("prescribed", 3.0), ("exponential", 1.0)):
        x = np.exp(-rate * t)
        data = np.zeros(len(t), dtype=[(n, float) for n in names])
        data["time"], data["x1"], data["x2"], data["u"], data["rho_hat"] = t, x, -x, -x, 1 + 0 * t
        runs.append((mode, data))
    fig = _drawn_figure(monkeypatch, lambda: plot_modes(runs, tmp_path / "m.png", title="m", T=0.5))
    axes = fig.get_axes()
    assert len(axes) == 6  # x1, x2, u, norm on [0, 2T]; rho_hat; norm over the whole run: no empty panel
    assert [ax.get_xlim() for ax in axes[:5]] == [(0.0, 1.0)] * 5
    assert axes[5].get_xlim() == (0.0, 10.0)
    assert all(any(txt.get_text() == "T = 0.5 s" for txt in ax.texts) for ax in axes)


def test_plant_option_with_set_reaches_the_fmu_by_its_own_names(capsys, user_plant, fmu_dir, tmp_path):
    wiring = ["--connect", "q1=x1", "--connect", "q2=x2", "--connect", "q3=x3", "--connect", "u=force"]
    code, out, err = run_cli(
        capsys, "run", "benchmark", "--plant", str(user_plant), *wiring, "--set", "q0=[0.25,0,-0.1]",
        "--set", "T=1.5", "--no-reference", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert code in (0, 1) and "Traceback" not in out + err, out + err
    data = read_csv(str(tmp_path / "benchmark_cosim.csv"))
    assert (data["x1"][0], data["x2"][0], data["x3"][0]) == (0.25, 0.0, -0.1)
    assert out.strip().splitlines()[-1].startswith("verdict: ")
    # the scenario's own plant values do not reach that FMU: refused, naming what it has
    code, out, err = run_cli(
        capsys, "run", "benchmark", "--plant", str(user_plant), *wiring, "--set", "x0=[1,0,0]",
        "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "refused"),
    )  # fmt: skip
    one_error_line(code, err, "plant values apply to the scenario's own plant FMU", "force, q0[1], q0[2], q0[3]")
    assert not (tmp_path / "refused").exists()


def test_infinite_horizon_verdict_is_at_the_stop_time(fmu_dir):
    from ptac_cosim.engines import run as cosim

    r = cosim.run("wing-rock", mode="asymptotic", fmu_dir=fmu_dir)
    v = r.verdict()
    assert v.met, v.line()
    assert "at the stop time 10 s" in v.line() and "≤ tol = 1e-09" in v.line()  # was "≤ x_tol = 1e-09"


def test_set_names_go_to_the_plant_fmu_or_the_scenario(user_plant):
    from ptac_cosim.config.errors import ScenarioError
    from ptac_cosim.config.plant_fmu import split_plant_overrides
    from ptac_cosim.config.scenario import value_paths

    pairs = [("T", 1.5), ("q0", [1.0, 2.0, 3.0]), ("plant.force", 0.5), ("x0", [1, 0, 0])]
    scenario, fmu = split_plant_overrides(pairs, user_plant, external=False, scenario_paths=value_paths("benchmark"))
    assert scenario == [("T", 1.5), ("x0", [1, 0, 0])]
    assert fmu == {"q0[1]": 1.0, "q0[2]": 2.0, "q0[3]": 3.0, "force": 0.5}
    # an unprefixed name that is also a scenario value outside [plant] stays the scenario's
    scenario, fmu = split_plant_overrides(
        [("q0", [1.0, 2.0, 3.0])], user_plant, external=False, scenario_paths=["controller.params.q0"]
    )
    assert scenario == [("q0", [1.0, 2.0, 3.0])] and fmu == {}
    with pytest.raises(ScenarioError, match="has no parameter or input 'nope'"):
        split_plant_overrides([("plant.start.nope", 1.0)], user_plant, external=True)

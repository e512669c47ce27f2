"""``ptac-cosim run``: invalid input ends in one line on stderr and exit status 2 (never a
traceback), ``--help`` lists every option, and the happy path writes its files and prints the
summary and the reference comparison.

The error cases run ``ptac_cosim.cli.main`` in-process: none of them instantiates an FMU (the
check fails before the run), and the mismatched plant FMU built here is only read, never run.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ptac_cosim.cli import main

#: a user's plant whose variables do not match the controller's (aileron; roll, roll_rate)
MISMATCH_PLANT = """
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class CliMismatchPlant(Fmi2Slave):
    author = "a user"
    description = "roll dynamics with the user's own names (never run by these tests)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.aileron = 0.0
        self.roll = 0.2
        self.roll_rate = 0.0
        cont = Fmi2Variability.continuous
        self.register_variable(Real("aileron", causality=Fmi2Causality.input, variability=cont))
        for name in ("roll", "roll_rate"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.output, variability=cont, initial=Fmi2Initial.exact)
            )

    def do_step(self, current_time, step_size):
        return True
"""


@pytest.fixture(scope="session")
def mismatch_plant(tmp_path_factory) -> Path:
    from pythonfmu.builder import FmuBuilder

    src = tmp_path_factory.mktemp("cli_src")
    script = src / "cli_mismatch_plant.py"
    script.write_text(textwrap.dedent(MISMATCH_PLANT).lstrip())
    out = tmp_path_factory.mktemp("cli_test_fmus")
    return Path(FmuBuilder.build_FMU(script, dest=out, canGetAndSetFMUstate=True, canSerializeFMUstate=True))


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def assert_usage_error(code: int, out: str, err: str, *parts: str) -> None:
    assert code == 2, f"exit {code}\nstdout: {out}\nstderr: {err}"
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("ptac-cosim: error: "), err
    assert "Traceback" not in out + err
    for part in parts:
        assert part in lines[0], (part, lines[0])


# ---------------------------------------------------------------------------- invalid input
BAD_ARGS = {
    "unknown scenario": (["run", "no-such-scenario"], ["unknown scenario 'no-such-scenario'"]),
    "delta=0": (["run", "wing-rock", "--delta", "0"], ["--delta = 0.0", "[1e-12, 1)"]),
    "delta=-1": (["run", "wing-rock", "--delta", "-1"], ["--delta = -1.0", "[1e-12, 1)"]),
    "delta=1": (["run", "wing-rock", "--delta", "1"], ["--delta = 1.0"]),
    "dtau=0": (["run", "wing-rock", "--dtau", "0"], ["--dtau = 0.0", "> 0"]),
    "dtau<0": (["run", "wing-rock", "--dtau", "-0.1"], ["--dtau = -0.1", "> 0"]),
    "h-max=nan": (["run", "wing-rock", "--h-max", "nan"], ["--h-max = nan", "finite"]),
    "h-max=inf": (["run", "wing-rock", "--h-max", "inf"], ["--h-max = inf", "finite"]),
    "h=0": (["run", "wing-rock", "--schedule", "fixed", "--h", "0"], ["--h = 0.0"]),
    "stop_time < T": (["run", "wing-rock", "--set", "stop_time=0.2"], ["stop_time = 0.2", "T = 0.5"]),
    "bad override": (["run", "wing-rock", "--set", "no_such_value=1"], ["no_such_value"]),
    "tau needs prescribed": (
        ["run", "wing-rock", "--schedule", "tau", "--mode", "exponential"],
        ["schedule = 'tau'", "prescribed-time mode only"],
    ),
    "connect without plant": (["run", "wing-rock", "--connect", "x1=x1"], ["--connect", "--plant"]),
    "missing plant file": (["run", "wing-rock", "--plant", "{tmp}/missing.fmu"], ["missing.fmu", "no such FMU file"]),
    "step_budget=0": (["run", "wing-rock", "--set", "cosim.step_budget=0"], ["step_budget = 0", "integer >= 1"]),
}


@pytest.mark.parametrize("case", list(BAD_ARGS))
def test_run_invalid_input(capsys, fmu_dir, tmp_path, case):
    args, parts = BAD_ARGS[case]
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    code, out, err = run_cli(capsys, *args, "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "out"))
    assert_usage_error(code, out, err, *parts)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_run_unknown_variable_in_connect(capsys, fmu_dir, tmp_path):
    plant = fmu_dir / "WingRock.fmu"
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--plant", str(plant), "--connect", "phi=x1",
        "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert_usage_error(code, out, err, "--connect phi=x1", "'phi'", "plant outputs: x1, x2")


def test_run_connect_without_equals(capsys, fmu_dir, tmp_path):
    plant = fmu_dir / "WingRock.fmu"
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--plant", str(plant), "--connect", "x1",
        "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert_usage_error(code, out, err, "--connect 'x1'", "OUT=IN")


def test_run_mismatched_plant_without_connect(capsys, fmu_dir, mismatch_plant, tmp_path):
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--plant", str(mismatch_plant),
        "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert_usage_error(code, out, err, "unconnected inputs", "plant.aileron", "controller.x1", "--connect")


def test_run_mismatched_plant_unknown_connect(capsys, fmu_dir, mismatch_plant, tmp_path):
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--plant", str(mismatch_plant), "--connect", "roll=x1",
        "--connect", "pitch=x2", "--connect", "u=aileron", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert_usage_error(code, out, err, "'pitch'", "roll, roll_rate")


def test_run_delta_below_resolution(capsys, fmu_dir, tmp_path):
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--delta", "1e-17", "--no-reference",
        "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert_usage_error(code, out, err, "--delta")


def test_run_plant_not_an_fmu(capsys, fmu_dir, tmp_path):
    bogus = tmp_path / "bogus.fmu"
    bogus.write_text("not an FMU")
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--plant", str(bogus), "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert_usage_error(code, out, err, "bogus.fmu")


def test_run_record_names_collide_after_prefix_strip(capsys, fmu_dir, tmp_path):
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--record", "controller.u", "u", "--no-reference",
        "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert code in (0, 2) and "Traceback" not in out + err
    if code == 2:
        assert_usage_error(code, out, err, "u")


@pytest.mark.parametrize("record", [["u"], ["plant.x1", "u"]], ids=["u", "plant.x1+u"])
def test_run_record_without_states(capsys, fmu_dir, tmp_path, record):
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--record", *record, "--no-reference",
        "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert code in (0, 2) and "Traceback" not in out + err
    if code == 0:
        assert "status finished" in out


@pytest.mark.filterwarnings("ignore:No artists with labels found")  # plotting.py: no estimates recorded
def test_run_record_subset(capsys, fmu_dir, tmp_path):
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--record", "x1", "x2", "u", "--no-reference",
        "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert code == 0, out + err
    from fmpy.util import read_csv

    assert read_csv(str(tmp_path / "wing-rock_cosim.csv")).dtype.names == ("time", "x1", "x2", "u", "h")


def test_run_record_unknown_name(capsys, fmu_dir, tmp_path):
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--record", "x1", "nope", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert_usage_error(code, out, err, "'nope'")


def test_run_error_end_to_end_no_traceback(fmu_dir, tmp_path):
    """The console script itself: one line, exit 2, no traceback."""
    exe = Path(sys.executable).with_name("ptac-cosim")
    cmd = [str(exe)] if exe.is_file() else [sys.executable, "-m", "ptac_cosim.cli"]
    proc = subprocess.run(
        [*cmd, "run", "wing-rock", "--dtau", "-0.1", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert_usage_error(proc.returncode, proc.stdout, proc.stderr, "--dtau = -0.1")


# ---------------------------------------------------------------------------- help
def test_run_help(capsys):
    with pytest.raises(SystemExit) as info:
        main(["run", "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for option in (
        "--mode", "--schedule", "--dtau", "--h-max", "--h ", "--delta", "--plant", "--connect", "--set", "--out",
        "--record", "--fmu-dir", "--no-reference", "tau", "fixed", "hinted",
    ):  # fmt: skip
        assert option in out, option


# ---------------------------------------------------------------------------- happy path
def test_run_wing_rock(capsys, fmu_dir, tmp_path):
    code, out, err = run_cli(capsys, "run", "wing-rock", "--out", str(tmp_path), "--fmu-dir", str(fmu_dir))
    assert code == 0, out + err
    assert "Traceback" not in out + err and "error" not in err
    csv, png = tmp_path / "wing-rock_cosim.csv", tmp_path / "wing-rock_cosim.png"
    assert csv.is_file() and csv.stat().st_size > 0
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "status finished" in out
    assert "steps to T(1 - 1e-09)" in out
    assert "comparison with the monolithic reference" in out
    assert "max|u|: co-sim" in out
    for label in ("0.5T", "0.9T", "0.99T", "T(1-δ)"):
        assert label in out, label
    assert f"wrote {csv}" in out and f"wrote {png}" in out

    from fmpy.util import read_csv

    data = read_csv(str(csv))
    assert data.dtype.names[0] == "time" and data["time"][-1] == 1.0
    assert {"x1", "x2", "u", "h"} <= set(data.dtype.names)


def test_run_stops_at_its_step_budget_with_what_to_change(capsys, fmu_dir, tmp_path):
    """Issue 21: a run that would need more steps than ``[cosim] step_budget`` stops with a verdict
    naming the time, the hint, the gain K and what to change; exit 1, the CSV kept."""
    code, out, err = run_cli(
        capsys, "run", "wing-rock", "--no-reference", "--set", "cosim.step_budget=20",
        "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
    )  # fmt: skip
    assert code == 1 and "Traceback" not in out + err, out + err
    verdict = next(line for line in out.splitlines() if line.startswith("verdict:"))
    parts = ("NOT met", "step budget of 20 steps", "at t = 0.2", "h_next = ", "gain K = ", "a larger T", "step_budget")
    for part in parts:
        assert part in verdict, (part, verdict)
    rows = (tmp_path / "wing-rock_cosim.csv").read_text().splitlines()
    assert len(rows) >= 20  # the header and the points up to the budget's end

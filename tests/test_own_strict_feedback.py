"""A user's own strict-feedback plants (issue 21): the pythonfmu plant FMUs of docs/examples/escape2
(n = 2, T = 1) and escape3 (n = 3, T = 2), each with finite escape time in open loop, built from
their sources as docs/own-strict-feedback.md says, and their ``[plant] fmu`` scenarios without a
``[cosim]`` table run at the project's defaults.

Lean: the FMUs are built once; the open loop is the plant FMU alone; the closed loop is one small
draw and two large draws (‖x(0)‖ ≈ 2.5–3, of the seed-1 draws of ``benchmarks/own_strict_feedback.py``,
which runs all 200) per plant.
"""

from __future__ import annotations

import importlib.util
import math
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "docs" / "examples"
PLANTS = ("escape2", "escape3")
#: n, the FMU's class, the open-loop escape time from x(0) = (1, 0[, 0]): x1 = 1 / (1 − ∫₀ᵗ θ)
#: with ∫₀ᵗ θ = 2t + (1 − cos 3t)/3 (escape2), t + (1 − cos 2t)/4 (escape3).
FACTS = {
    "escape2": (2, "Escape2Plant", lambda t: 2 * t + (1 - math.cos(3 * t)) / 3),
    "escape3": (3, "Escape3Plant", lambda t: t + (1 - math.cos(2 * t)) / 4),
}
#: The large draws each plant must meet at the defaults (indices into the seed-1 list of 200):
#: escape2 draw 13 (‖x0‖ 2.77) and 189 (2.89), escape3 draw 0 (2.95) and 45 (3.00).
LARGE_DRAWS = {"escape2": (13, 189), "escape3": (0, 45)}


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


builder = _load("build_plants", EXAMPLES / "build_plants.py")
bench = _load("own_strict_feedback", ROOT / "benchmarks" / "own_strict_feedback.py")


@pytest.fixture(scope="module")
def examples(tmp_path_factory) -> dict[str, Path]:
    """Each example's scenario copied into a folder of its own, its plant FMU built beside it by
    the documented builder (the scenario names ``fmu = "<Class>.fmu"``, relative to itself)."""
    out = {}
    for plant in PLANTS:
        folder = tmp_path_factory.mktemp(plant)
        fmu = builder.build_plant(EXAMPLES / plant / f"{plant}_plant.py", folder)
        assert fmu.name == f"{FACTS[plant][1]}.fmu" and fmu.is_file()
        out[plant] = Path(shutil.copy(EXAMPLES / plant / f"{plant}.toml", folder))
    return out


def _fmu(examples, plant: str) -> Path:
    return examples[plant].parent / f"{FACTS[plant][1]}.fmu"


@pytest.mark.parametrize("plant", PLANTS)
def test_the_plant_fmu_and_its_scenario(examples, plant):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    n, cls, _ = FACTS[plant]
    fmu = _fmu(examples, plant)
    assert not validate_fmu(str(fmu))
    md = read_model_description(str(fmu))
    assert md.coSimulation.modelIdentifier == cls and md.coSimulation.canGetAndSetFMUstate
    by = {(v.causality, v.name) for v in md.modelVariables}
    states = [f"x{i}" for i in range(1, n + 1)]
    assert by == {("input", "u"), *(("output", x) for x in states), *(("parameter", f"{x}_0") for x in states)}
    tree = tomllib.loads(examples[plant].read_text())
    assert "cosim" not in tree and set(tree["plant"]["start"]) == {f"{x}_0" for x in states}  # the defaults
    # a second build of an unchanged source leaves the FMU as it is
    assert builder.build_plant(EXAMPLES / plant / f"{plant}_plant.py", fmu.parent).stat().st_mtime_ns == (
        fmu.stat().st_mtime_ns
    )


def test_the_builder_refuses_an_unknown_example(capsys):
    assert builder.main(["nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "docs/examples/nope/" in err and "escape2, escape3" in err, err


@pytest.mark.parametrize("plant", PLANTS)
def test_the_open_loop_escapes_in_finite_time_and_the_fmu_refuses_the_step(examples, plant):
    """u = 0 from x(0) = (1, 0[, 0]): x1 follows 1 / (1 − ∫θ) to 1e-8 and the FMU refuses the step
    where x1 passes 1e10 (just before the escape time, before t = 1) with a logged error, no NaN."""
    from fmpy.fmi1 import FMICallException
    from scipy.optimize import brentq

    from ptac_cosim.fmus.fmi import FmuInstance

    n, _, integral = FACTS[plant]
    t_escape = brentq(lambda t: integral(t) - 1.0, 0.0, 1.0)
    start = {f"x{i}_0": (1.0 if i == 1 else 0.0) for i in range(1, n + 1)}
    states = [f"x{i}" for i in range(1, n + 1)]
    h, t, refused = 1e-3, 0.0, None
    with FmuInstance(_fmu(examples, plant), "plant") as inst:
        inst.initialize(0.0, 2.0, start_values={**start, "u": 0.0})
        assert inst.get_real(states) == [1.0] + [0.0] * (n - 1)
        for k in range(1, 1001):
            try:
                inst.do_step(t, h)
            except FMICallException:
                refused = t
                break
            t = k * h
            x = inst.get_real(states)
            if abs(t - 0.3) < 1e-12:
                assert x[0] == pytest.approx(1.0 / (1.0 - integral(0.3)), rel=1e-8)
                assert x[1:] == [0.0] * (n - 1)
            assert all(math.isfinite(v) for v in x)
        messages = [r.message for r in inst.log]
    assert refused is not None, f"no refusal up to t = {t}"
    assert refused < 1.0 and abs(refused - t_escape) < 2 * h, (refused, t_escape)
    assert any("the state escapes" in m for m in messages), messages


@pytest.mark.parametrize("plant", PLANTS)
def test_a_non_finite_input_is_refused(examples, plant):
    from fmpy.fmi1 import FMICallException

    from ptac_cosim.fmus.fmi import FmuInstance

    with FmuInstance(_fmu(examples, plant), "plant") as inst:
        inst.initialize(0.0, 2.0, start_values={"x1_0": 0.5})
        inst.set({"u": float("nan")})
        with pytest.raises(FMICallException):
            inst.do_step(0.0, 0.01)
        assert any("non-finite u = nan" in r.message for r in inst.log), [r.message for r in inst.log]


def test_the_draws_are_the_seed_1_list():
    draws = bench.ball_draws(3, 200, radius=3.0, seed=1)
    norms = np.linalg.norm(draws, axis=1)
    assert len(draws) == 200 and norms.max() <= 3.0 and norms.min() > 0
    rng = np.random.default_rng(1)
    v = rng.normal(size=3)
    assert draws[0] == pytest.approx(list(v / np.linalg.norm(v) * 3 * rng.uniform() ** (1 / 3)), rel=1e-15)
    for plant, picks in LARGE_DRAWS.items():
        n = FACTS[plant][0]
        assert all(2.5 <= np.linalg.norm(bench.ball_draws(n, 200)[i]) <= 3.0 for i in picks), plant


def _closed_loop(examples, plant: str, x0: list[float], fmu_dir: Path):
    from ptac_cosim import experiment, simulate

    exp = experiment(examples[plant], overrides=[(name, v) for name, v in bench.draw_values(x0)])
    assert exp.settings.sources["schedule"] == "default" and exp.settings.schedule == "tau"
    return simulate(exp, fmu_dir=fmu_dir)


def _cases():
    for plant in PLANTS:
        n = FACTS[plant][0]
        yield pytest.param(plant, "small", [1.0] + [0.0] * (n - 1), id=f"{plant}-x0=e1")
        draws = bench.ball_draws(n, 200)
        for i in LARGE_DRAWS[plant]:
            yield pytest.param(plant, f"draw {i}", draws[i], id=f"{plant}-draw{i}")


@pytest.mark.parametrize(("plant", "label", "x0"), list(_cases()))
def test_closed_loop_meets_at_the_defaults(examples, plant, label, x0, tmp_path_factory):
    """The real co-simulation (controller FMU built by the project, the user's plant FMU) at the
    default schedule meets the prescribed-time property: the run finished and
    ‖x(T(1 − δ))‖₂ ≤ 1e-6·max(1, ‖x(0)‖₂)."""
    traj = _closed_loop(examples, plant, x0, tmp_path_factory.getbasetemp() / "own_sf_fmus")
    assert traj.data["x1"][0] == x0[0] and traj.norm()[0] == pytest.approx(np.linalg.norm(x0), rel=1e-12)
    verdict = traj.verdict()
    assert verdict.met, f"{plant} {label} (|x0| = {np.linalg.norm(x0):.3f}): {traj.status}: {verdict.line()}"
    exp = traj.experiment
    assert traj.norm_at(exp.t_check) <= 1e-6 * max(1.0, traj.norm()[0])

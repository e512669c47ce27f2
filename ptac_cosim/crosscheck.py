"""FMI cross-check files for the built FMUs, from the monolithic reference.

For each shipped scenario, one folder per FMU in the layout of the FMI cross-check rules::

    <DIR>/<Model>/<Model>.fmu       the FMU
    <DIR>/<Model>/<Model>_in.csv    its inputs recorded from the reference
                                    (controller: x1..xn; plant: u)
    <DIR>/<Model>/<Model>_ref.csv   its outputs in the reference
                                    (controller: u, estimates, s or z, mu; plant: x1..xn)
    <DIR>/<Model>/<Model>_ref.opt   StartTime, StopTime, StepSize, RelTol
    <DIR>/<Model>/ReadMe.md         what the files are and how they were made

An FMU run alone with ``simulate_fmu(fmu, input=<_in.csv>, output_interval=StepSize)``
reproduces ``_ref.csv`` within fmpy's ``validate_signal`` bands (tested).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from .fmu_build import DEFAULT_OUT, build_fmu, scenario_targets
from .reference import ReferenceResult, simulate_reference
from .scenario import Scenario, load_scenario, scenario_names

__all__ = ["write_cross_check", "cross_check_step", "controller_ref_fields"]


def cross_check_step(scn: Scenario) -> float:
    """The communication step of the cross-check runs: 10,000 steps over the run.

    Replaying the reference u into a plant in open loop amplifies the zero-order-hold error
    of the input (the benchmark plant is unstable without feedback, and both are after T),
    so the replay needs a fine step to stay inside the bands.
    """
    return scn.stop_time / 10000


def controller_ref_fields(data: np.ndarray) -> list[str]:
    """The controller outputs that the reference records."""
    skip = {"time"} | {n for n in data.dtype.names if n.startswith("x")}
    return [n for n in data.dtype.names if n not in skip]


def _write(path: Path, data: np.ndarray, names: list[str]) -> None:
    from fmpy.util import write_csv

    write_csv(path, data, columns=names)


def _readme(model: str, kind: str, scn: Scenario, ref: ReferenceResult, step: float) -> str:
    inputs = "x1..xn (the reference states)" if kind == "controller" else "u (the reference control)"
    outputs = ", ".join(controller_ref_fields(ref.data)) if kind == "controller" else "x1..xn"
    return f"""# {model} — cross-check files

FMU built by ptac-cosim from scenario `{scn.name}` (mode {scn.mode}, T = {scn.params.T:g} s).

* `{model}_in.csv`: the FMU's inputs, {inputs}, recorded from the monolithic reference
  (python-control, {ref.stats["method"]}, rtol {ref.stats["rtol"]:g}, atol {ref.stats["atol"]:g}).
* `{model}_ref.csv`: the FMU's outputs in the same reference run: {outputs}.
* `{model}_ref.opt`: StartTime 0, StopTime {scn.stop_time:g}, StepSize {step:g}, RelTol 1e-4.

The reference integrates the prescribed-time phase up to T(1 - {scn.delta:g}) and then the
non-stop phase (u = 0, estimates frozen). Simulating the FMU alone with these inputs on the
StepSize grid reproduces the reference within fmpy's `validate_signal` bands.
"""


def write_cross_check(
    out_dir: Path, *, fmu_dir: Path = DEFAULT_OUT, scenarios: list[str] | None = None, progress=print
) -> list[Path]:
    """Write the cross-check folders of the shipped scenarios' FMUs; returns the folders."""
    out_dir = Path(out_dir)
    folders = []
    for name in scenarios or scenario_names():
        scn = load_scenario(name)
        ref = simulate_reference(scn)
        step = cross_check_step(scn)
        for target in scenario_targets(scn):
            rec = build_fmu(target, fmu_dir)
            folder = out_dir / target.model
            folder.mkdir(parents=True, exist_ok=True)
            shutil.copy2(rec.path, folder / f"{target.model}.fmu")
            states = list(scn.plant.state_names)
            if target.kind == "controller":
                _write(folder / f"{target.model}_in.csv", ref.data, states)
                _write(folder / f"{target.model}_ref.csv", ref.data, controller_ref_fields(ref.data))
            else:
                _write(folder / f"{target.model}_in.csv", ref.data, ["u"])
                _write(folder / f"{target.model}_ref.csv", ref.data, states)
            (folder / f"{target.model}_ref.opt").write_text(
                f"StartTime, 0.0\nStopTime, {scn.stop_time!r}\nStepSize, {step!r}\nRelTol, 0.0001\n"
            )
            (folder / "ReadMe.md").write_text(_readme(target.model, target.kind, scn, ref, step))
            if progress:
                progress(f"cross-check {target.model:<22} {folder}")
            folders.append(folder)
    return folders

"""FMI cross-check files for the built FMUs, in the layout of the FMI cross-check rules (4.1).

``ptac-cosim build --cross-check DIR`` writes, for each shipped scenario's FMUs (of the build's
``--target``; with ``--fmi-version 3`` the FMI 3.0 ones, under ``fmus/3.0/cs/``)::

    DIR/fmus/<2.0|3.0>/cs/<platform>/ptac-cosim/<version>/<Model>/
        <Model>.fmu       the FMU
        <Model>_in.csv    its inputs, from the monolithic reference run
                          (controller: x1..xn; plant: u), linearly interpolated by importers
        <Model>_ref.csv   the FMU's own simulation with those inputs: fmpy's simulate_fmu on
                          the StepSize grid, from StartTime to exactly StopTime
                          (controller: u, estimates, diagnostics, mu, gain, h_next; plant: x1..xn)
        <Model>_ref.opt   StartTime, StopTime, StepSize, RelTol
        ReadMe.md         what the files are and how they were made

The grid is StopTime/8192 (plants) or StopTime/4096 (controllers) — a power-of-two fraction,
so ``start + k·StepSize`` lands exactly on StopTime (StopTime/10000 ended the Benchmark runs
at 2.9999999999999996, which ``fmpy.cross_check.validate_result`` rejects). The CSV files follow the rules' Appendix B
(quoted names, unquoted C literals, under 1 MB). <platform> is fmpy's name of this platform
(FMI 2.0: ``linux64`` ...; FMI 3.0: ``x86_64-linux`` ...), <version> this package's version.

:func:`write_references` writes the monolithic reference per FMU (``<Model>_ref.csv``, flat),
which ``ptac-cosim validate`` compares co-simulations with (``ptac_cosim/data/references/``).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from ..config.scenario import Scenario, load_scenario, scenario_names
from ..config.version import __version__
from ..engines.reference import simulate_reference
from ..fmus.build import DEFAULT_OUT, backend_dir, build_fmu
from ..fmus.targets import scenario_targets
from ..results.trajectory import Trajectory

__all__ = [
    "write_cross_check",
    "write_references",
    "cross_check_step",
    "controller_ref_fields",
    "tree_dir",
    "TOOL",
    "GRID_STEPS",
]

TOOL = "ptac-cosim"
#: Steps of the cross-check grid over [0, StopTime] by FMU kind (powers of two: the grid ends on
#: StopTime). A plant replaying the reference u runs in open loop — unstable for the benchmark,
#: and both after T — so its replay needs the finer grid; the controllers' files have more columns.
GRID_STEPS = {"plant": 8192, "controller": 4096}


def cross_check_step(scn: Scenario, kind: str = "plant") -> float:
    """The StepSize of a scenario's cross-check run of an FMU kind: StopTime / :data:`GRID_STEPS`."""
    return scn.stop_time / GRID_STEPS[kind]


def controller_ref_fields(data: np.ndarray) -> list[str]:
    """The controller outputs that the monolithic reference records."""
    skip = {"time"} | {n for n in data.dtype.names if n.startswith("x")}
    return [n for n in data.dtype.names if n not in skip]


def tree_dir(
    out_dir: str | Path, *, platform: str | None = None, version: str = __version__, fmi_version: int = 2
) -> Path:
    """``<out_dir>/fmus/<2.0|3.0>/cs/<platform>/ptac-cosim/<version>``: where the model folders go
    (the platform by fmpy's name of this one: ``linux64`` for FMI 2.0, ``x86_64-linux`` for 3.0)."""
    import fmpy

    default = fmpy.platform if fmi_version == 2 else fmpy.platform_tuple
    return Path(out_dir) / "fmus" / f"{fmi_version}.0" / "cs" / (platform or default) / TOOL / version


def write_csv(path: Path, data: np.ndarray, names: list[str], *, digits: int = 17) -> Path:
    """A CSV file by the cross-check rules: ``"time"`` and the quoted names, then C literals."""
    cols = ["time", *names]
    with open(path, "w") as f:
        f.write(",".join(f'"{n}"' for n in cols) + "\n")
        block = np.column_stack([np.asarray(data[n], dtype=float) for n in cols])
        np.savetxt(f, block, delimiter=",", fmt=["%.17g"] + [f"%.{digits}g"] * len(names))
    return path


def _readme(
    model: str,
    kind: str,
    scn: Scenario,
    ref: Trajectory,
    step: float,
    outputs: list[str],
    backend: str = "pythonfmu",
    fmi_version: int = 2,
) -> str:
    inputs = "x1..xn (the reference states)" if kind == "controller" else "u (the reference control)"
    runtime = (
        "The FMU runs Python: the importing process needs Python 3 with numpy and scipy (pythonfmu FMU)."
        if backend == "pythonfmu"
        else "The FMU is native C (its sources/ are included): it needs only the C runtime."
    )
    return f"""# {model} — FMI cross-check files

FMI {fmi_version}.0 co-simulation FMU exported by ptac-cosim {__version__} ({backend}) from scenario
`{scn.name}` (mode {scn.mode}, T = {scn.params.T:g} s).

* `{model}_in.csv`: the FMU's inputs, {inputs}, recorded from the monolithic reference
  (python-control, {ref.stats["method"]}, rtol {ref.stats["rtol"]:g}, atol {ref.stats["atol"]:g});
  intermediate values by linear interpolation.
* `{model}_ref.csv`: the exporting tool's own simulation of this FMU with those inputs (fmpy
  `simulate_fmu`, fixed communication step StepSize, default start values): {", ".join(outputs)}.
* `{model}_ref.opt`: StartTime 0, StopTime {scn.stop_time:g}, StepSize {step!r}, RelTol 1e-4.

{runtime}
"""


def write_cross_check(
    out_dir: str | Path,
    *,
    fmu_dir: str | Path = DEFAULT_OUT,
    scenarios: list[str] | None = None,
    platform: str | None = None,
    progress=print,
    backend: str = "pythonfmu",
    fmi_version: int = 2,
) -> list[Path]:
    """Write the cross-check tree of the shipped scenarios' FMUs; returns the model folders.

    Parameters
    ----------
    out_dir : str or Path
        The root of the tree (``fmus/...`` is created in it).
    fmu_dir : str or Path
        Where the FMUs are built (on demand).
    scenarios : list of str, optional
        Scenario names (default: every shipped one).
    platform : str, optional
        The platform folder (default: fmpy's name of this platform).
    progress : callable or None
        Called with one line per written folder.
    backend : {"pythonfmu", "native"}
        Which build of the FMUs (``native`` ones land in ``fmu_dir/native``).
    fmi_version : {2, 3}
        FMI 2.0 (``fmus/2.0/cs``) or FMI 3.0 (``fmus/3.0/cs``, native only). The FMI 3.0 runs
        step the FMUs without early return (fmpy's ``simulate_fmu``), on the same grid.

    Returns
    -------
    list of Path
    """
    from fmpy import simulate_fmu

    root = tree_dir(out_dir, platform=platform, fmi_version=fmi_version)
    build_dir = backend_dir(Path(fmu_dir), backend, fmi_version)
    folders = []
    for name in scenarios or scenario_names():
        scn = load_scenario(name)
        ref = simulate_reference(scn)
        states = list(scn.plant.state_names)
        for target in scenario_targets(scn):
            step = cross_check_step(scn, target.kind)
            rec = build_fmu(target, build_dir, backend=backend, fmi_version=fmi_version)
            model = target.model
            folder = root / model
            folder.mkdir(parents=True, exist_ok=True)
            fmu = folder / f"{model}.fmu"
            shutil.copy2(rec.path, fmu)
            inputs, outputs = (states, None) if target.kind == "controller" else (["u"], states)
            if outputs is None:
                outputs = [n for n, _ in target.config["outputs"]]
            inp = write_csv(folder / f"{model}_in.csv", ref.data, inputs)
            signals = np.genfromtxt(inp, delimiter=",", names=True, deletechars="")
            res = simulate_fmu(
                str(fmu),
                start_time=0.0,
                stop_time=scn.stop_time,
                output_interval=step,
                input=signals,
                output=outputs,
            )
            if res["time"][-1] != scn.stop_time:
                raise RuntimeError(f"{model}: the simulation ended at {res['time'][-1]!r}, not {scn.stop_time!r}")
            write_csv(folder / f"{model}_ref.csv", res, outputs, digits=12)
            (folder / f"{model}_ref.opt").write_text(
                f"StartTime, 0.0\nStopTime, {scn.stop_time!r}\nStepSize, {step!r}\nRelTol, 0.0001\n"
            )
            (folder / "ReadMe.md").write_text(
                _readme(model, target.kind, scn, ref, step, outputs, backend, fmi_version)
            )
            if progress:
                progress(f"cross-check {model:<22} {folder}")
            folders.append(folder)
    return folders


def write_references(out_dir: str | Path, *, scenarios: list[str] | None = None) -> list[Path]:
    """Write ``<Model>_ref.csv`` per FMU from the monolithic reference (what ``ptac-cosim validate``
    compares with; the committed ones are ``ptac_cosim/data/references/``); returns the files."""
    from fmpy.util import write_csv as fmpy_write_csv

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for name in scenarios or scenario_names():
        scn = load_scenario(name)
        ref = simulate_reference(scn)
        for target in scenario_targets(scn):
            fields = controller_ref_fields(ref.data) if target.kind == "controller" else list(scn.plant.state_names)
            path = out_dir / f"{target.model}_ref.csv"
            fmpy_write_csv(str(path), ref.data, columns=fields)
            files.append(path)
    return files

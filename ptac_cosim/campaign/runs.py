"""One campaign run: its task (the resolved :class:`~ptac_cosim.config.experiment.Experiment` and where
its FMUs are), its row of the table, and :func:`execute`, which a worker process calls.

A task carries its experiment — the grid point's experiment with the run's draws, resolved in
the calling process from the scenario tree read once — so a worker never reads the scenario
file. Every number of the row comes from :mod:`ptac_cosim.results.metrics`.
"""

from __future__ import annotations

import math
import os
import signal
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config.experiment import Experiment
from ..results import metrics
from .spec import CampaignSpec

__all__ = ["RunTask", "execute", "KILL_ENV"]

#: Fault injection for tests: run ids (comma-separated) whose worker kills itself at the first attempt
#: (``7*``: at every attempt).
KILL_ENV = "PTAC_CAMPAIGN_KILL"


@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs for one run (picklable; the inputs depend on (seed, run) only).

    Attributes
    ----------
    run, grid, sample : int
        The run's id i = grid·samples + sample.
    experiment : Experiment or None
        The run, resolved: the campaign's scenario with its ``[set]`` values, the grid point's
        and the draws. None when the draws made it invalid (``error`` says why).
    error : str
        Why there is no experiment (``ParameterError: ...``): the run's row is an ``error``.
    inputs : tuple of (column, value)
        The row's input columns (grid values and draws, a list value one column per entry).
    fmus, unzip : tuple of str
        The controller and plant ``.fmu`` and their extracted copies.
    fmu_key : tuple
        Identifies the FMU pair (the worker keeps one system per key).
    tol, settle_tol : float
    checkpoints : tuple of float
        Fractions of T (of the stop time without T) at which ‖x‖₂ is recorded.
    estimates : tuple of str
        The estimate columns (the law's estimates of every grid point).
    trajectory : str or None
        Where to write the run's trajectory.
    attempts_file : str or None
        The run's attempt counter (a file that grows a byte per attempt).
    kill : str
        Fault injection (tests): ``first`` or ``always`` — this run's worker kills itself.
    connect : tuple of str
        ``OUT=IN`` pairs that wire the FMU pair beyond equal names (a plant FMU's own names).
    """

    run: int
    grid: int
    sample: int
    experiment: Experiment | None
    inputs: tuple
    fmus: tuple[str, str]
    unzip: tuple[str, str]
    fmu_key: tuple
    tol: float
    settle_tol: float
    checkpoints: tuple[float, ...]
    estimates: tuple[str, ...]
    error: str = ""
    trajectory: str | None = None
    attempts_file: str | None = None
    kill: str = ""
    connect: tuple[str, ...] = ()


def columns(spec: CampaignSpec, inputs: list[str], estimates: list[str]) -> list[str]:
    """The table's columns, in order."""
    cols = ["run", "grid", "sample", *inputs, "status", "met", "xnorm_0"]
    if "checkpoints" in spec.metrics:
        cols += [f"xnorm_{c:g}T" for c in spec.checkpoints]
    cols += ["xnorm_end", "t_end"]
    cols += [m for m in ("settling_time", "max_u") if m in spec.metrics]
    cols += ["u_0"] if "max_u" in spec.metrics else []
    cols += estimates if "estimates" in spec.metrics else []
    cols += [m for m in ("steps", "step_over_hint", "wall_time") if m in spec.metrics]
    return [*cols, "attempts", "worker", "error"]


def input_items(key: str, value: Any) -> list[tuple[str, Any]]:
    """The row's columns of one input: ``key``, or ``key[1]``, ``key[2]`` ... for a list."""
    if isinstance(value, list):
        return [(f"{key}[{i + 1}]", v) for i, v in enumerate(value)]
    return [(key, value)]


def row_metrics(traj, task: RunTask) -> dict:
    """The row's metrics of one run's trajectory (see :mod:`ptac_cosim.campaign`)."""
    exp, d = traj.experiment, traj.data
    t = d["time"]
    norms = metrics.norm(d)
    # a run that recorded nothing: the experiment's own x(0)
    x0 = float(norms[0]) if len(d) else (metrics.norm_of(exp.scenario.x0) if exp.scenario.x0 else 0.0)
    t_end = exp.t_check
    if exp.is_prescribed:
        t_end = float(traj.marks.get("end_of_prescribed_phase", t_end))
    horizon = exp.T if exp.is_prescribed else exp.stop_time
    row: dict[str, Any] = {
        "status": traj.status,
        "xnorm_0": x0,
        "xnorm_end": metrics.value_at(t, norms, t_end),
        "t_end": t_end,
    }
    for frac in task.checkpoints:
        row[f"xnorm_{frac:g}T"] = metrics.value_at(t, norms, frac * horizon)
    u = d["u"] if "u" in d.dtype.names else np.zeros(len(d))
    row["max_u"] = metrics.max_abs(u)
    row["u_0"] = metrics.max_abs(u[:1])
    if traj.ok and not (math.isfinite(row["xnorm_end"]) and math.isfinite(row["max_u"])):
        row["status"] = "non-finite"
    scale = metrics.scale(x0)
    threshold = task.settle_tol * scale
    row["settling_time"] = (
        metrics.settling_time(t, norms, threshold, until=t_end)
        if row["status"] == "finished" and row["xnorm_end"] <= threshold
        else math.nan
    )
    for name in task.estimates:  # the final estimates
        row[name] = float(d[name][-1]) if len(d) and name in d.dtype.names else math.nan
    row["steps"] = traj.steps
    row["step_over_hint"] = metrics.step_over_hint(d, t_end)
    row["met"] = row["status"] == "finished" and metrics.property_check(t, norms, t_end, "T(1 − δ)", task.tol)[1]
    row["error"] = str(traj.failure) if traj.failure is not None else ""
    if row["status"] == "non-finite":
        row["error"] = "non-finite ‖x(T(1-δ))‖ or max|u| in the recorded trajectory"
    return row


#: Worker-side cache: one system per FMU pair (and extracted copies), its instances reset between runs.
_SYSTEMS: dict[tuple, Any] = {}
_MAX_SYSTEMS = 4


def _system(task: RunTask, blobs: dict | None = None):
    from ..cosim.system import CONTROLLER, PLANT, fmu_system

    system = _SYSTEMS.get(task.fmu_key)
    if system is None:
        for key in [k for k in _SYSTEMS if not all(Path(p).is_dir() for p in k[-1])]:
            _SYSTEMS.pop(key).close()  # a finished campaign's copies are gone
        while len(_SYSTEMS) >= _MAX_SYSTEMS:
            _SYSTEMS.pop(next(iter(_SYSTEMS))).close()
        fmus, unzip = (task.fmus, task.unzip) if blobs is None else _materialize(task, blobs)
        system = fmu_system(*fmus, connect=list(task.connect)).keep_instances(
            "reset", unzip_dirs=dict(zip((CONTROLLER, PLANT), unzip, strict=True))
        )
        _SYSTEMS[task.fmu_key] = system
    return system


def _materialize(task: RunTask, blobs: dict) -> tuple[tuple[str, str], tuple[str, str]]:
    """The FMU pair of a task from the bytes that travelled with it (dask): written and extracted
    once into this worker's temporary folder, under the content's hash. Returns (fmus, unzip)."""
    import hashlib
    import tempfile

    from fmpy import extract

    fmus, unzip = [], []
    for path in task.fmus:
        data = blobs[path]
        folder = Path(tempfile.gettempdir()) / "ptac_campaign_fmus" / hashlib.sha256(data).hexdigest()[:16]
        fmu, dest = folder / Path(path).name, folder / "unzip"
        if not dest.is_dir():
            folder.mkdir(parents=True, exist_ok=True)
            partial = folder / f".partial-{os.getpid()}"
            partial.with_suffix(".fmu").write_bytes(data)
            extract(str(partial.with_suffix(".fmu")), unzipdir=str(partial))
            partial.with_suffix(".fmu").replace(fmu)
            try:
                partial.rename(dest)
            except OSError:  # another worker of this machine was first
                import shutil

                shutil.rmtree(partial, ignore_errors=True)
        fmus.append(str(fmu))
        unzip.append(str(dest))
    return (fmus[0], fmus[1]), (unzip[0], unzip[1])


def _count_attempt(task: RunTask) -> int:
    if task.attempts_file is None:
        return 1
    try:
        with open(task.attempts_file, "a") as f:
            f.write("x")
            f.flush()
        return os.path.getsize(task.attempts_file)
    except OSError:
        return 1


def base_row(task: RunTask) -> dict:
    """The columns every row has: the run's id and inputs."""
    return {"run": task.run, "grid": task.grid, "sample": task.sample, **dict(task.inputs)}


def execute(task: RunTask, blobs: dict | None = None) -> dict:
    """Run one campaign run in this process and return its row (never raises for a failed run).

    ``blobs`` (a dask run) maps each of the task's FMU paths to the file's bytes: the worker runs
    its own copy of them, so the FMUs need not be on the worker's file system."""
    from ..engines.simulation import simulate

    start = time.perf_counter()
    attempt = _count_attempt(task)
    if task.kill == "always" or (task.kill == "first" and attempt <= 1):  # fault injection (tests)
        os.kill(os.getpid(), getattr(signal, "SIGKILL", signal.SIGTERM))
    row = base_row(task)
    if task.experiment is None:  # the draws made the run invalid: found when it was resolved
        row.update(status="error", met=False, error=task.error)
    else:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # overflow in a diverging run: its status says it
                traj = simulate(task.experiment, system=_system(task, blobs))
            row.update(row_metrics(traj, task))
            if task.trajectory is not None:
                traj.to_csv(task.trajectory)
        except Exception as exc:  # noqa: BLE001 - a failed run is a row, never the end of the campaign
            row.update(status="error", met=False, error=f"{type(exc).__name__}: {exc}")
    row.update(wall_time=time.perf_counter() - start, attempts=attempt, worker=os.getpid())
    return row


def worker_init() -> None:
    """A pool worker's start: Ctrl-C is the parent's to handle."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

"""Running a campaign: the plan (one base experiment, one experiment and one FMU pair per grid
point, a task per run) and :func:`run_campaign`, which drives the runs not yet in the table.

The scenario file is read once: the base :class:`~ptac_cosim.config.experiment.Experiment` is the
campaign's scenario with its mode and ``[set]`` values; a grid point's experiment is a
:meth:`~ptac_cosim.config.experiment.Experiment.variant` of it with the point's values, and a run's
a variant of its grid point's with the run's draws — resolved and validated here, in the
calling process, as the runs are submitted.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

from ..config.errors import ScenarioError
from ..config.experiment import Experiment, experiment
from ..core.errors import ParameterError
from ..fmus.build import DEFAULT_OUT
from ..results.progress import ProgressBar, duration
from .executors import DaskBackend, PoolBackend, drive
from .result import CampaignResult
from .runs import KILL_ENV, RunTask, columns, input_items
from .spec import CampaignSpec, _base_value, load_campaign
from .table import TABLE, RunTable, read_table

__all__ = ["run_campaign", "base_experiment"]


def base_experiment(spec: CampaignSpec) -> Experiment:
    """The campaign's scenario with its mode and ``[set]`` values: the one read of the file.

    Its conditions are not checked (a grid point may be what makes them hold); each grid
    point's experiment checks them, as the spec's ``check_conditions`` says.
    """
    if spec.base is not None and spec.base_key == spec.key():  # resolved with the spec: not read again
        return spec.base
    return experiment(
        spec.scenario, mode=spec.mode, overrides=list(spec.fixed), target=spec.target, check_conditions=False
    )


def _extract(paths: tuple[Path, ...], copies: Path) -> list[str]:
    """Extract each FMU once into ``copies`` (a partial copy of an interrupted call redone)."""
    from fmpy import extract

    unzip = []
    for p in paths:
        dest = copies / f"{p.stem}-{p.stat().st_mtime_ns}"
        if not dest.is_dir():
            partial = copies / f".{dest.name}.partial"
            shutil.rmtree(partial, ignore_errors=True)
            extract(str(p), unzipdir=str(partial))
            partial.rename(dest)
        unzip.append(str(dest))
    return unzip


def _kills() -> dict[int, str]:
    """Fault injection (tests): the runs of :data:`KILL_ENV` and when their worker dies."""
    kills = {}
    for item in os.environ.get(KILL_ENV, "").replace(" ", "").split(","):
        if item.rstrip("*").isdigit():
            kills[int(item.rstrip("*"))] = "always" if item.endswith("*") else "first"
    return kills


def _grid_point_fmus(exp: Experiment, fmu_dir: Path, copies: Path) -> tuple:
    """One grid point's FMUs, built (its [cosim] target and FMI version) and extracted under
    ``copies``: their paths, unzip folders, a key of their files and the connections."""
    from ..fmus.build import experiment_fmus

    fmus = experiment_fmus(exp, fmu_dir)  # its [cosim] target and fmi_version; a plant FMU of its own as it is
    paths, connect = (fmus.controller.resolve(), fmus.plant.resolve()), fmus.connect
    unzip = tuple(_extract(paths, copies))
    key = (*((str(p), p.stat().st_mtime_ns, p.stat().st_size) for p in paths), connect, unzip)
    return tuple(str(p) for p in paths), unzip, key, connect


def _plan(spec: CampaignSpec, out: Path, fmu_dir: Path, trajectories: bool) -> tuple[list[str], Callable]:
    """Build the FMUs of every grid point, extract them; the table's columns and a task maker."""
    base = base_experiment(spec)
    points = spec.grid_points
    grid_exps: list[Experiment] = []
    fmus, estimates = [], []
    copies = out / ".fmus"
    for g, point in enumerate(points):
        try:
            exp = base.variant(values=list(point), check_conditions=spec.check_conditions)
        except (ParameterError, ScenarioError) as exc:
            raise ScenarioError(f"campaign {spec.name}, grid point {g} ({dict(point)}): {exc}") from None
        fmus.append(_grid_point_fmus(exp, fmu_dir, copies))
        grid_exps.append(exp)
        estimates += [name for name in exp.estimate_names if name not in estimates]
    bases = {v.key: _base_value(base.scenario, v.path, f"vary.{v.key}") for v in spec.vary}
    inputs = [c for k, v in spec.grid for c, _ in input_items(k, v[0])]
    inputs += [c for v in spec.vary for c, _ in input_items(v.key, bases[v.key])]
    kills = _kills()
    (out / ".attempts").mkdir(parents=True, exist_ok=True)

    def task(i: int) -> RunTask:
        g, j = divmod(i, spec.samples)
        drawn = [(v.key, v.draw(spec.seed, j, bases[v.key])) for v in spec.vary]
        items = [item for k, v in [*points[g], *drawn] for item in input_items(k, v)]
        try:
            exp, error = grid_exps[g].variant(values=drawn), ""
        except Exception as exc:  # noqa: BLE001 - a draw that makes the run invalid is an error row
            exp, error = None, f"{type(exc).__name__}: {exc}"
        paths, unzip, key, connect = fmus[g]
        return RunTask(
            run=i,
            grid=g,
            sample=j,
            experiment=exp,
            error=error,
            inputs=tuple(items),
            fmus=paths,
            unzip=unzip,
            connect=connect,
            fmu_key=key,
            tol=spec.tol,
            settle_tol=spec.settle_tol,
            checkpoints=spec.checkpoints,
            estimates=tuple(estimates),
            trajectory=str(out / "runs" / f"{i:06d}.csv") if trajectories else None,
            attempts_file=str(out / ".attempts" / f"{i:06d}"),
            kill=kills.get(i, ""),
        )

    return columns(spec, inputs, estimates), task


class _Tasks:
    """The runs still to submit, in order; each run's task (its experiment resolved) is made as
    it is taken, so the first runs start while the later ones are not resolved yet."""

    def __init__(self, runs: list[int], make: Callable[[int], RunTask]) -> None:
        self._runs, self._make = deque(runs), make
        self._back: deque[RunTask] = deque()  # taken but not submitted (a broken pool)

    def __len__(self) -> int:
        return len(self._runs) + len(self._back)

    def popleft(self) -> RunTask:
        return self._back.popleft() if self._back else self._make(self._runs.popleft())

    def appendleft(self, task: RunTask) -> None:
        self._back.appendleft(task)


def _bar_text(done: int, total: int, new: int, bad: int, elapsed: float) -> str:
    """``412/1000 runs  3.10 runs/s  ETA 3m10s  12 not met``."""
    rate = new / max(elapsed, 1e-9)
    eta = (total - done) / rate if rate > 0 else float("inf")
    return f"{done}/{total} runs  {rate:.2f} runs/s  ETA {duration(eta)}  {bad} not met"


def run_campaign(
    spec: CampaignSpec | str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    trajectories: bool | None = None,
    fmu_dir: str | Path = DEFAULT_OUT,
    connect_timeout: float = 10.0,
) -> CampaignResult:
    """Run a campaign: every run not yet in ``<out>/runs.csv``, on a process pool or dask.

    Parameters
    ----------
    spec : CampaignSpec, str or Path
        A loaded spec, a shipped campaign's name or a spec file.
    workers : int, optional
        Worker processes of the local pool or of ``scheduler="local"`` (default: the cores).
    scheduler : str, optional
        A dask.distributed scheduler address, or ``"local"`` for a LocalCluster of
        ``workers`` single-threaded worker processes; default: a local process pool.
    out : str or Path, optional
        Output directory (default ``out/<campaign name>``): ``runs.csv``, ``campaign.json``,
        ``runs/<id>.csv`` with trajectories.
    resume : bool
        Continue the campaign in ``out``: skip the runs in its ``runs.csv``.
    progress : bool
        A progress bar with rate and ETA on stderr (:class:`~ptac_cosim.results.progress.ProgressBar`).
    trajectories : bool, optional
        Write each run's trajectory (default: the spec's ``trajectories``).
    fmu_dir : str or Path
        Where the FMUs are built.
    connect_timeout : float
        Seconds to wait for a remote dask scheduler.

    Raises
    ------
    ScenarioError, ParameterError
        A bad spec, ``workers`` < 1, an unreachable scheduler, an ``out`` holding another
        campaign (or this one, without ``resume``).
    """
    started = time.perf_counter()
    spec = spec if isinstance(spec, CampaignSpec) else load_campaign(spec)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ParameterError("--workers", workers, "must be an integer >= 1")
    workers = workers or os.cpu_count() or 1
    # absolute: the workers load the extracted FMUs by file URI, which needs an absolute path
    out = (Path(out) if out is not None else Path("out") / spec.name).resolve()
    fmu_dir = Path(fmu_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    trajectories = spec.trajectories if trajectories is None else trajectories
    record = out / "campaign.json"
    digest = spec.spec_hash()
    if resume:
        _check_resume(record, out, digest)
    try:
        cols, make_task = _plan(spec, out, fmu_dir, trajectories)
        table = RunTable(out / TABLE, cols, resume=resume)
        meta = {"name": spec.name, "spec_hash": digest, "runs": spec.n_runs, "spec": spec.data}
        record.write_text(json.dumps(meta, default=str, indent=1))
        if trajectories:
            (out / "runs").mkdir(exist_ok=True)
        todo = _Tasks([i for i in range(spec.n_runs) if i not in table.done], make_task)

        def backend() -> PoolBackend | DaskBackend:
            return PoolBackend(workers) if scheduler is None else DaskBackend(scheduler, workers, connect_timeout)

        executed, backend_name = _execute(spec, todo, table, backend, progress=progress)
    finally:  # the extracted FMUs and the attempt counters are this call's
        shutil.rmtree(out / ".fmus", ignore_errors=True)
        shutil.rmtree(out / ".attempts", ignore_errors=True)
    return CampaignResult(
        spec=spec,
        out=out,
        rows=read_table(out / TABLE),
        executed=executed,
        wall_time=time.perf_counter() - started,
        backend=backend_name,
    )


def _check_resume(record: Path, out: Path, digest: str) -> None:
    """``--resume``: ``out``'s ``campaign.json``, when there, must be this campaign's (its spec hash)."""
    if not record.is_file():
        return
    try:
        previous = json.loads(record.read_text()).get("spec_hash")
    except (OSError, json.JSONDecodeError):
        previous = None
    if previous != digest:
        raise ScenarioError(f"--resume: {out} holds another campaign (spec hash {previous}, this one {digest})")


def _execute(
    spec: CampaignSpec,
    todo: _Tasks,
    table: RunTable,
    backend: Callable[[], PoolBackend | DaskBackend],
    *,
    progress: bool,
) -> tuple[int, str]:
    """Run ``todo`` on the backend ``backend()`` opens (none when there is nothing to run),
    appending each finished row to ``table`` with a progress bar; closes the table. Returns
    the runs executed and the backend's description."""
    done, total = spec.n_runs - len(todo), spec.n_runs
    bar = ProgressBar(f"campaign {spec.name}", total, enabled=progress and total > done)
    executed = bad = 0

    def on_row(row: dict) -> None:
        nonlocal executed, done, bad
        table.append(row)
        executed += 1
        done += 1
        bad += not row.get("met", False)
        bar.update(done, _bar_text(done, total, executed, bad, bar.elapsed), force=done >= total)

    backend_name = "no backend (nothing to run)"
    try:
        if todo:
            opened = backend()
            backend_name = opened.describe()
            try:
                drive(opened, todo, on_row)
            finally:
                opened.close()
    finally:
        if bar.tty:  # ends the line redrawn in place; elsewhere the last line is written already
            bar.close()
        table.close()
    return executed, backend_name

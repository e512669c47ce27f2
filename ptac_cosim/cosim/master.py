"""The co-simulation master: FMU instances, connections, Gauss–Seidel exchange, a schedule.

A :class:`CoSimulation` is a set of FMI 2.0 and FMI 3.0 CS FMUs (by instance name, mixed
freely) plus connections (output → input by variable name). :meth:`CoSimulation.run` drives
them with fmpy's low-level API (``FMU2Slave``, ``FMU3Slave``):

1. instantiate, setupExperiment, start values, enter/exit initialization mode;
2. at each communication point t_k, Gauss–Seidel exchange in the instances' ``order``: each
   instance's inputs are set from the current outputs of their sources — for the
   controller–plant loop, plant x(t_k) → controller inputs, then the controller's u(x(t_k))
   (direct feedthrough) → plant input; then the point is recorded (one row of a preallocated
   array, :class:`~ptac_cosim.cosim.recorder.Recorder`);
3. the schedule takes the step (:meth:`~ptac_cosim.cosim.schedules.StepSchedule.advance`, through a
   :class:`~ptac_cosim.cosim.stepper.Stepper`): it proposes t_{k+1} and every instance steps
   doStep(t_k, t_{k+1} − t_k) — an error-controlled schedule may first try the step and roll
   it back;
4. terminate and free every instance, also when a step failed — or, for a system that
   keeps its instances (:meth:`CoSimulation.keep_instances`, a campaign's workers), terminate
   them and reset (``fmi2Reset``) or re-instantiate them at the next run.

The exchange is resolved once per system (:class:`~ptac_cosim.cosim.stepper.ExchangePlan`: value
references, the order of the calls, where each value goes) and bound to each run's instances
once; a step then calls the FMUs and copies floats, nothing more (``benchmarks/master_overhead.py``
times it against a hand-written fmpy loop).

Failures are reported, never raised through: a Discard (fmpy raises ``FMICallException`` with
status 2) is a clean stop at the last successful time; an Error or Fatal status — or an
Error the FMU logged during a call that returned OK, which is how pythonfmu FMUs have to
report (see ``fmu_src/ptac_fmu_base.py``) — is a failure naming the FMU, the call and the
time. Whatever was recorded until then is kept in the result.
"""

from __future__ import annotations

import shutil
import tempfile
import time as _time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path

from ..config.errors import ConfigurationError
from ..fmus.fmi import FmuInstance
from ..results.trajectory import Trajectory
from .master_types import Connection, Failure
from .recorder import PointOutputs, Recorder
from .schedules import StepSchedule
from .stepper import ExchangePlan, RunStopped, Stepper, guarded_call

__all__ = ["Connection", "CoSimulation", "Failure"]


class CoSimulation:
    """A system of FMU instances and connections.

    Parameters
    ----------
    fmus : mapping
        Instance name → ``.fmu`` path.
    connections : sequence of Connection
    order : sequence of str, optional
        Gauss–Seidel order in which instances get their inputs set (default: the mapping's
        order). For a controller with direct feedthrough and a plant: ``["controller", "plant"]``.
    start_values : mapping, optional
        Instance name → {variable: value}, set before initialization.
    early_return : bool
        Instantiate the FMI 3.0 FMUs with ``earlyReturnAllowed`` (default), so that a
        controller FMU can end a step it cannot take at the step it recommends; False: every
        step is taken whole, as with FMI 2.0.

    Raises
    ------
    ConfigurationError
        Unknown instance or variable, an input fed twice, or a connection from a non-output
        to a non-input.
    """

    def __init__(
        self,
        fmus: Mapping[str, str | Path],
        connections: Sequence[Connection],
        *,
        order: Sequence[str] | None = None,
        start_values: Mapping[str, Mapping] | None = None,
        early_return: bool = True,
    ) -> None:
        from fmpy import read_model_description

        self.early_return = bool(early_return)
        self.fmus = {name: Path(path) for name, path in fmus.items()}
        for name, path in self.fmus.items():
            if not path.is_file():
                raise ConfigurationError(f"FMU of instance {name!r} not found: {path}")
        self.descriptions = {}
        for name, path in self.fmus.items():
            try:
                self.descriptions[name] = read_model_description(str(path))
            except Exception as exc:  # noqa: BLE001 - any unreadable file is a configuration error
                raise ConfigurationError(f"{path} (instance {name!r}) is not a readable FMU: {exc}") from None
        self.variables = {name: {v.name: v for v in md.modelVariables} for name, md in self.descriptions.items()}
        self.order = list(order) if order is not None else list(self.fmus)
        if sorted(self.order) != sorted(self.fmus):
            raise ConfigurationError(f"order {self.order} must name every instance once: {sorted(self.fmus)}")
        self.start_values = {name: dict(values) for name, values in (start_values or {}).items()}
        self.connections = list(connections)
        self._check()
        # fixed for the system's lifetime, used at every exchange
        self._real_outputs = {
            name: [v for v, d in vs.items() if d.causality == "output" and d.type in ("Real", "Float64")]
            for name, vs in self.variables.items()
        }
        self._plan = ExchangePlan(self.order, self.connections, self._real_outputs, self._feedthrough())
        self._slots = {key: i for i, key in enumerate(self._plan.keys)}

    def _feedthrough(self) -> dict[str, bool]:
        """Instance → whether any of its Real outputs may depend on an input a connection sets:
        from its model description's ``ModelStructure`` (an output listed there without
        ``dependencies``, or not listed, may depend on every input)."""
        out = {}
        for name, md in self.descriptions.items():
            fed = {c.input for c in self.connections if c.target == name}
            listed = {u.variable.name: u.dependencies for u in md.outputs}
            out[name] = any(
                listed.get(v) is None or any(d.name in fed for d in listed[v]) for v in self._real_outputs[name]
            )
        return out

    def _var(self, instance: str, name: str, causality: tuple[str, ...], role: str):
        if instance not in self.variables:
            raise ConfigurationError(f"unknown instance {instance!r} (known: {', '.join(self.variables)})")
        var = self.variables[instance].get(name)
        if var is None:
            known = [v for v, d in self.variables[instance].items() if d.causality in causality]
            raise ConfigurationError(f"{instance} has no {role} {name!r} (its {role}s: {', '.join(known)})")
        if var.causality not in causality:
            raise ConfigurationError(f"{instance}.{name} is a {var.causality}, not an {role}")
        return var

    def _check(self) -> None:
        fed: dict[tuple[str, str], Connection] = {}
        for c in self.connections:
            self._var(c.source, c.output, ("output",), "output")
            self._var(c.target, c.input, ("input",), "input")
            key = (c.target, c.input)
            if key in fed:
                raise ConfigurationError(f"{c.target}.{c.input} is fed twice: by {fed[key]} and by {c}")
            fed[key] = c
        self._check_start_values(self.start_values)
        self._reuse: str | None = None  # None | "reset" | "reinstantiate"
        self._kept: dict[str, FmuInstance] = {}
        self._unzip: dict[str, Path] = {}
        self._own_unzip: list[Path] = []

    def _check_start_values(self, start_values: Mapping[str, Mapping]) -> None:
        for name, values in start_values.items():
            for var in values:
                self._var(name, var, ("parameter", "input", "local", "calculatedParameter"), "settable variable")

    # ------------------------------------------------------------------ instance reuse
    REUSE = ("reset", "reinstantiate")

    def keep_instances(self, how: str = "reset", *, unzip_dirs: Mapping[str, str | Path] | None = None) -> CoSimulation:
        """Reuse the FMUs across :meth:`run` calls (a campaign runs many scenarios on one system).

        Each FMU is extracted once (or taken from ``unzip_dirs``, instance → extracted FMU
        directory, which stay the caller's); then

        * ``"reset"``: the instances are kept after a run (terminated) and reset with
          ``fmi2Reset`` at the next, then set up, given their start values and initialised
          again — a run that failed with an Error frees them instead, the next run
          instantiating afresh;
        * ``"reinstantiate"``: each run instantiates and frees its instances, from the
          extracted copy.

        :meth:`close` frees what is kept and removes what this system extracted.

        Returns
        -------
        CoSimulation
            ``self``.
        """
        from fmpy import extract

        if how not in self.REUSE:
            raise ValueError(f"keep_instances: how = {how!r}: must be one of {', '.join(self.REUSE)}")
        self._reuse = how
        given = {name: Path(d) for name, d in (unzip_dirs or {}).items()}
        for name, path in self.fmus.items():
            if name in self._unzip:
                continue
            if name in given:
                self._unzip[name] = given[name]
            else:
                self._unzip[name] = Path(extract(str(path), unzipdir=tempfile.mkdtemp(prefix="ptac_fmu_")))
                self._own_unzip.append(self._unzip[name])
        return self

    def close(self) -> None:
        """Free the kept instances and remove the FMU copies this system extracted."""
        kept, self._kept = self._kept, {}
        for inst in kept.values():
            inst.free()
        for path in self._own_unzip:
            shutil.rmtree(path, ignore_errors=True)
        self._own_unzip, self._unzip, self._reuse = [], {}, None

    def __enter__(self) -> CoSimulation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def unconnected_inputs(self) -> list[str]:
        """Inputs no connection feeds (they keep their start values)."""
        fed = {(c.target, c.input) for c in self.connections}
        return [
            f"{inst}.{v}"
            for inst, vs in self.variables.items()
            for v, d in vs.items()
            if d.causality == "input" and (inst, v) not in fed
        ]

    def resolve(self, name: str) -> tuple[str, str]:
        """``instance.variable`` for a recorded name: explicit (an output or a connected input),
        or the unique output of that name."""
        if "." in name and name.split(".", 1)[0] in self.variables:
            inst, var = name.split(".", 1)
            d = self._var(inst, var, ("output", "input"), "output or input")
            if d.causality == "input" and not any(c.target == inst and c.input == var for c in self.connections):
                raise ConfigurationError(f"{name} is an input no connection feeds; it cannot be recorded")
            return inst, var
        owners = [inst for inst, vs in self.variables.items() if name in vs and vs[name].causality == "output"]
        if len(owners) == 1:
            return owners[0], name
        if not owners:
            raise ConfigurationError(f"no instance has an output {name!r}")
        raise ConfigurationError(f"output {name!r} is ambiguous ({', '.join(owners)}); write instance.{name}")

    # ------------------------------------------------------------------ running
    def run(
        self,
        schedule: StepSchedule,
        *,
        stop_time: float,
        start_time: float = 0.0,
        record: Sequence[str] = (),
        progress: Callable[[float], None] | None = None,
        max_steps: int = 10_000_000,
        start_values: Mapping[str, Mapping] | None = None,
        on_row: Callable[[Sequence[str], tuple], None] | None = None,
    ) -> Trajectory:
        """Run from ``start_time`` to ``stop_time`` with the schedule; returns the result.

        Parameters
        ----------
        schedule : StepSchedule
        stop_time, start_time : float
        record : sequence of str
            Variables to record (bare output names or ``instance.variable``).
        progress : callable, optional
            Called with the current time after every step.
        max_steps : int
            Safety bound on the number of steps (a run that needs more ends as failed).
        start_values : mapping, optional
            Instance name → {variable: value} for this run, in place of the system's
            ``start_values`` (an instance not named gets the system's).
        on_row : callable, optional
            Called with the field names and each recorded row as soon as it is recorded
            (``time``, the recorded values, ``h``), e.g. to write the trajectory as the run
            goes, so that an interrupted run keeps what it computed.
        """
        start_values = self._run_start_values(start_values)
        schedule.start(start_time, stop_time)
        rec = self._recorder(record, on_row)
        plan = self._plan
        outputs = PointOutputs(rec, plan.flat)  # what the schedule reads: the values at the point t
        instances: dict[str, FmuInstance] = {}
        stepper = Stepper(
            instances, self.order, self.connections, self._real_outputs, time=start_time, on_step=rec.on_step, plan=plan
        )
        failure: Failure | None = None
        steps = 0
        wall = _time.perf_counter()
        try:
            self._initialize(instances, start_time, stop_time, start_values)
            steps, failure = _step_to(
                schedule,
                stepper,
                rec,
                outputs,
                t=float(start_time),
                stop_time=stop_time,
                progress=progress,
                max_steps=max_steps,
            )
        except RunStopped as stop:
            failure = stop.failure
        finally:
            logs = {name: list(inst.log) for name, inst in instances.items()}
            self._release(instances, failure)
        return _trajectory(
            rec, schedule, failure=failure, steps=steps, wall_time=_time.perf_counter() - wall, logs=logs
        )

    def _run_start_values(self, start_values: Mapping[str, Mapping] | None) -> Mapping[str, Mapping]:
        """A run's start values: the system's, those of the instances ``start_values`` names replaced."""
        if start_values is None:
            return self.start_values
        self._check_start_values(start_values)
        return {**self.start_values, **{k: dict(v) for k, v in start_values.items()}}

    def _recorder(self, record: Sequence[str], on_row) -> Recorder:
        """The run's recorder of ``time``, the ``record`` variables and ``h``; a clear error for a
        duplicate or unrecordable name."""
        recorded = [(name, *self.resolve(name)) for name in record]
        field_names = ["time", *(name for name, _, _ in recorded), "h"]
        if len(set(field_names)) != len(field_names):
            raise ConfigurationError(f"duplicate recorded names: {field_names}")
        unknown = [name for name, inst, var in recorded if (inst, var) not in self._slots]
        if unknown:
            raise ConfigurationError(f"{', '.join(unknown)}: only Real outputs and connected inputs can be recorded")
        slots = [self._slots[(i, v)] for _, i, v in recorded]
        return Recorder(field_names, slots, self._plan.size, on_row=on_row)

    def fmi_versions(self) -> dict[str, int]:
        """Instance name → its FMU's FMI version (2 or 3)."""
        return {name: 3 if str(md.fmiVersion).startswith("3.") else 2 for name, md in self.descriptions.items()}

    def _initialize(self, instances: dict, start_time: float, stop_time: float, start_values: Mapping) -> None:
        for name in self.order:
            kept = self._kept.pop(name, None)
            if kept is not None:
                instances[name] = kept
                try:
                    guarded_call(kept, "reset", start_time, lambda i: i.reset())
                except RunStopped as stop:  # whatever the status: free it, the next run instantiates afresh
                    raise RunStopped(replace(stop.failure, kind="error")) from None
                continue
            try:
                instances[name] = FmuInstance(
                    self.fmus[name],
                    name,
                    unzip_dir=self._unzip.get(name),
                    model_description=self.descriptions[name],
                    early_return=self.early_return,
                )
            except Exception as exc:  # noqa: BLE001 - any failure to load is reported
                raise RunStopped(Failure("error", name, "instantiate", start_time, str(exc))) from None
        for name in self.order:
            inst = instances[name]
            guarded_call(inst, "setupExperiment", start_time, lambda i: i.setup_experiment(start_time, stop_time))
            guarded_call(inst, "setStartValues", start_time, lambda i, n=name: i.set(start_values.get(n, {})))
            guarded_call(inst, "enterInitializationMode", start_time, lambda i: i.enter_initialization_mode())
            guarded_call(inst, "exitInitializationMode", start_time, lambda i: i.exit_initialization_mode())
            inst.initialized = True

    def _release(self, instances: dict, failure: Failure | None) -> None:
        """After a run: keep the instances for the next (``reset`` reuse, no Error), else free them."""
        keep = self._reuse == "reset" and (failure is None or failure.kind == "discard")
        for name, inst in instances.items():
            if keep:
                try:
                    inst.terminate()
                except Exception:  # noqa: BLE001 - an instance that cannot terminate is freed
                    inst.free()
                    continue
                self._kept[name] = inst
            else:
                inst.free()


def _step_to(
    schedule: StepSchedule,
    stepper: Stepper,
    rec: Recorder,
    outputs: PointOutputs,
    *,
    t: float,
    stop_time: float,
    progress: Callable[[float], None] | None,
    max_steps: int,
) -> tuple[int, Failure | None]:
    """The communication steps from ``t`` to ``stop_time`` (exchange, record, step); returns
    the steps taken and the failure that stopped the run (None: it reached ``stop_time``)."""
    steps = 0
    refresh, point, commit, advance = stepper.refresh, rec.point, rec.commit, schedule.advance
    try:
        while True:
            point(t, refresh(t))  # pending until its step is known: recorded with h then
            if t >= stop_time:
                commit(0.0)
                return steps, None
            t_next = advance(stepper, steps, t, outputs)
            commit(t_next - t)  # a step the schedule tried first: recorded once accepted
            steps += 1
            t = t_next
            if progress is not None:
                progress(t)
            if steps >= max_steps:
                raise RunStopped(Failure("error", "master", "run", t, f"more than max_steps = {max_steps} steps"))
    except RunStopped as stop:
        return steps, stop.failure


def _trajectory(
    rec: Recorder, schedule: StepSchedule, *, failure: Failure | None, steps: int, wall_time: float, logs: dict
) -> Trajectory:
    """The run's result: the recorded rows, its status (finished, discarded or failed) and the
    schedule's account."""
    status = "finished" if failure is None else failure.kind.replace("discard", "discarded").replace("error", "failed")
    return Trajectory(
        data=rec.data(),
        status=status,
        failure=failure,
        steps=steps,
        wall_time=wall_time,
        schedule=schedule.describe(),
        marks=schedule.marks,
        logs=logs,
        step_counts=_step_counts(schedule),
    )


def _step_counts(schedule: StepSchedule) -> dict:
    """The schedule's step counts (an error-controlled one's accepted/rejected/forced) and, when
    an FMU returned early, ``early_returns``."""
    counts = dict(getattr(schedule, "counts", {}))
    if getattr(schedule, "early_returns", 0):
        counts["early_returns"] = schedule.early_returns
    return counts

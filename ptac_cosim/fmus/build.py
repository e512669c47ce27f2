"""Building the FMUs: the controller (one per controller spec) and the plants.

Two back ends build from the same :class:`FmuTarget` (its variable table,
:mod:`ptac_cosim.fmus.variables`, is both targets' interface): ``backend="pythonfmu"`` (the
default, described here) and ``backend="native"`` — self-contained C FMUs
(:mod:`ptac_cosim.fmus.native`).

Each FMU bundles, in its ``resources/``:

* the adapter script (``fmu_src/ptac_controller.py`` or ``plants/ptac_plant.py``) under a
  module name unique to the FMU (two FMU scripts with one module name cannot load in one
  process);
* a copy of :mod:`ptac_cosim.core` — numpy-only — as the package ``ptac_core_<hash>``, the hash
  taken over its sources, so FMUs built from different versions can share a process;
* for a controller, the generated law module ``ptac_law_<spec hash>`` (:mod:`ptac_cosim.synthesis`);
* ``ptac_fmu.json``: the model name, the form, n, q, the default parameters and the variable
  table (``variables``, as pythonfmu declares it), from which the adapter registers its variables.

At run time the FMUs need only numpy and scipy — not sympy, fmpy, python-control or the rest
of ptac_cosim. A build is skipped when ``<out>/<Model>.build.json`` records the same content
hash (sources + spec + defaults + pythonfmu version).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from .. import core as _core_pkg
from ..config.scenario import Scenario, load_scenario, scenario_names
from ..config.settings import TARGETS
from ..core.errors import ParameterError
from ..core.gains import DEFAULT_RATE
from ..core.params import ControllerParams
from .variables import VariableTable, controller_table, plant_table

__all__ = [
    "controller_start_values",
    "plant_start_values",
    "FmuTarget",
    "BuildRecord",
    "controller_target",
    "plant_target",
    "default_targets",
    "build_fmu",
    "existing_build",
    "build_all",
    "DEFAULT_OUT",
    "CONFIG_NAME",
    "BACKENDS",
    "backend_dir",
    "FMI_VERSIONS",
    "check_fmi_version",
]

DEFAULT_OUT = Path("build") / "fmus"
CONFIG_NAME = "ptac_fmu.json"
BUILDER_VERSION = "1"
#: The FMU back ends of :func:`build_fmu`: the build targets a run may ask for.
BACKENDS = TARGETS

PARAM_DOCS = {
    "mode": "convergence mode: prescribed | exponential | super-exponential | asymptotic",
    "T": "prescribed settling time T [s] (prescribed mode)",
    "gamma_delta": "adaptation gain gamma_delta >= 0 of delta_hat",
    "gamma_rho": "adaptation gain gamma_rho > 0 of rho_hat",
    "eps0": "epsilon(0) > 0",
    "eps_decay": "decay rate of epsilon(t) = eps0 exp(-eps_decay t)",
    "rate_exponential": "a of mu(t) = exp(a t) (exponential mode)",
    "rate_super_exponential": "c of mu(t) = exp(exp(c t)) (super-exponential mode)",
    "delta_hat0": "initial estimate delta_hat(0) >= 0",
    "rho_hat0": "initial estimate rho_hat(0), sgn(rho_hat0) = sgn(b)",
    "b_lower": "known lower bound of |b(t)|",
    "b_sign": "known sign of b(t): +1 or -1",
    "check_conditions": "refuse (true) or only warn (false) on violated theorem conditions",
    "dtau": "delta-tau of the tau-uniform step rule of h_next",
    "h_max": "largest recommended step h_next (also after T)",
    "gain_factor": "c of the gain rule h_next <= c / (b_lower * abs(rho_hat) * gain)",
    "substeps": "minimum RK4 sub-steps of the estimators per communication step",
    "fixed_step_guard": "end the prescribed-time phase early (u = 0, estimators frozen) when a constant "
    "communication step gets too large for the sampled loop near T",
    "guard_dtau": "the guard's limit: the next step (taken equal to the last two) may cover at most "
    "1 - exp(-guard_dtau) of the remaining time T - t",
    "discretisation": "how the law is sampled: implicit (step-aware: u chosen so that the driven error meets "
    "the law's decay at the end of the step; estimators over the elapsed step) | emulation (the continuous "
    "law at the sample, estimators over the coming step with x held)",
    "rho_max": "projection bound of |rho_hat| (implicit discretisation)",
    "chain_substeps": "RK4 sub-steps of the implicit law's nominal-chain prediction",
    "stage_dtau": "tau-step of the implicit law's intermediate stages (damping gains at most mu/(1 - e^-stage_dtau))",
    "adapt_norm": "normalisation nu of the implicit law's estimator increments (0: none)",
    "hint_levels": "halvings of the tau step the implicit law's h_next may take (its contraction hint)",
    "b_upper": "known upper bound of |b(t)| (0: 2 b_lower); the implicit law removes at most "
    "2/(1 + b_upper/b_lower) of the predicted error in one step",
}


#: The FMI versions an FMU is built for: 2.0 by every backend, 3.0 by the native one.
FMI_VERSIONS = (2, 3)


def check_fmi_version(backend: str, fmi_version: int) -> int:
    """The FMI version, checked for the backend: 2 or 3, and 3 only for ``native``.

    Raises
    ------
    ValueError
        An unknown version, or FMI 3.0 asked of the pythonfmu backend.
    """
    if fmi_version not in FMI_VERSIONS or isinstance(fmi_version, bool):
        raise ValueError(f"fmi_version {fmi_version!r}: must be one of {', '.join(map(str, FMI_VERSIONS))}")
    if fmi_version == 3 and backend != "native":
        raise ValueError(f"fmi_version 3: the {backend} backend builds FMI 2.0 FMUs only (use --target native)")
    return int(fmi_version)


def backend_dir(out_dir: Path, backend: str, fmi_version: int = 2) -> Path:
    """Where the FMUs of a backend land under ``out_dir``: pythonfmu FMUs in it, native ones in
    ``out_dir/native``, native FMI 3.0 ones in ``out_dir/native/fmi3`` (every build of a model
    has the same name, ``<Model>.fmu``)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r}: unknown FMU backend (available: {', '.join(BACKENDS)})")
    base = Path(out_dir) if backend == "pythonfmu" else Path(out_dir) / backend
    return base / "fmi3" if check_fmi_version(backend, fmi_version) == 3 else base


def camel_name(name: str) -> str:
    """`wing-rock` → `WingRock`: the FMU model-name style."""
    return "".join(part.capitalize() for part in name.replace("_", "-").split("-") if part)


@dataclass(frozen=True)
class FmuTarget:
    """One FMU to build: its model name, adapter script, configuration and extra files."""

    model: str
    kind: str  # "controller" | "plant"
    script: Path
    config: dict
    files: dict = field(default_factory=dict)  # bundle file name -> source text
    spec: object = field(default=None, compare=False)  # the controller spec (the native law is printed from it)

    def table(self) -> VariableTable:
        """The FMU's variable table (:mod:`ptac_cosim.fmus.variables`), computed from its configuration."""
        if self.kind == "controller":
            return controller_table(self.config, _step_defaults())
        return plant_table(self.config)

    def experiment(self) -> dict:
        """The FMU's DefaultExperiment (``stop_time``, ``step_size``; None where unknown).

        A plant's comes from its scenario (its stop time, its co-simulation's h_max); a
        controller's from its own parameters, so that every path building it agrees: 2T in the
        prescribed mode (the scenarios' default stop time) and the sampling's ``h_max``.
        """
        if self.kind == "plant":
            return dict(self.config["experiment"])
        d = self.config["defaults"]
        stop = 2.0 * float(d["T"]) if d["mode"] == "prescribed" else None
        return {"stop_time": stop, "step_size": float(d.get("h_max", _step_defaults()["h_max"]))}

    def content_hash(self) -> str:
        import pythonfmu

        h = hashlib.sha256()
        h.update(f"{BUILDER_VERSION}|{pythonfmu.__version__}|{self.kind}|{self.model}".encode())
        h.update(self.script.read_bytes())
        h.update(json.dumps(self.config, sort_keys=True).encode())
        for name in sorted(self.files):
            h.update(name.encode())
            h.update(self.files[name].encode())
        for path in [*_core_sources(), _base_source(), Path(__file__).with_name("variables.py")]:
            h.update(path.name.encode())
            h.update(path.read_bytes())
        return h.hexdigest()


@dataclass(frozen=True)
class BuildRecord:
    """What :func:`build_fmu` did: the FMU path, whether it was (re)built, how long, how big."""

    model: str
    path: Path
    built: bool
    seconds: float
    size: int


def _step_defaults() -> dict:
    """The controller FMU's sampling parameters and their defaults (core.sampled.SamplingParams)."""
    from ..core.sampled import SamplingParams

    return {name: getattr(SamplingParams(), name) for name in SamplingParams.names()}


def _core_sources() -> list[Path]:
    return sorted(Path(_core_pkg.__file__).parent.glob("*.py"))


def _base_source() -> Path:
    return _source("ptac_cosim.fmus._fmu_src", "ptac_fmu_base.py")


def base_module_name() -> str:
    """The versioned module name of the safe FMU base class bundled into every FMU."""
    return f"ptac_fmu_base_{hashlib.sha256(_base_source().read_bytes()).hexdigest()[:12]}"


def core_package_name() -> str:
    h = hashlib.sha256()
    for path in _core_sources():
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return f"ptac_core_{h.hexdigest()[:12]}"


#: The FMU adapter folders: installed as these packages, beside ``ptac_cosim/`` in a checkout.
_SOURCE_DIRS = {"ptac_cosim.fmus._fmu_src": "fmu_src", "ptac_cosim.fmus._plants": "plants"}


def _source(package: str, name: str) -> Path:
    """An FMU adapter source file: from the installed package, or — when ``ptac_cosim`` is
    imported from a source checkout, as ``python build.py`` does — from the checkout's folder."""
    try:
        path = Path(str(resources.files(package) / name))
    except ModuleNotFoundError:
        path = Path(__file__).resolve().parents[2] / _SOURCE_DIRS[package] / name
    if not path.is_file():
        raise FileNotFoundError(f"FMU source {name} not found in {package} ({path})")
    return path


def _controller_defaults(p: ControllerParams) -> dict:
    import numpy as np

    return {
        "mode": p.mode,
        "T": p.T,
        "k": list(p.k),
        "Gamma": [float(v) for v in np.diag(p.gamma_matrix)],
        "theta_hat0": list(p.theta_hat0),
        "gamma_delta": p.gamma_delta,
        "gamma_rho": p.gamma_rho,
        "eps0": p.eps0,
        "eps_decay": p.eps_decay,
        "rate_exponential": p.rate if p.mode == "exponential" else DEFAULT_RATE["exponential"],
        "rate_super_exponential": p.rate if p.mode == "super-exponential" else DEFAULT_RATE["super-exponential"],
        "delta_hat0": p.delta_hat0,
        "rho_hat0": p.rho_hat0,
        "b_lower": p.b_lower,
        "b_upper": p.b_upper,
        "b_sign": p.b_sign,
        "check_conditions": p.check_conditions,
    }


def default_discretisation(form: str) -> str:
    """The controller FMU's default discretisation: step-aware where the law allows it."""
    return "implicit" if form in ("normal", "strict-feedback") else "emulation"


def controller_start_values(p: ControllerParams) -> dict:
    """The controller FMU's parameter values (FMI names) for these controller parameters."""
    d = _controller_defaults(p)
    out = {k: v for k, v in d.items() if k not in ("k", "Gamma", "theta_hat0")}
    for key in ("k", "Gamma", "theta_hat0"):
        out.update({f"{key}[{i + 1}]": v for i, v in enumerate(d[key])})
    return out


def plant_start_values(scn: Scenario) -> dict:
    """The plant FMU's parameter values (FMI names): its θ/b data (a plant from equations: its
    parameters) and x0[i]."""
    from dataclasses import fields

    if scn.equations is not None:
        out = dict(scn.plant.data)
    else:
        out = {f.name: getattr(scn.plant, f.name) for f in fields(scn.plant)}
    out.update({f"x0[{i + 1}]": v for i, v in enumerate(scn.x0)})
    return out


_DESCRIPTIONS = {
    "strict-feedback": "Ye & Song robust adaptive prescribed-time controller",
    "normal": "Ye & Song robust adaptive prescribed-time controller",
    "hua": "Hua et al. adaptive prescribed-time controller (Ye & Song's reduction, b known)",
    "linear": "linear state-feedback baseline u = -rho_hat0 K x",
}


def controller_target(name: str, spec, params: ControllerParams, model: str | None = None) -> FmuTarget:
    """The controller FMU of a controller spec, with ``params`` as its parameters' start values.

    Raises
    ------
    ParameterError
        If the parameters do not fit the spec or Γ is not diagonal (the FMU takes Γ's diagonal).
    """
    import numpy as np

    from ..core.laws import law_from_module
    from ..synthesis import law_module_path, load_law_module

    gamma = params.gamma_matrix
    if not np.array_equal(gamma, np.diag(np.diag(gamma))):
        raise ParameterError("Gamma", params.Gamma, "the controller FMU takes a diagonal Gamma")
    law_path = law_module_path(spec, verbose=True)
    law = law_from_module(load_law_module(spec), params)  # validates n, q and the parameters
    n, q = law.n, law.q
    outputs = [("u", "control input u = rho_hat * ubar")]
    est_docs = {"delta_hat": "estimate of the radius delta_theta", "rho_hat": "estimate of 1/l_b"}
    outputs += [
        (e, est_docs.get(e, f"estimate of the 'average' of theta_{e.rsplit('_', 1)[1]}(t)")) for e in law.estimate_names
    ]
    diag_docs = {"s": "filter variable s_n", "v": "K x (the baseline's ubar = -K x)"}
    outputs += [(d, diag_docs.get(d, f"error variable {d}")) for d in law.diagnostic_names]
    outputs += [
        ("mu", "gain function mu(t) (0 once the law is off)"),
        ("gain", "total feedback gain K (ubar = -K z_n)"),
        ("h_next", "recommended next communication step"),
    ]
    model = model or f"{camel_name(name)}Controller"
    docs = dict(PARAM_DOCS)
    gain_doc = "state-feedback gain K_{} of u = -rho_hat0 K x" if spec.form == "linear" else "gain k_{}"
    docs.update({f"k[{i + 1}]": gain_doc.format(i + 1) for i in range(n)})
    docs.update({f"Gamma[{j + 1}]": f"diagonal entry {j + 1} of Gamma > 0" for j in range(q)})
    docs.update({f"theta_hat0[{j + 1}]": f"initial estimate theta_hat_{j + 1}(0)" for j in range(q)})
    config = {
        "model": model,
        "kind": "controller",
        "form": spec.form,
        "n": n,
        "q": q,
        "law": law_path.stem,
        "description": f"{_DESCRIPTIONS[spec.form]} ({spec.form}, n = {n}, q = {q}), spec {name}",
        "defaults": {**_controller_defaults(params), "discretisation": default_discretisation(spec.form)},
        "outputs": outputs,
        "docs": docs,
    }
    script = _source("ptac_cosim.fmus._fmu_src", "ptac_controller.py")
    return FmuTarget(
        model=model,
        kind="controller",
        script=script,
        config=config,
        files={law_path.name: law_path.read_text()},
        spec=spec,
    )


def scenario_experiment(scn: Scenario) -> dict:
    """The DefaultExperiment of a scenario's FMUs: its stop time and its co-simulation's h_max."""
    from ..config.settings import CosimSettings

    return {"stop_time": float(scn.stop_time), "step_size": float(CosimSettings.from_scenario(scn).h_max)}


def scenario_targets(scn: Scenario) -> list[FmuTarget]:
    """The controller and the plant FMU of a scenario."""
    return [controller_target(scn.name, scn.controller_spec(), scn.params), plant_target(scn)]


def plant_target(scn: Scenario, model: str | None = None) -> FmuTarget:
    """The plant FMU of a scenario's plant, its parameters the scenario's θ/b data and x0, its
    DefaultExperiment the scenario's (:func:`scenario_experiment`)."""
    from dataclasses import fields

    if scn.equations is not None:
        return equations_plant_target(scn, model)
    plant = scn.plant
    data = {f.name: getattr(plant, f.name) for f in fields(plant)}
    model = model or camel_name(plant.name)
    config = {
        "model": model,
        "kind": "plant",
        "plant": plant.name,
        "params": data,
        "x0": list(scn.x0),
        "description": f"Ye & Song {plant.name} plant ({type(plant).__doc__.splitlines()[0]})",
        "docs": {name: f"plant data {name}" for name in data},
        "experiment": scenario_experiment(scn),
    }
    script = _source("ptac_cosim.fmus._plants", "ptac_plant.py")
    return FmuTarget(model=model, kind="plant", script=script, config=config)


def equations_plant_model(equations) -> str:
    """The model name of a plant-from-equations FMU: ``<Name>Plant_<spec hash[:8]>`` (its
    equations in the name, so that two plants never share an FMU file)."""
    return f"{camel_name(equations.name)}Plant_{equations.spec_hash()[:8]}"


def equations_plant_target(scn: Scenario, model: str | None = None) -> FmuTarget:
    """The plant FMU of a plant from equations (:mod:`ptac_cosim.synthesis.plant_spec`): the
    generated numpy module bundled beside the adapter (pythonfmu), or the generated C unit
    (native, :mod:`ptac_cosim.fmus.native`); its parameters the plant's and x0[i], its input named as
    the equations name it, its outputs x1..xn (state i of the equations is x_{i+1})."""
    from ..synthesis.plant_cache import plant_module_name, plant_module_path

    eq = scn.equations
    path = plant_module_path(eq)
    model = model or equations_plant_model(eq)
    config = {
        "model": model,
        "kind": "plant",
        "plant": "equations",
        "params": dict(scn.plant.data),
        "x0": list(scn.x0),
        "description": f"plant {eq.name} from its equations ({', '.join(eq.states)}; input {eq.input})",
        "docs": {name: f"plant parameter {name}" for name in eq.parameter_names},
        "experiment": scenario_experiment(scn),
        "equations": eq.to_dict(),
        "module": plant_module_name(eq),
        "input": eq.input,
        "outputs": [f"x{i + 1}" for i in range(eq.n)],  # the controller's names: state i is x_{i+1}
        "output_states": list(range(eq.n)),
    }
    script = _source("ptac_cosim.fmus._plants", "ptac_plant.py")
    return FmuTarget(model=model, kind="plant", script=script, config=config, files={path.name: path.read_text()})


def default_targets() -> list[FmuTarget]:
    """Every shipped scenario's controller and plant FMU."""
    return [t for name in scenario_names() for t in scenario_targets(load_scenario(name))]


def existing_build(model: str, fmu: Path, record: Path, digest: str) -> BuildRecord | None:
    """The :class:`BuildRecord` of an up-to-date build: ``fmu`` exists and its build record
    ``record`` holds the content hash ``digest`` (None: build it, for either back end)."""
    if fmu.is_file() and record.is_file():
        try:
            if json.loads(record.read_text()).get("hash") == digest:
                return BuildRecord(model, fmu, False, 0.0, fmu.stat().st_size)
        except (OSError, json.JSONDecodeError):
            pass
    return None


def build_fmu(
    target: FmuTarget,
    out_dir: Path = DEFAULT_OUT,
    *,
    force: bool = False,
    backend: str = "pythonfmu",
    fmi_version: int = 2,
) -> BuildRecord:
    """Build one FMU into ``out_dir`` unless an up-to-date build is there already.

    Parameters
    ----------
    target : FmuTarget
    out_dir : Path
        Where ``<Model>.fmu`` and its build record ``<Model>.build.json`` land.
    force : bool
        Rebuild even when the record holds the same content hash.
    backend : {"pythonfmu", "native"}
        ``native`` builds a self-contained C FMU (:func:`ptac_cosim.fmus.native.build_native_fmu`).
    fmi_version : {2, 3}
        FMI 2.0 or FMI 3.0 Co-Simulation (3 with ``backend="native"`` only).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r}: unknown FMU backend (available: {', '.join(BACKENDS)})")
    fmi_version = check_fmi_version(backend, fmi_version)
    if backend == "native":
        from .native import build_native_fmu

        return build_native_fmu(target, out_dir, force=force, fmi_version=fmi_version)
    from pythonfmu.builder import FmuBuilder

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{target.model}.fmu"
    record = out_dir / f"{target.model}.build.json"
    digest = target.content_hash()
    done = None if force else existing_build(target.model, fmu, record, digest)
    if done is not None:
        return done
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="ptac_fmu_") as tmp:
        tmp = Path(tmp)
        core_dir = tmp / core_package_name()
        core_dir.mkdir()
        for path in _core_sources():
            shutil.copy2(path, core_dir / path.name)
        base = tmp / f"{base_module_name()}.py"
        shutil.copy2(_base_source(), base)
        project = [core_dir, base]
        cfg = tmp / CONFIG_NAME
        variables = target.table().for_pythonfmu().to_json()
        cfg.write_text(
            json.dumps(
                {**target.config, "core": core_dir.name, "base": base.stem, "variables": variables},
                indent=1,
                sort_keys=True,
            )
        )
        project.append(cfg)
        for name, text in target.files.items():
            (tmp / name).write_text(text)
            project.append(tmp / name)
        # the script sits beside its configuration, as it will in the FMU's resources/
        script = tmp / f"{target.script.stem}_{target.model.lower()}_{digest[:10]}.py"
        shutil.copy2(target.script, script)
        partial = out_dir / f".{target.model}.fmu.partial"
        FmuBuilder.build_FMU(
            script,
            dest=partial.with_suffix(".fmu"),
            project_files=project,
            canGetAndSetFMUstate=True,
            canSerializeFMUstate=True,
        )
        partial.with_suffix(".fmu").replace(fmu)
    seconds = time.perf_counter() - start
    record.write_text(json.dumps({"hash": digest, "seconds": seconds, "built": time.time()}))
    return BuildRecord(target.model, fmu, True, seconds, fmu.stat().st_size)


def build_all(
    out_dir: Path = DEFAULT_OUT,
    *,
    only: list[str] | None = None,
    force: bool = False,
    targets: list[FmuTarget] | None = None,
    progress=print,
    backend: str = "pythonfmu",
    fmi_version: int = 2,
) -> list[BuildRecord]:
    """Build every FMU (or those named in ``only``) with ``backend`` for ``fmi_version`` (see
    :func:`build_fmu`), printing what was built."""
    targets = targets if targets is not None else default_targets()
    if only:
        known = {t.model for t in targets}
        unknown = sorted(set(only) - known)
        if unknown:
            raise ValueError(f"--only {unknown[0]}: no such FMU (known: {', '.join(sorted(known))})")
        targets = [t for t in targets if t.model in only]
    records = []
    for target in targets:
        rec = build_fmu(target, out_dir, force=force, backend=backend, fmi_version=fmi_version)
        if progress:
            what = f"built in {rec.seconds:.2f} s" if rec.built else "up to date"
            progress(f"{rec.model:<22} {what:<18} {rec.size / 1024:8.1f} KiB  {rec.path}")
        records.append(rec)
    return records

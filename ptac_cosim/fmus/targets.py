"""What the FMUs are built from: one :class:`FmuTarget` per FMU — the controller (one per
controller spec) and the plants — and the record of a build.

A target holds the FMU's model name, its adapter script (``fmu_src/ptac_controller.py`` or
``plants/ptac_plant.py``), its configuration (form, n, q, the parameters' defaults and docs, the
DefaultExperiment) and the files bundled beside it (the generated law or plant module); its
variable table (:mod:`ptac_cosim.fmus.variables`) is computed from the configuration and is the
interface of both back ends (:mod:`ptac_cosim.fmus.build`). :func:`fmu_targets` chooses the
targets of a scenario: built from the scenario file's own values, so that an override does not
rebuild an FMU.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from .. import core as _core_pkg
from ..config.scenario import Scenario, load_scenario, scenario_names
from ..core.errors import ParameterError
from ..core.params import ControllerParams
from .parameters import controller_defaults, default_discretisation
from .variables import VariableTable, controller_table, plant_table

__all__ = [
    "FmuTarget",
    "BuildRecord",
    "CONFIG_NAME",
    "camel_name",
    "controller_target",
    "plant_target",
    "equations_plant_target",
    "scenario_targets",
    "default_targets",
    "fmu_targets",
    "controller_fmu_target",
    "existing_build",
]


#: The FMU configuration bundled in its resources (the pythonfmu adapters read it).
CONFIG_NAME = "ptac_fmu.json"
#: Part of every content hash: a change of what a build writes rebuilds every FMU.
BUILDER_VERSION = "1"

#: The controller FMU's parameter descriptions (the model description's ``description``).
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
        for path in [*core_sources(), base_source(), Path(__file__).with_name("variables.py")]:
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


def core_sources() -> list[Path]:
    """The kernel's source files (:mod:`ptac_cosim.core`), bundled into every pythonfmu FMU."""
    return sorted(Path(_core_pkg.__file__).parent.glob("*.py"))


def base_source() -> Path:
    """The safe FMU base class's source (``fmu_src/ptac_fmu_base.py``), bundled into every pythonfmu FMU."""
    return _source("ptac_cosim.fmus._fmu_src", "ptac_fmu_base.py")


def base_module_name() -> str:
    """The versioned module name of the safe FMU base class bundled into every FMU."""
    return f"ptac_fmu_base_{hashlib.sha256(base_source().read_bytes()).hexdigest()[:12]}"


def core_package_name() -> str:
    h = hashlib.sha256()
    for path in core_sources():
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
        "defaults": {**controller_defaults(params), "discretisation": default_discretisation(spec.form)},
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


#: Model-name tags of the comparison controllers' FMUs (``WingRockHuaController`` ...).
FORM_TAGS = {"hua": "Hua", "linear": "Linear"}


def fmu_targets(scn: Scenario, base: Scenario):
    """The FMU targets for a scenario: built from the scenario file's own values (so an
    override does not rebuild an FMU), unless the override changed the spec or the plant.

    A changed spec gets its own model name: ``<Name><Form>Controller`` when only the form
    changed to a comparison controller's (``hua``, ``linear``), else
    ``<Name>Controller_<spec hash>``.
    """
    ctrl = controller_fmu_target(scn, base)
    eq, base_eq = scn.equations, base.equations
    same = base.plant.name == scn.plant.name and (
        eq is None or (base_eq is not None and base_eq.spec_hash() == eq.spec_hash())
    )
    return ctrl, plant_target(base if same else scn)


def controller_fmu_target(scn: Scenario, base: Scenario):
    """The controller FMU target of a scenario (see :func:`fmu_targets`): built from the file's
    own values unless the spec changed."""
    spec, base_spec = scn.controller_spec(), base.controller_spec()
    spec_same = spec.spec_hash() == base_spec.spec_hash()
    ctrl_src = base if spec_same else scn
    model = None
    if not spec_same:
        tag = FORM_TAGS.get(spec.form) if spec.canonical_phi == base_spec.canonical_phi else None
        model = (
            f"{camel_name(scn.name)}{tag}Controller"
            if tag
            else f"{camel_name(scn.name)}Controller_{spec.spec_hash()[:8]}"
        )
    return controller_target(ctrl_src.name, spec, ctrl_src.params, model=model)


def equations_connect(scn: Scenario) -> list[str]:
    """The ``OUT=IN`` pair that wires a plant from equations whose input is not named ``u`` (the
    controller's u → the plant's input; its outputs are x1..xn, the controller's names)."""
    eq = scn.equations
    return [f"u={eq.input}"] if eq is not None and eq.input != "u" else []

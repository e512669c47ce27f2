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

import json
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from ..config.settings import TARGETS
from .targets import (
    CONFIG_NAME,
    BuildRecord,
    FmuTarget,
    base_module_name,
    base_source,
    controller_fmu_target,
    core_package_name,
    core_sources,
    default_targets,
    equations_connect,
    existing_build,
    fmu_targets,
)

if TYPE_CHECKING:
    from ..config.experiment import Experiment

__all__ = [
    "build_fmu",
    "experiment_fmus",
    "ExperimentFmus",
    "build_all",
    "DEFAULT_OUT",
    "BACKENDS",
    "backend_dir",
    "FMI_VERSIONS",
    "check_fmi_version",
]

DEFAULT_OUT = Path("build") / "fmus"
#: The FMU back ends of :func:`build_fmu`: the build targets a run may ask for.
BACKENDS = TARGETS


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
    return _BUILDERS[backend]()(target, Path(out_dir), force=force, fmi_version=fmi_version)


def _build_pythonfmu(target: FmuTarget, out_dir: Path, *, force: bool, fmi_version: int) -> BuildRecord:
    """The pythonfmu back end (FMI 2.0): the adapter script, a copy of the core, the base class,
    the configuration and the target's files, packed by pythonfmu's ``FmuBuilder``."""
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
        for path in core_sources():
            shutil.copy2(path, core_dir / path.name)
        base = tmp / f"{base_module_name()}.py"
        shutil.copy2(base_source(), base)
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


class ExperimentFmus(NamedTuple):
    """The two FMUs of an experiment's co-simulation and the ``OUT=IN`` pairs that wire them
    beyond the equal names."""

    controller: Path
    plant: Path
    connect: tuple[str, ...]


def experiment_fmus(exp: Experiment, fmu_dir: Path = DEFAULT_OUT) -> ExperimentFmus:
    """The FMUs of an experiment, built on demand (only what changed) for its
    ``settings.target`` and ``settings.fmi_version`` under ``fmu_dir`` (:func:`backend_dir`): the
    controller of its spec and its plant — the scenario's own FMU (``[plant] fmu``), a
    ``--plant`` FMU (``exp.plant_fmu``), or the shipped or equation plant's, built — with the
    scenario's and the experiment's ``connect`` pairs (a plant from equations whose input is not
    ``u``: :func:`~ptac_cosim.fmus.targets.equations_connect`)."""
    scn, target, version = exp.scenario, exp.settings.target, exp.settings.fmi_version
    folder = backend_dir(fmu_dir, target, version)

    def build(fmu_target: FmuTarget) -> Path:
        return build_fmu(fmu_target, folder, backend=target, fmi_version=version).path

    if scn.external is not None:  # the scenario's plant is an FMU of its own: no shipped plant
        ctrl = build(controller_fmu_target(scn, exp.fmu_base))
        plant = exp.plant_fmu if exp.plant_fmu is not None else scn.external.path
        return ExperimentFmus(ctrl, Path(plant), (*scn.external.connect, *exp.connect))
    ctrl_t, plant_t = fmu_targets(scn, exp.fmu_base)
    ctrl = build(ctrl_t)
    if exp.plant_fmu is not None:
        return ExperimentFmus(ctrl, Path(exp.plant_fmu), tuple(exp.connect))
    return ExperimentFmus(ctrl, build(plant_t), (*equations_connect(scn), *exp.connect))


def _native_builder() -> Callable[..., BuildRecord]:
    from .native import build_native_fmu  # the C tool chain is loaded only for a native build

    return build_native_fmu


#: The back ends by target name (:data:`~ptac_cosim.config.settings.TARGETS`), each a function
#: that returns the builder ``(target, out_dir, *, force, fmi_version) -> BuildRecord``.
_BUILDERS: dict[str, Callable[[], Callable[..., BuildRecord]]] = {
    "pythonfmu": lambda: _build_pythonfmu,
    "native": _native_builder,
}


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

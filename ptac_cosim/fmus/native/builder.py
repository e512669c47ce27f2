"""Building a native FMU: C sources from the project and the spec, compiled, zipped.

An FMU ``<Model>.fmu`` holds

* ``modelDescription.xml`` (:mod:`.model_description`, or :mod:`.model_description3` for
  FMI 3.0, from the variable table);
* ``sources/``: every C file compiled (the FMI layer ``ptac_fmi2.c`` and what it shares with
  ``ptac_fmi3.c``, ``ptac_layer.c``, the model glue, the
  numerics, ``ptac_util.c``, the generated variable table ``ptac_vars.c``, the shared constants ``ptac_shared.h``
  (:mod:`.cshared`) and, for a
  controller, the generated law unit ``ptac_law.c``), every header they include and the FMI
  2.0 headers (from fmpy's ``c-code``), so an importer can build it for its own platform
  (``<SourceFiles>`` lists the ``.c`` files; compile them with ``-I sources``, C99);
* ``binaries/<platform>/<Model>.<so|dll|dylib>`` (see :mod:`.compilers` for which binary each
  folder carries);

An FMI 3.0 build (``fmi_version=3``) compiles ``ptac_fmi3.c`` in place of ``ptac_fmi2.c``, over
the same glue and table, ships the FMI 3.0 headers and ``sources/buildDescription.xml`` (FMI 3.0
lists the source files there), and names its binary folders as FMI 3.0 does
(:func:`.compilers.fmi3_platform`: ``x86_64-linux``, ``x86_64-windows``, ``x86_64-darwin``,
``aarch64-darwin``).
* ``resources/ptac_fmu.json``: the configuration and the variable table (for the record; the
  binaries need no resources).

A build is skipped when ``<out>/<Model>.build.json`` records the same content hash: the C
sources, the law unit, the configuration, the table, this package's sources and the identity
of every compiler used.
"""

from __future__ import annotations

import hashlib
import json
import re
import tempfile
import time
import uuid
import zipfile
from dataclasses import fields
from pathlib import Path
from typing import TYPE_CHECKING

from .compilers import Compiler, fmi3_platform, system_cc, universal_macho, zig_available, zig_targets
from .cshared import SHARED_H, shared_h
from .ctable import config_h, vars_c
from .model_description import model_description
from .model_description3 import build_description, model_description3

if TYPE_CHECKING:
    from ..targets import BuildRecord, FmuTarget
    from ..variables import VariableTable

__all__ = ["build_native_fmu", "C_DIR", "fmi_headers_dir", "native_sources", "FMI_VERSIONS"]

#: The project's C sources of the native FMUs.
C_DIR = Path(__file__).with_name("c")
NATIVE_BUILDER_VERSION = "1"
#: The FMI versions a native FMU is built for.
FMI_VERSIONS = (2, 3)
_LAYER = {2: "ptac_fmi2.c", 3: "ptac_fmi3.c"}
_KIND_SOURCES = {
    "controller": ("ptac_ctrl_fmu.c", "ptac_ctrl.c"),
    "plant": ("ptac_plant_fmu.c", "ptac_plant.c", "ptac_dop853.c"),
    # a plant from equations: the event stepper and its glue, the generated unit (ptac_eqplant_model.c)
    "equations": ("ptac_eqplant_fmu.c", "ptac_eqplant.c", "ptac_dop853.c", "ptac_eqplant_model.c"),
}
_FMI_HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.MULTILINE)


def fmi_headers_dir() -> Path:
    """fmpy's copy of the FMI 2.0 and 3.0 standard headers."""
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def _is_equations(target: FmuTarget) -> bool:
    return target.kind == "plant" and target.config.get("plant") == "equations"


def _law_files(target: FmuTarget) -> dict[str, str]:
    if _is_equations(target):  # the C unit generated from the plant's equations
        from ...synthesis.plant_cache import plant_c_sources
        from ...synthesis.plant_spec import PlantEquations

        eq = PlantEquations.from_table(target.config["equations"])
        return {path.name: path.read_text() for path in plant_c_sources(eq)}
    if target.kind != "controller":
        return {}
    if target.spec is None:
        raise ValueError(f"{target.model}: a native controller needs its spec (FmuTarget.spec)")
    from ...synthesis import law_c_sources

    header, source = law_c_sources(target.spec, verbose=True)
    return {header.name: header.read_text(), source.name: source.read_text()}


def _check_version(fmi_version: int) -> int:
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version {fmi_version!r}: must be one of {', '.join(map(str, FMI_VERSIONS))}")
    return int(fmi_version)


def native_sources(target: FmuTarget, table: VariableTable, guid: str, fmi_version: int = 2) -> dict[str, str]:
    """Every file of the FMU's ``sources/`` (name → text): the C files and the headers they include.

    Parameters
    ----------
    target : FmuTarget
    table : VariableTable
        The FMU's variable table (native view).
    guid : str
        The GUID ``ptac_vars.c`` carries.
    fmi_version : {2, 3}
        Which FMI layer (``ptac_fmi2.c`` or ``ptac_fmi3.c``) and headers.
    """
    fmi_version = _check_version(fmi_version)
    files: dict[str, str] = {}
    generated = {
        "ptac_vars.c": vars_c(table, target.config, guid, _plant_fields(target)),
        "ptac_fmu_config.h": config_h(table, target.config),
        SHARED_H: shared_h(),  # printed from the Python constants (the copy in C_DIR is for other builds)
        **_law_files(target),
    }
    fmi = fmi_headers_dir()

    def text_of(name: str) -> str:
        if name in generated:
            return generated[name]
        for folder in (C_DIR, fmi):
            if (folder / name).is_file():
                return (folder / name).read_text()
        raise FileNotFoundError(f"C file {name} not found in {C_DIR} or {fmi}")

    todo = [
        _LAYER[fmi_version],
        "ptac_layer.c",
        "ptac_util.c",
        *_KIND_SOURCES["equations" if _is_equations(target) else target.kind],
        "ptac_vars.c",
        *(["ptac_law.c"] if target.kind == "controller" else []),
    ]
    todo += list(_FMI_HEADERS[fmi_version])
    while todo:
        name = todo.pop(0)
        if name in files:
            continue
        files[name] = text_of(name)
        todo += _INCLUDE.findall(files[name])
    return files


def _plant_fields(target: FmuTarget) -> list[str] | None:
    if target.kind != "plant":
        return None
    if _is_equations(target):
        return list(target.config["equations"]["parameters"])
    from ...core.plants import PLANTS

    return [f.name for f in fields(PLANTS[target.config["plant"]])]


def _compilers(cross: bool | None) -> list[Compiler]:
    use_zig = zig_available() if cross is None else cross
    return [system_cc(), *(zig_targets() if use_zig else [])]


def _content_hash(
    target: FmuTarget, table: VariableTable, files: dict[str, str], compilers: list[Compiler], fmi_version: int = 2
) -> str:
    h = hashlib.sha256()
    version = "" if fmi_version == 2 else f"|fmi{fmi_version}"  # the FMI 2.0 hashes stay what they were
    h.update(f"native|{NATIVE_BUILDER_VERSION}|{target.kind}|{target.model}{version}".encode())
    h.update(json.dumps(target.config, sort_keys=True).encode())
    h.update(json.dumps(table.to_json(), sort_keys=True).encode())
    for name in sorted(files):
        if name != "ptac_vars.c":  # it holds the GUID, which is made of this hash
            h.update(name.encode())
            h.update(files[name].encode())
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.read_bytes())
    for c in compilers:
        h.update(c.identity().encode())
    return h.hexdigest()


def _compile_all(
    model: str, src: Path, work: Path, compilers: list[Compiler], fmi_version: int = 2
) -> tuple[dict, dict, dict]:
    """Compile the FMU's binaries: (platform → file, platform → compiler names, compiler → warnings).

    FMI 2.0 folders are ``linux64``, ``win64``, ``darwin64`` (one universal dylib); FMI 3.0
    folders ``<arch>-<os>`` (:func:`.compilers.fmi3_platform`), one binary each."""
    c_files = sorted(src.glob("*.c"))
    built: dict[str, list[Path]] = {}
    who: dict[str, list[str]] = {}
    warnings: dict[str, str] = {}
    for c in compilers:
        out = work / c.name.replace(":", "_") / f"{model}{c.suffix}"
        out.parent.mkdir(parents=True)
        warnings[c.name] = c.compile(c_files, src, out)
        folder = c.platform if fmi_version == 2 else fmi3_platform(c)
        if c.platform == "linux64" and c.name != "cc":  # the glibc-2.17 build replaces the cc build
            built.pop(folder, None)
            who.pop(folder, None)
        built.setdefault(folder, []).append(out)
        who.setdefault(folder, []).append(c.name)
    binaries = {}
    for platform, paths in built.items():
        if len(paths) == 1:
            binaries[platform] = paths[0]
        else:  # darwin64: x86_64 + arm64 in one universal dylib
            fat = work / f"{platform}_universal" / paths[0].name
            fat.parent.mkdir()
            universal_macho(paths, fat)
            binaries[platform] = fat
    return binaries, who, warnings


def build_native_fmu(
    target: FmuTarget, out_dir: Path, *, force: bool = False, cross: bool | None = None, fmi_version: int = 2
) -> BuildRecord:
    """Build the native (C) FMU of a target into ``out_dir`` unless an up-to-date build is there.

    Parameters
    ----------
    target : ptac_cosim.fmus.targets.FmuTarget
    out_dir : Path
        Where ``<Model>.fmu`` and ``<Model>.build.json`` land.
    force : bool
        Rebuild even when the record holds the same content hash.
    cross : bool, optional
        Also cross-compile win64, darwin64 and the glibc 2.17 linux64 binary with ziglang
        (default: when ``ziglang`` is importable).
    fmi_version : {2, 3}
        FMI 2.0 or FMI 3.0 Co-Simulation (the same variables and numerics).

    Returns
    -------
    ptac_cosim.fmus.targets.BuildRecord

    Raises
    ------
    ptac_cosim.fmus.native.compilers.CompileError
        If a compiler fails (its command line and output in the message).
    """
    from ..targets import CONFIG_NAME, BuildRecord, existing_build

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{target.model}.fmu"
    record = out_dir / f"{target.model}.build.json"
    fmi_version = _check_version(fmi_version)
    table = target.table()
    compilers = _compilers(cross)
    files = native_sources(target, table, guid="", fmi_version=fmi_version)
    digest = _content_hash(target, table, files, compilers, fmi_version)
    done = None if force else existing_build(target.model, fmu, record, digest)
    if done is not None:
        return done
    start = time.perf_counter()
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"
    files["ptac_vars.c"] = vars_c(table, target.config, guid, _plant_fields(target))
    with tempfile.TemporaryDirectory(prefix="ptac_native_") as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        src.mkdir()
        for name, text in files.items():
            (src / name).write_text(text)
        binaries, who, warnings = _compile_all(target.model, src, tmp / "build", compilers, fmi_version)
        c_files = sorted(n for n in files if n.endswith(".c"))
        if fmi_version == 2:
            xml = model_description(
                table,
                model=target.model,
                guid=guid,
                description=target.config["description"],
                sources=c_files,
                experiment=target.experiment(),
            )
        else:
            xml = model_description3(
                table,
                model=target.model,
                guid=guid,
                description=target.config["description"],
                experiment=target.experiment(),
            )
            files["buildDescription.xml"] = build_description(target.model, c_files)
            (src / "buildDescription.xml").write_text(files["buildDescription.xml"])
        partial = out_dir / f".{target.model}.fmu.partial"
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", xml)
            for name in sorted(files):
                z.write(src / name, f"sources/{name}")
            for platform, path in sorted(binaries.items()):
                z.write(path, f"binaries/{platform}/{path.name}")
            config = {**target.config, "variables": table.to_json(), "guid": guid}
            z.writestr(f"resources/{CONFIG_NAME}", json.dumps(config, indent=1, sort_keys=True))
        partial.replace(fmu)
    seconds = time.perf_counter() - start
    record.write_text(
        json.dumps(
            {"hash": digest, "seconds": seconds, "built": time.time(), "binaries": who, "warnings": warnings},
            indent=1,
        )
    )
    return BuildRecord(target.model, fmu, True, seconds, fmu.stat().st_size)

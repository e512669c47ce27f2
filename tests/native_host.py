"""Driving the C test host ``tests/c/ptac_host.c`` from Python: compile it, write its config, run it.

The host (see the comment at the top of ``tests/c/ptac_host.c``) loads native FMUs with
``dlopen`` (``LoadLibrary`` on Windows) and calls nothing but fmi2 functions. Python only
prepares its input: the value references, model identifiers and GUIDs come from the model
descriptions (:func:`host_config`), and the native FMUs from :func:`build_native`. Used by
``tests/test_native_host.py`` and ``scripts/asan_native.py``.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = [
    "HOST_SOURCE",
    "HOST3_SOURCE",
    "WARNINGS",
    "fmi_include_dir",
    "compile_host",
    "build_native",
    "extract",
    "loop_settings",
    "host_config",
    "run_host",
    "number",
]

HOST_SOURCE = Path(__file__).resolve().parent / "c" / "ptac_host.c"
#: The FMI 3.0 host (the same config; fmi3 calls alone).
HOST3_SOURCE = Path(__file__).resolve().parent / "c" / "ptac_host3.c"
#: The warning flags the host compiles clean under (the test adds -Werror).
WARNINGS = ("-std=c99", "-Wall", "-Wextra", "-pedantic")


def fmi_include_dir() -> Path:
    """The FMI 2.0 and 3.0 headers fmpy ships (``fmpy/c-code``)."""
    import fmpy

    path = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (path / "fmi2FunctionTypes.h").is_file():
        raise FileNotFoundError(f"no FMI 2.0 headers in {path}")
    return path


def compile_host(
    out: Path,
    *,
    compiler: Sequence[str] = ("cc",),
    flags: Sequence[str] = ("-O2",),
    windows: bool = False,
    werror: bool = True,
    source: Path = HOST_SOURCE,
) -> Path:
    """Compile the host (``source``: :data:`HOST_SOURCE`, or :data:`HOST3_SOURCE` for FMI 3.0)
    into the file ``out`` (``.exe`` added for ``windows``); its path.

    ``compiler`` is the command (``("cc",)``, or ``(python, "-m", "ziglang", "cc", "-target",
    "x86_64-windows-gnu")`` for win64). Raises ``subprocess.CalledProcessError`` with the
    compiler's messages on failure.
    """
    out = Path(out).with_suffix(".exe") if windows else Path(out)
    libs = [] if windows else ["-ldl", "-lm"]
    cmd = [*compiler, *WARNINGS, *(["-Werror"] if werror else []), *flags, f"-I{fmi_include_dir()}"]
    cmd += [str(source), "-o", str(out), *libs]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out


def build_native(scenario: str, out_dir: Path, fmi_version: int = 2) -> dict[str, Path]:
    """Build a scenario's native controller and plant FMUs (FMI ``fmi_version``) into ``out_dir``:
    {role: .fmu path}."""
    from ptac_cosim.config.scenario import load_scenario
    from ptac_cosim.fmus.build import build_fmu
    from ptac_cosim.fmus.targets import scenario_targets

    ctrl, plant = scenario_targets(load_scenario(scenario))
    return {
        "controller": build_fmu(ctrl, out_dir, backend="native", fmi_version=fmi_version).path,
        "plant": build_fmu(plant, out_dir, backend="native", fmi_version=fmi_version).path,
    }


def extract(fmu: Path, where: Path) -> Path:
    """Unzip one FMU into ``where`` (replacing an older copy); the directory."""
    from fmpy import extract as fmpy_extract

    shutil.rmtree(where, ignore_errors=True)
    fmpy_extract(str(fmu), unzipdir=str(where))
    return where


def loop_settings(scenario: str) -> dict[str, float]:
    """T, Δτ, h_max and the stop time of a scenario's τ-uniform co-simulation."""
    from ptac_cosim.config.scenario import DEFAULTS, load_scenario

    scn = load_scenario(scenario)
    cosim = scn.data.get("cosim", {})
    return {
        "T": float(scn.params.T),
        "dtau": float(cosim.get("dtau", DEFAULTS["cosim.dtau"])),
        "h_max": float(cosim.get("h_max", DEFAULTS["cosim.h_max"])),
        "end": float(scn.stop_time),
    }


def host_config(
    dirs: Mapping[str, Path],
    settings: Mapping[str, float] | None = None,
    *,
    starts: Mapping[str, Mapping[str, float]] | None = None,
    path_style=str,
) -> str:
    """The host's config text for unzipped FMUs ``{"controller": dir, "plant": dir}``.

    Every variable is listed (``var`` lines: the fuzzer's table); for a controller and a plant
    the loop's couplings (``x``: controller input xi ← plant output xi, ``u``: plant input u ←
    controller output u); ``settings`` become directives (T, dtau, h_max, end, repeat,
    sequences, seed, ops, ...); ``starts`` are start values by role and variable name (set
    with setReal, or setInteger for an Integer/Enumeration). ``path_style`` maps a directory
    to the path the host sees (e.g. a Windows path under wine).
    """
    from fmpy import read_model_description

    lines = ["# ptac_host config (tests/native_host.py)"]
    mds = {}
    for role, folder in dirs.items():
        md = read_model_description(str(Path(folder) / "modelDescription.xml"))
        mds[role] = md
        lines.append(f"fmu {role} {md.coSimulation.modelIdentifier} {md.guid} {path_style(Path(folder))}")
        for v in md.modelVariables:
            lines.append(f"var {role} {v.type} {v.valueReference} {v.causality} {v.name}")
    if "controller" in mds and "plant" in mds:
        ctrl = {v.name: v for v in mds["controller"].modelVariables}
        plant = {v.name: v for v in mds["plant"].modelVariables}
        states = sorted(
            (n for n, v in plant.items() if v.causality == "output" and n[0] == "x" and n[1:].isdigit()),
            key=lambda n: int(n[1:]),
        )
        for name in states:
            lines.append(f"x {ctrl[name].valueReference} {plant[name].valueReference}")
        lines.append(f"u {ctrl['u'].valueReference} {plant['u'].valueReference}")
    for role, values in (starts or {}).items():
        by_name = {v.name: v for v in mds[role].modelVariables}
        for name, value in values.items():
            var = by_name[name]
            kind = "start" if var.type in ("Real", "Float64") else "istart"
            lines.append(f"{kind} {role} {var.valueReference} {float(value)!r}")
    for key, value in (settings or {}).items():
        lines.append(f"{key} {value!r}")
    return "\n".join(lines) + "\n"


def run_host(
    host: Path | Sequence[str],
    command: str,
    config: Path,
    *,
    env: Mapping[str, str] | None = None,
    timeout: float = 600.0,
    config_arg: str | None = None,
) -> tuple[subprocess.CompletedProcess, dict[str, str]]:
    """Run ``host command config`` (``host`` a path, or a command such as ``["wine", exe]``);
    the completed process and its ``key value`` lines as a dict. ``config_arg`` overrides the
    config path the host is given (e.g. a Windows path)."""
    argv = [str(host)] if isinstance(host, (str, Path)) else [str(a) for a in host]
    proc = subprocess.run(
        [*argv, command, config_arg or str(config)],
        capture_output=True,
        text=True,
        errors="replace",  # an FMU may log bytes that are not UTF-8
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )
    values = {}
    for line in proc.stdout.splitlines():
        key, _, value = line.partition(" ")
        if key:
            values[key] = value
    return proc, values


def number(values: Mapping[str, str], key: str) -> float:
    """One printed figure as a float (nan if absent)."""
    try:
        return float(values[key])
    except (KeyError, ValueError):
        return math.nan

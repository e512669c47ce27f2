"""Command-line options shared by several ``ptac-cosim`` sub-commands (and by :mod:`.campaign.command`)."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_fmu_dir_arg", "add_target_arg", "add_set_arg", "fmi_version_overrides"]


def add_target_arg(p: argparse.ArgumentParser, *, building: bool = False) -> None:
    """``--target pythonfmu|native``: which build of the FMUs (see :data:`ptac_cosim.fmus.build.BACKENDS`),
    and ``--fmi-version 2|3``: their FMI version (:func:`fmi_version_overrides` makes it a
    ``cosim.fmi_version`` override of a run)."""
    from ..fmus.build import BACKENDS

    what = (
        "which FMUs to build: pythonfmu (Python inside; needs Python with numpy/scipy where it runs) or native "
        "(C, needs nothing; into <out>/native)"
        if building
        else "which build of the FMUs to run: pythonfmu or native (C), as [cosim] target = ...; "
        "default: the scenario's [cosim] target, else pythonfmu"
    )
    p.add_argument("--target", choices=BACKENDS, default=None if not building else BACKENDS[0], help=what)
    p.add_argument(
        "--fmi-version",
        type=int,
        choices=(2, 3),
        default=None if not building else 2,
        help="FMI 2.0 (default) or FMI 3.0 Co-Simulation FMUs (3: --target native only)"
        + ("" if building else ", as [cosim] fmi_version = ..."),
    )


def add_fmu_dir_arg(p: argparse.ArgumentParser) -> None:
    """``--fmu-dir DIR``: where the FMUs are built, on demand (:data:`~ptac_cosim.fmus.build.DEFAULT_OUT`)."""
    from ..fmus.build import DEFAULT_OUT

    p.add_argument(
        "--fmu-dir", type=Path, default=DEFAULT_OUT, help=f"where FMUs are built (default {DEFAULT_OUT.as_posix()})"
    )


def add_set_arg(p: argparse.ArgumentParser, what: str) -> None:
    """``--set NAME=VALUE`` (repeatable, into ``args.overrides``); ``what`` says what it overrides."""
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="NAME=VALUE", help=what)


def fmi_version_overrides(args: argparse.Namespace) -> list:
    """``--fmi-version`` as a run's override, ``[("cosim.fmi_version", 3)]`` (none when not given):
    every command that runs FMUs takes it the way it takes ``--set cosim.fmi_version=3``."""
    version = getattr(args, "fmi_version", None)
    return [] if version is None else [("cosim.fmi_version", version)]

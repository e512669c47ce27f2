"""``ptac-cosim campaign SPEC.toml``: the command-line glue of :mod:`ptac_cosim.campaign`.

:func:`add_parser` adds the sub-command to the ``ptac-cosim`` parser, :func:`command` runs it:
the campaign (local process pool, or dask with ``--scheduler``), then the summary table, the
figures (``<out>/summary.png``) and the verdict. Bad input raises
:class:`~ptac_cosim.config.errors.ScenarioError` or :class:`~ptac_cosim.core.errors.ParameterError`,
which ``ptac-cosim`` turns into one line and exit status 2.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .args import add_fmu_dir_arg, add_target_arg, fmi_version_overrides

__all__ = ["add_parser", "command"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``campaign`` to the ``ptac-cosim`` sub-commands; returns its parser."""
    p = subparsers.add_parser(
        "campaign",
        help="run many co-simulations of a scenario (Monte-Carlo over x0 and plant data, grids) in parallel",
        description="Run a campaign spec (TOML: base scenario, [set] overrides, [vary.*] distributions, [grid] "
        "values; see ptac_cosim.campaign) on a local process pool (default) or a dask.distributed cluster, "
        "appending each finished run to <out>/runs.csv; then print the summary and the verdict on the "
        "prescribed-time property and draw <out>/summary.png. Exit status 0 when every run met the property, "
        "1 otherwise.",
    )
    p.add_argument("spec", metavar="SPEC.toml", help="a campaign spec file, or a shipped campaign's name")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: the number of cores)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS|local",
        help="run on the dask.distributed scheduler at ADDRESS, or 'local' for a LocalCluster of N workers "
        "(needs the [dask] extra)",
    )
    p.add_argument("--out", type=Path, help="output directory (default: out/<campaign name>)")
    p.add_argument("--resume", action="store_true", help="continue the campaign in --out: skip its finished runs")
    p.add_argument("--trajectories", action="store_true", help="also write each run's trajectory, <out>/runs/<id>.csv")
    add_fmu_dir_arg(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_target_arg(p)
    return p


def command(args: argparse.Namespace) -> int:
    """Run ``ptac-cosim campaign``; 0 when every run met the prescribed-time property, else 1."""
    from ..campaign.driver import run_campaign
    from ..campaign.spec import load_campaign

    spec = load_campaign(args.spec)
    spec = spec.with_target(args.target)
    if fmi_version_overrides(args):  # --fmi-version: as [set] cosim.fmi_version = ...
        spec = spec.with_fixed(*fmi_version_overrides(args))
    result = run_campaign(
        spec,
        workers=args.workers,
        scheduler=args.scheduler,
        out=args.out,
        resume=args.resume,
        progress=not args.no_progress,
        trajectories=True if args.trajectories else None,
        fmu_dir=args.fmu_dir,
    )
    print(result.summary())
    if result.rows:
        print(f"wrote {result.out / 'runs.csv'}\nwrote {result.plot()}")
    return 0 if not result.not_met() else 1

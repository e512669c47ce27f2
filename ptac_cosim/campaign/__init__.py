"""Campaigns: many co-simulations of one scenario — Monte-Carlo over x(0) and plant data, grids.

A campaign spec is a TOML file (shipped ones live in ``ptac_cosim/data/campaigns/``)::

    [campaign]
    scenario = "wing-rock"        # a shipped scenario or a .toml path (relative to the spec)
    samples = 1000                # Monte-Carlo samples (per grid point)
    seed = 1
    tol = 1e-6                    # the prescribed-time property: ‖x(T(1-δ))‖ <= tol·max(1, ‖x(0)‖)
    settle_tol = 1e-3             # settling time: ‖x(t)‖ <= settle_tol·max(1, ‖x(0)‖) from then on

    [set]                         # fixed overrides, for every run (as --set)
    "controller.params.b_lower" = 1.4

    [vary.x0]                     # a distribution per varied value
    kind = "uniform"
    low = [-10, -10]
    high = [10, 10]

    [vary."plant.params.theta1"]
    kind = "uniform"
    low = 0.8
    high = 1.2
    scale = true                  # the draw multiplies the base scenario's value

    [grid]                        # the cartesian product of these, times the samples
    "controller.params.T" = [0.5, 1.0]

Every key names a scenario value by its dotted path or a unique suffix of it, as ``--set``
does (each is a dotted-path value of :meth:`ptac_cosim.config.experiment.Experiment.variant`); the
schedule is the scenario's ``[cosim]`` table (``cosim.dtau``, ``cosim.h_max``, ``cosim.schedule``).
Distributions: ``uniform`` (``low``, ``high``), ``normal`` (``mean``, ``std``),
``loguniform`` (``low``, ``high`` > 0), ``ball`` (``center``, ``radius``: uniform in the Euclidean
ball); bounds are scalars or lists as long as the value.
Other ``[campaign]`` fields: ``name``, ``mode``, ``checkpoints`` (fractions of T, default
:data:`ptac_cosim.config.settings.CHECKPOINT_FRACTIONS`: ``[0.5, 0.9, 0.99, 1 - 1e-3, 1 - 1e-6]``),
``metrics`` (a subset of :data:`METRICS`, default all), ``trajectories`` (also write each
run's trajectory) and ``check_conditions``.

Runs are numbered i = g·samples + j (grid point g, sample j). The draws of sample j come from
``numpy.random.SeedSequence(seed, spawn_key=(j, crc32(key)))`` — one stream per sample and
quantity, the same at every grid point (common random numbers) — so a run's inputs depend on
(seed, i) only, and a local pool and a dask cluster give the same table.

The scenario file is read once: the campaign's base :class:`~ptac_cosim.config.experiment.Experiment`
is its scenario with ``mode`` and the ``[set]`` values; each grid point's experiment is a
:meth:`~ptac_cosim.config.experiment.Experiment.variant` of it, and each run's a variant of its grid
point's with the run's draws, resolved in the calling process. A :class:`RunTask` carries the
run's experiment to the worker, which never reads the file; a draw that makes the run invalid
(a parameter out of its range) is an ``error`` row.

Each finished run is appended to ``<out>/runs.csv`` at once (one row, flushed); ``--resume``
skips the runs already there. A run that fails (an exception, a Discard, non-finite values)
is a row with its status and error; a worker process that dies mid-run is replaced and its
run retried once (process pool: the pool is recreated and the runs in flight re-run one at a
time, which finds the one whose worker dies; dask: the scheduler re-runs a task of a lost
worker, ``allowed-failures = 1`` on a ``--scheduler local`` cluster). Fault injection for
tests: the environment variable ``PTAC_CAMPAIGN_KILL=3,7`` makes the worker running run 3 or
7 kill itself (SIGKILL) at that run's first attempt (``7*``: at every attempt).

The FMUs are built once, in the calling process, and extracted once into ``<out>/.fmus/``
(removed at the end); each worker process keeps one system per FMU pair and resets its
instances between runs (``fmi2Reset`` and the set-up again: 1–4 ms a run, against about 20 ms
for free + re-instantiate and 40–90 ms for extract + instantiate, ``benchmarks/campaign_reuse.py``).
With a remote dask cluster, the workers must see the FMU and ``--out`` directories (a shared
file system).

Metrics per run, all from :mod:`ptac_cosim.results.metrics` (norms are Euclidean, ‖x(0)‖ as
recorded): ``xnorm_0``, ‖x‖ at the checkpoints (``xnorm_0.5T`` ...) and at the end of the prescribed phase T(1 − δ)
(``xnorm_end``, at ``t_end``; a mode without T uses fractions of the stop time and ends
there), ``settling_time`` (log-interpolated between the recorded points, NaN if never
settled), ``max_u`` and ``u_0`` (|u| at the start), the final estimates, ``steps``,
``step_over_hint`` (the largest ratio of a step to the controller's recommended step
``h_next`` at its start: above 1, the schedule stepped past the sampled loop's stable step),
``wall_time``, ``status`` (``finished``, ``discarded``, ``failed`` — as the master reports —,
``non-finite``, ``error`` for an exception, e.g. a parameter a draw made invalid, ``killed``
for a run whose worker died twice), ``met``,
``attempts``, ``worker`` (its process id) and ``error``.

The modules: :mod:`~ptac_cosim.campaign.spec` (the spec), :mod:`~ptac_cosim.campaign.runs` (a
run's task, row and :func:`execute`), :mod:`~ptac_cosim.campaign.executors` (process pool,
dask), :mod:`~ptac_cosim.campaign.table` (``runs.csv``), :mod:`~ptac_cosim.campaign.result`
(verdict, summary, figure), :mod:`~ptac_cosim.campaign.driver` (the plan, :func:`run_campaign`)
and :mod:`~ptac_cosim.cli.campaign` (``ptac-cosim campaign``). The names below are
imported from them when first used, so that ``ptac-cosim`` (which imports the command) starts
without them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .driver import base_experiment, run_campaign
    from .result import CampaignResult
    from .runs import KILL_ENV, RunTask, execute
    from .spec import (
        CAMPAIGN_KEYS,
        KINDS,
        METRICS,
        CampaignSpec,
        Vary,
        campaign_from_dict,
        campaign_names,
        load_campaign,
    )
    from .table import TABLE, RunTable, read_table

#: Each public name and the module it lives in.
_HOMES = {
    "CampaignSpec": "spec",
    "Vary": "spec",
    "load_campaign": "spec",
    "campaign_from_dict": "spec",
    "campaign_names": "spec",
    "METRICS": "spec",
    "KINDS": "spec",
    "CAMPAIGN_KEYS": "spec",
    "RunTask": "runs",
    "execute": "runs",
    "KILL_ENV": "runs",
    "read_table": "table",
    "RunTable": "table",
    "TABLE": "table",
    "CampaignResult": "result",
    "run_campaign": "driver",
    "base_experiment": "driver",
}

__all__ = [
    "CampaignSpec",
    "CampaignResult",
    "Vary",
    "RunTask",
    "load_campaign",
    "campaign_from_dict",
    "campaign_names",
    "read_table",
    "run_campaign",
    "base_experiment",
    "execute",
    "METRICS",
    "KINDS",
    "CAMPAIGN_KEYS",
    "KILL_ENV",
    "TABLE",
    "RunTable",
]


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_HOMES})

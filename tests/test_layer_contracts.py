"""What the layers promise each other at run time (the import rules are tests/test_layers.py).

* The FMU layer owns an FMU's parameter interface: a co-simulation asks it for the start values
  once per FMU (``fmus.parameters.controller_starts``, ``plant_starts``), and nothing else of
  the co-simulation computes an FMU's values.
* The Experiment is configuration: making one — and running the monolithic reference of it —
  loads no co-simulation module (nor fmpy).
"""

from __future__ import annotations

import subprocess
import sys
from collections import Counter

import pytest

from ptac_cosim import experiment, simulate
from ptac_cosim.fmus import parameters


def _calls_into(module_name: str, run, *, prefix: bool = False) -> list[tuple[str, str]]:
    """(caller module, function) of every Python call into ``module_name`` (``prefix``: into any
    module under it, the function then named ``module.function``) while ``run()`` runs."""
    seen: list[tuple[str, str]] = []

    def profile(frame, event, arg):
        name = frame.f_globals.get("__name__", "")
        if prefix and event == "call" and name.startswith(module_name):
            caller = frame.f_back.f_globals.get("__name__", "?") if frame.f_back is not None else "?"
            seen.append((caller, f"{name}.{frame.f_code.co_name}"))
        elif event == "call" and name == module_name:
            caller = frame.f_back.f_globals.get("__name__", "?") if frame.f_back is not None else "?"
            seen.append((caller, frame.f_code.co_name))

    sys.setprofile(profile)
    try:
        run()
    finally:
        sys.setprofile(None)
    return seen


@pytest.mark.parametrize("target", ["pythonfmu", "native"])
def test_a_cosimulation_asks_the_fmu_layer_for_start_values_once_per_fmu(fmu_dir, target):
    exp = experiment("wing-rock", target=target)
    simulate(exp, fmu_dir=fmu_dir)  # the FMUs built (or found up to date) outside the count
    calls = _calls_into(parameters.__name__, lambda: simulate(exp, fmu_dir=fmu_dir))
    # (the FMU targets read the same parameter map for the FMUs' own defaults: the build, not a run's values)
    entered = [(caller, fn) for caller, fn in calls if not caller.startswith("ptac_cosim.fmus")]
    assert entered == [("ptac_cosim.cosim.system", "controller_starts"), ("ptac_cosim.cosim.system", "plant_starts")]
    inside = Counter(fn for _, fn in calls)
    # each value computed once: the parameters' map, the schedule's values, the plant's data
    assert inside["controller_start_values"] == inside["schedule_start_values"] == inside["plant_start_values"] == 1


def test_the_wiring_asks_the_fmu_layer_three_things(fmu_dir):
    """``cosim.system`` only wires: from the FMU layer it asks an experiment's FMUs (built on
    demand) and each FMU's start values — one call each — and computes nothing of them itself."""
    exp = experiment("wing-rock")
    simulate(exp, fmu_dir=fmu_dir)
    calls = _calls_into("ptac_cosim.fmus", lambda: simulate(exp, fmu_dir=fmu_dir), prefix=True)
    asked = [fn for caller, fn in calls if caller == "ptac_cosim.cosim.system"]
    assert asked == [
        "ptac_cosim.fmus.build.experiment_fmus",
        "ptac_cosim.fmus.parameters.controller_starts",
        "ptac_cosim.fmus.parameters.plant_starts",
    ]


def test_the_count_sees_a_second_ask(fmu_dir, monkeypatch):
    """The count above can fail: wiring that asks the FMU layer again shows up in it."""
    from ptac_cosim.cosim import system as wiring

    exp = experiment("wing-rock")
    simulate(exp, fmu_dir=fmu_dir)
    once = wiring.start_values

    def twice(e, s):
        once(e, s)
        return once(e, s)

    monkeypatch.setattr(wiring, "start_values", twice)
    calls = _calls_into(parameters.__name__, lambda: simulate(exp, fmu_dir=fmu_dir))
    assert Counter(fn for caller, fn in calls if caller == "ptac_cosim.cosim.system")["controller_starts"] == 2


def test_an_experiment_loads_no_cosimulation_module():
    code = (
        "import sys, ptac_cosim\n"
        "exp = ptac_cosim.experiment('wing-rock')\n"
        "made = sorted(m for m in sys.modules if m.startswith(('ptac_cosim.cosim', 'ptac_cosim.fmus', 'fmpy')))\n"
        "ptac_cosim.simulate(exp, engine='reference')\n"
        "ref = sorted(m for m in sys.modules if m.startswith(('ptac_cosim.cosim', 'fmpy')))\n"
        "print(made, ref, 'ptac_cosim.config.experiment' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[] [] True", out

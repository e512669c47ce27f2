"""A fixed-step FMI 3.0 importer written with fmpy's ``FMU3Slave`` alone (not the project's master).

What a tool that knows nothing about the prescribed time T does: it asks every FMU for the same
communication step h, exchanging x → controller → u → plant at each point (Gauss–Seidel, the
controller first). With ``early_return=True`` it instantiates with ``earlyReturnAllowed``: when
the controller ends a step early, the plant is stepped to its ``lastSuccessfulTime`` and the next
step (again h) starts there. ``docs/native.md`` shows this loop and its numbers.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np


def run_fixed_step(
    controller: str | Path,
    plant: str | Path,
    *,
    h: float,
    stop_time: float,
    early_return: bool,
    start_values: dict | None = None,
) -> dict:
    """Run the loop; returns ``t`` and ``x`` (arrays, one row per communication point), the
    number of ``early_returns`` and the controller's log messages (``log``)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    log: list[str] = []

    def logger(env, status, category, message):
        log.append(message.decode())

    fmus, dirs = {}, []
    for role, path in (("controller", controller), ("plant", plant)):
        md = read_model_description(str(path))
        unzip = extract(str(path))
        dirs.append(unzip)
        vrs = {v.name: v.valueReference for v in md.modelVariables}
        fmu = FMU3Slave(
            guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=role
        )
        fmu.instantiate(loggingOn=True, earlyReturnAllowed=early_return, logMessage=logger)
        fmus[role] = (fmu, vrs)
    (ctrl, cv), (plnt, pv) = fmus["controller"], fmus["plant"]
    n = sum(1 for name in pv if name.startswith("x0["))
    xs = [f"x{i + 1}" for i in range(n)]
    try:
        for fmu, _ in fmus.values():
            fmu.enterInitializationMode(startTime=0.0, stopTime=stop_time)
        for name, value in (start_values or {}).items():
            ctrl.setFloat64([cv[name]], [float(value)])
        for fmu, _ in fmus.values():
            fmu.exitInitializationMode()
        t, times, states, early = 0.0, [], [], 0
        while True:
            x = plnt.getFloat64([pv[v] for v in xs])
            times.append(t)
            states.append(x)
            if t >= stop_time:
                break
            ctrl.setFloat64([cv[v] for v in xs], x)
            plnt.setFloat64([pv["u"]], ctrl.getFloat64([cv["u"]]))
            step = min(h, stop_time - t)
            _, _, returned_early, last = ctrl.doStep(t, step)
            t_next = last if returned_early else t + step
            early += bool(returned_early)
            plnt.doStep(t, t_next - t)
            t = stop_time if stop_time - t_next < 1e-9 * h else t_next
        for fmu, _ in fmus.values():
            fmu.terminate()
    finally:
        for fmu, _ in fmus.values():
            fmu.freeInstance()
        for d in dirs:
            shutil.rmtree(d, ignore_errors=True)
    return {"t": np.array(times), "x": np.array(states), "early_returns": early, "log": log}

"""The floor a co-simulation master is measured against: a minimal hand-written fmpy loop.

:class:`MinimalLoop` holds one ``FMU2Slave`` of a controller FMU and one of a plant FMU
(FMI 2.0, instantiated once) and runs a closed loop over a given time grid with the fewest
fmpy calls that do the work: per step, set x (plant outputs → controller inputs, one
``setReal``), get the controller's Real outputs (one ``getReal``), set u (one ``setReal``),
doStep the controller, doStep the plant, get x (one ``getReal``); every point's values are
kept (a list of tuples). A run resets the instances (after the first), sets the start values
(one call per variable type), and enters and leaves initialization mode — what a master does
for a kept system. No checks beyond fmpy's own (which raises ``FMICallException`` on a
Discard or an Error), no logs, no schedule: the grid is given.

Used by ``benchmarks/master_overhead.py`` and ``benchmarks/campaign_floor.py``; not a script.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path


class MinimalLoop:
    """A controller FMU and a plant FMU (FMI 2.0 CS), connected by name, looped by hand.

    Parameters
    ----------
    controller, plant : path
        The ``.fmu`` files: the plant's Real outputs feed the controller's inputs of the same
        names, the controller's output ``u`` the plant's input ``u``.
    """

    def __init__(self, controller: str | Path, plant: str | Path) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.md, self.slaves, self._dirs = {}, {}, []
        for role, path in (("controller", controller), ("plant", plant)):
            md = read_model_description(str(path))
            if not str(md.fmiVersion).startswith("2."):
                raise ValueError(f"{path}: the minimal loop runs FMI 2.0 FMUs (this one is {md.fmiVersion})")
            unzip = extract(str(path))
            self._dirs.append(unzip)
            s = FMU2Slave(
                guid=md.guid,
                unzipDirectory=unzip,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=role,
            )
            s.instantiate()
            self.md[role], self.slaves[role] = md, s
        cv = {v.name: v for v in self.md["controller"].modelVariables}
        pv = {v.name: v for v in self.md["plant"].modelVariables}
        self.x_names = [n for n, v in pv.items() if v.causality == "output" and v.type == "Real"]
        self.y_names = [n for n, v in cv.items() if v.causality == "output" and v.type == "Real"]
        self.x_vrs = [pv[n].valueReference for n in self.x_names]
        self.cx_vrs = [cv[n].valueReference for n in self.x_names]
        self.y_vrs = [cv[n].valueReference for n in self.y_names]
        self.u_index = self.y_names.index("u")
        self.pu_vrs = [pv["u"].valueReference]
        self._vars = {"controller": cv, "plant": pv}
        self._runs = 0

    @property
    def names(self) -> list[str]:
        """The columns of a row: ``time``, the plant's outputs, the controller's Real outputs."""
        return ["time", *self.x_names, *self.y_names]

    def _start(self, role: str, values: Mapping) -> None:
        """Start values, one call per type (Real, Integer/Enumeration by item name, Boolean)."""
        s, vars_ = self.slaves[role], self._vars[role]
        real, integer, boolean = ([], []), ([], []), ([], [])
        for name, value in values.items():
            v = vars_[name]
            if v.type == "Real":
                real[0].append(v.valueReference), real[1].append(float(value))
            elif v.type == "Enumeration":
                item = next(i for i in v.declaredType.items if i.name == value or i.value == value)
                integer[0].append(v.valueReference), integer[1].append(int(item.value))
            elif v.type == "Integer":
                integer[0].append(v.valueReference), integer[1].append(int(value))
            elif v.type == "Boolean":
                boolean[0].append(v.valueReference), boolean[1].append(bool(value))
            else:
                raise TypeError(f"{role}.{name}: type {v.type} not handled by the minimal loop")
        for (vrs, vals), setter in ((real, s.setReal), (integer, s.setInteger), (boolean, s.setBoolean)):
            if vrs:
                setter(vrs, vals)

    def run(self, start_values: Mapping[str, Mapping], grid: Sequence[float]) -> list[tuple]:
        """One run over ``grid`` (its first point the start time, its last the stop time).

        Returns
        -------
        list of tuple
            One row per grid point: (t, x..., controller outputs...).
        """
        c, p = self.slaves["controller"], self.slaves["plant"]
        t0, t_stop = float(grid[0]), float(grid[-1])
        for role, s in (("controller", c), ("plant", p)):
            if self._runs:
                s.reset()
            s.setupExperiment(startTime=t0, stopTime=t_stop)
            self._start(role, start_values.get(role, {}))
            s.enterInitializationMode()
            s.exitInitializationMode()
        self._runs += 1
        cx, cy, pu, px, iu = self.cx_vrs, self.y_vrs, self.pu_vrs, self.x_vrs, self.u_index
        rows = []
        x = p.getReal(px)
        t = t0
        for t_next in grid[1:]:
            c.setReal(cx, x)
            y = c.getReal(cy)
            p.setReal(pu, [y[iu]])
            rows.append((t, *x, *y))
            h = t_next - t
            c.doStep(t, h)
            p.doStep(t, h)
            x = p.getReal(px)
            t = t_next
        c.setReal(cx, x)
        y = c.getReal(cy)
        rows.append((t, *x, *y))
        c.terminate()
        p.terminate()
        return rows

    def close(self) -> None:
        """Free both instances and remove their extracted copies."""
        import shutil

        for s in self.slaves.values():
            s.freeInstance()
        self.slaves = {}
        for d in self._dirs:
            shutil.rmtree(d, ignore_errors=True)
        self._dirs = []

"""Fuzzing harness for the FMUs: a call-sequence grammar, the worker that plays it, a client.

A *sequence* is a list of FMI calls on one fresh instance of one FMU (JSON, so that it
crosses a process boundary): parameters and inputs drawn from finite, huge, tiny,
negative, zero, NaN and ±Inf values, step sizes from 1e-15 to 10 with steps landing on,
across and past T, and calls in the wrong state (doStep before initialisation, a parameter
set after it, unknown value references, exitInitializationMode twice, reset then go on,
garbled FMU states ...). :func:`generate` draws one from a :class:`Chooser` — hypothesis'
``data.draw`` in ``tests/test_fuzz.py``, a seeded :class:`random.Random` in
``scripts/fuzz_fmus.py`` — so both use one grammar.

The same grammar and the same checks cover both FMU back ends: the pythonfmu FMUs and the
self-contained C FMUs of the native target (``backend="native"`` in :func:`prepare`,
``--backend native`` for the worker; :data:`BACKENDS`). Where the two differ by design the
oracle says so (:class:`_Player`): a native FMU returns real statuses (fmi2Error for a refused
call, Discard or Error for a refused doStep), declares ``mode`` and ``discretisation`` as
Enumerations (set and read as Integers) and serializes its state as bytes, not JSON (a
corrupted state is then a byte-level one: a double, an int or a few bytes overwritten, the
blob truncated or extended).

FMI 3.0 (``backend="native3"``: the native FMUs built with ``fmi_version=3``): the same grammar and
oracle through :class:`_Fmi3Face`, which gives fmpy's ``FMU3Slave`` the FMI 2.0 names the player
calls (getReal → fmi3GetFloat64, an Integer → fmi3Get/SetInt32 or, for an Enumeration,
fmi3Get/SetInt64, getFMUstate → fmi3GetFMUState ...). What FMI 3.0 changes, the oracle follows:
``setupExperiment`` is no call (its times go with fmi3EnterInitializationMode, which refuses bad
ones), the instance may return early (it is created with ``earlyReturnAllowed``: the time goes
on from ``lastSuccessfulTime``, which must lie inside the step), ``cancelStep`` becomes the
unsupported fmi3EnterEventMode, the last-successful-time inquiry a read of ``time``.

The *worker* (``python tests/fuzz_harness.py worker --fmu-dir DIR --unzip-dir DIR``) reads
one JSON job a line from stdin, plays it through fmpy (:class:`ptac_cosim.fmus.fmi.FmuInstance`,
whose log callback keeps each instance's messages) and writes one JSON report a line. It
checks, call by call, the properties of the fuzzing issue and lists every breach in the
report's ``violations``:

* the status is one FMI allows for the call here: OK (or Warning) for every call but
  ``doStep`` (pythonfmu has no other path: a refused get/set/lifecycle call returns OK and
  logs an Error; a native FMU may return Error), OK, Warning or Discard for ``doStep``
  (native: also Error), Error for the unsupported ``cancelStep``; never Fatal (after a Fatal
  the worker exits with status 3: the interpreter may be corrupted). fmpy hands back no
  Warning, so the worker records each fmi2 call's status on the way (FMU2Slave._call);
* ``doStep`` is refused (Discard; native: Discard or Error) when it must be: outside the step
  mode (before initialisation, after terminate or reset), for a non-finite t or h or h < 0,
  with a non-finite input;
* every Discard (and, native, every Error status) logs an Error, every native Warning status
  logs a Warning or an Error, and every logged Error names the
  variable (or the call) and the rule it broke (:func:`classify`; a message of no known shape
  is a violation); a native call that logs an Error yet returns OK is counted by rule
  (``ok_with_error`` in the report), not a violation;
* a call refused in the wrong state changes nothing (every output and the parameter read
  the same before and after); ``reset`` restores the start values of the model description;
* after every call, ``getReal`` of every output is finite.

The client :class:`Worker` runs a worker subprocess, so that a crash (a segfault, an
interpreter corrupted by a Fatal) ends the worker and not the caller: its exit status and
the last sequence sent are reported instead of a report.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import queue
import random
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import time
import traceback
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

__all__ = [
    "MODELS",
    "BACKENDS",
    "SCENARIO_T",
    "Var",
    "ModelInfo",
    "Chooser",
    "RandomChooser",
    "generate",
    "classify",
    "prepare",
    "Worker",
]

T_ = TypeVar("T_")

#: The fuzzed FMUs.
MODELS = ("WingRockController", "BenchmarkController", "WingRock", "Benchmark")
#: The FMU back ends (``ptac_cosim.fmus.build.BACKENDS``; ``native3``: the native FMI 3.0 FMUs).
BACKENDS = ("pythonfmu", "native", "native3")
#: The table's type of each FMI 3.0 type (an Enumeration is an Integer to the grammar).
FMI3_KINDS = {"Float64": "Real", "Int32": "Integer", "Enumeration": "Integer", "Boolean": "Boolean", "String": "String"}
#: The Enumeration parameters of the native FMUs (Strings in the pythonfmu ones) and their item counts.
ENUM_ITEMS = {"mode": 4, "discretisation": 2}
#: The prescribed time T of the loop each FMU belongs to (the plants have no T of their own).
SCENARIO_T = {"WingRockController": 0.5, "WingRock": 0.5, "BenchmarkController": 2.0, "Benchmark": 2.0}
STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
NAN, INF = float("nan"), float("inf")
#: Values that break things: huge, tiny, subnormal, signed zero, NaN, ±Inf, ±max.
SPECIAL = (0.0, -0.0, 1e300, -1e300, 1e-300, -1e-300, 5e-324, NAN, INF, -INF, 1.7976931348623157e308, -1.0, 1.0)
STEP_SIZES = (1e-15, 1e-12, 1e-9, 1e-6, 1e-4, 1e-3, 0.01, 0.05, 0.1, 0.5, 1.0, 10.0)
BAD_STEPS = (0.0, -1e-3, -1.0, NAN, INF, -INF)
MODES = ("prescribed", "exponential", "super-exponential", "asymptotic")
STRINGS = ("", "fastest", "PRESCRIBED", "%s%s%n", "θ̂ ∞", "x" * 300)
INTS = (0, 1, -1, 2, 10, 10000, 10001, -(2**31), 2**31 - 1)
#: Value references no variable has (2**32 - 1 arrives in Python as -1).
UNKNOWN_VRS = (9999, 2**31 - 1, 2**32 - 1)


# ---------------------------------------------------------------------------- model metadata
@dataclass(frozen=True)
class Var:
    """One model variable, as the model description declares it."""

    name: str
    vr: int
    type: str
    causality: str
    start: Any


@dataclass(frozen=True)
class ModelInfo:
    """What the grammar and the oracle need to know of one FMU."""

    model: str
    variables: tuple[Var, ...]
    T: float
    backend: str = "pythonfmu"
    enums: frozenset = frozenset()  # FMI 3.0: the value references of the Enumerations

    @classmethod
    def read(cls, fmu: str | Path, backend: str = "pythonfmu") -> ModelInfo:
        """Read an FMU's model description (an Enumeration is an Integer: its setter and getter)."""
        from fmpy import read_model_description

        md = read_model_description(str(fmu))
        model = md.coSimulation.modelIdentifier
        variables = []
        for v in md.modelVariables:
            if v.causality == "independent":
                continue  # FMI 3.0's time: read by the lastTime call
            kind = "Integer" if v.type == "Enumeration" else FMI3_KINDS.get(v.type, v.type)
            variables.append(Var(v.name, int(v.valueReference), kind, v.causality, _start(kind, v.start)))
        enums = frozenset(int(v.valueReference) for v in md.modelVariables if v.type == "Enumeration")
        return cls(model, tuple(variables), SCENARIO_T.get(model, 1.0), backend, enums)

    @property
    def native(self) -> bool:
        return self.backend in ("native", "native3")

    @property
    def fmi3(self) -> bool:
        return self.backend == "native3"

    def of(self, causality: str) -> list[Var]:
        """The variables of one causality (parameter, input, output)."""
        return [v for v in self.variables if v.causality == causality]

    def var(self, name: str) -> Var:
        """A variable by name."""
        return next(v for v in self.variables if v.name == name)

    @property
    def is_controller(self) -> bool:
        return self.model.endswith("Controller")


def _start(kind: str, start: str | None) -> Any:
    if start is None:
        return None
    if kind == "Real":
        return float(start)
    if kind == "Integer":
        return int(start)
    if kind == "Boolean":
        return start in ("true", "1", True)
    return str(start)


# ---------------------------------------------------------------------------- the grammar
class Chooser(Protocol):
    """Where the grammar's random decisions come from."""

    def choice(self, options: Sequence[T_]) -> T_:
        """One of ``options``."""
        ...

    def integer(self, lo: int, hi: int) -> int:
        """An integer in [lo, hi]."""
        ...

    def uniform(self, lo: float, hi: float) -> float:
        """A float in [lo, hi]."""
        ...

    def chance(self, p: float) -> bool:
        """True with probability about p."""
        ...


class RandomChooser:
    """A :class:`Chooser` over :class:`random.Random` (seeded: reproducible)."""

    def __init__(self, rng: random.Random) -> None:
        self.rng = rng

    def choice(self, options: Sequence[T_]) -> T_:
        return options[self.rng.randrange(len(options))]

    def integer(self, lo: int, hi: int) -> int:
        return self.rng.randint(lo, hi)

    def uniform(self, lo: float, hi: float) -> float:
        return self.rng.uniform(lo, hi)

    def chance(self, p: float) -> bool:
        return self.rng.random() < p


def _real(c: Chooser, typical: float | None, p_special: float) -> float:
    """A special value (probability p_special), else a plausible one around ``typical``."""
    if c.chance(p_special):
        return c.choice(SPECIAL)
    base = typical if typical not in (None, 0.0) else 1.0
    how = c.integer(0, 3)
    if how == 0:
        return float(base)
    if how == 1:
        return float(base) * c.choice((0.5, 2.0, -1.0, 10.0, 1e-3))
    if how == 2:
        return c.choice((-1.0, 1.0)) * 10.0 ** c.uniform(-6.0, 6.0)
    return c.uniform(-1.0, 1.0) * abs(float(base))


def _value(c: Chooser, var: Var, p_special: float) -> Any:
    if var.type == "Real":
        return _real(c, var.start, p_special)
    if var.type == "Integer":
        if var.name in ENUM_ITEMS and not c.chance(p_special):  # a native Enumeration: one of its items
            return c.integer(0, ENUM_ITEMS[var.name] - 1)
        return var.start if var.start is not None and not c.chance(p_special) else c.choice(INTS)
    if var.type == "Boolean":
        return c.chance(0.5)
    if var.name == "mode" and not c.chance(p_special):
        return c.choice(MODES)
    return c.choice((*STRINGS, *MODES))


def _set_param(c: Chooser, info: ModelInfo, p_special: float) -> list:
    var = c.choice(info.of("parameter"))
    if c.chance(0.1):  # through the setter of another type
        kind = c.choice([k for k in ("Real", "Integer", "Boolean", "String") if k != var.type])
        fake = Var(var.name, var.vr, kind, var.causality, None)
        return ["set", kind, var.vr, _value(c, fake, p_special)]
    return ["set", var.type, var.vr, _value(c, var, p_special)]


def _large(c: Chooser) -> float:
    """A large state value: ±10^3 .. ±10^8 (issue 21's large-state sequences)."""
    return c.choice((-1.0, 1.0)) * 10.0 ** c.uniform(3.0, 8.0)


def _set_input(c: Chooser, info: ModelInfo, p_special: float, large: bool = False) -> list:
    var = c.choice(info.of("input"))
    typical = 0.2 if info.is_controller else 1.0
    if large and c.chance(0.7):  # a large state, jumping from one value to the next
        return ["set", "Real", var.vr, _large(c)]
    return ["set", "Real", var.vr, _real(c, typical, p_special)]


#: The steps of a large-state sequence: long ones (the law's own hint would be far shorter), onto and across T.
LARGE_STEPS = (0.05, 0.1, 0.5, 1.0, 10.0, 1e3)


def _step(c: Chooser, info: ModelInfo, large: bool = False) -> list:
    t = None  # the master's current time
    if c.chance(0.05):
        t = c.choice((NAN, INF, -1.0, 1e300, info.T, 2 * info.T))
    if large and c.chance(0.5):
        return ["step", t, c.choice((*LARGE_STEPS, info.T * 0.25, "cross"))]
    how = c.integer(0, 19)
    if how < 12:
        h: Any = c.choice(STEP_SIZES)
    elif how < 15:
        h = 10.0 ** c.uniform(-15.0, 1.0)
    elif how < 17:
        h = c.choice(("land", "cross", "near"))  # onto T, across T, to T(1 - 1e-12)
    elif how < 19:
        h = info.T * c.choice((0.01, 0.1, 0.25))
    else:
        h = c.choice(BAD_STEPS)
    return ["step", t, h]


def _get(c: Chooser, info: ModelInfo) -> list:
    kind = c.choice(("Real", "Real", "Integer", "Boolean", "String"))
    pool = [v.vr for v in info.variables if v.type == kind] or [info.variables[0].vr]
    vrs = [c.choice(pool) for _ in range(c.integer(1, 3))]
    if c.chance(0.2):
        vrs.append(c.choice((*UNKNOWN_VRS, *(v.vr for v in info.variables))))
    return ["get", kind, vrs]


def _init(c: Chooser, info: ModelInfo, p_special: float) -> list[list]:
    """setupExperiment, start values, enter/exit initialization mode (with the odd slip)."""
    ops: list[list] = []
    if c.chance(0.9):
        start = 0.0 if c.chance(0.8) else c.choice((NAN, INF, -1.0, 0.1, 1e300))
        stop = None if c.chance(0.6) else c.choice((1.0, 10.0, -1.0, NAN, INF))
        tol = None if c.chance(0.8) else c.choice((1e-6, 0.0, -1.0, NAN))
        ops.append(["setup", start, stop, tol])
    for _ in range(c.integer(0, 3) if c.chance(0.5) else 0):
        ops.append(_set_param(c, info, p_special))
    if c.chance(0.1):
        ops.append(_step(c, info))  # doStep before initialisation
    if c.chance(0.1):
        ops.append(["exit"])  # exit without enter
    ops.append(["enter"])
    if c.chance(0.2):
        ops.append(_set_param(c, info, p_special))  # allowed in initialization mode
    if c.chance(0.05):
        ops.append(["enter"])  # enter twice
    ops.append(["exit"])
    return ops


def generate(c: Chooser, info: ModelInfo, *, max_ops: int = 30, large: bool | None = None) -> list[list]:
    """One call sequence for one FMU (a JSON-serialisable list of calls).

    Parameters
    ----------
    c : Chooser
        The source of random decisions.
    info : ModelInfo
        The FMU the sequence is for.
    max_ops : int
        Upper bound on the number of calls after initialisation.
    large : bool, optional
        A large-state sequence (issue 21): after initialisation every input is set to ±10^3 ..
        ±10^8, inputs then jump between such values (beside the hostile ones: NaN, ±Inf), and
        half the steps are long (up to 1e3, across T). None: one sequence in four.
    """
    p_special = c.choice((0.0, 0.1, 0.5))  # how hostile this sequence's values are
    if large is None:
        large = c.chance(0.25)
    ops = _init(c, info, p_special)
    if large:
        ops += [["set", "Real", var.vr, _large(c)] for var in info.of("input")]
    for _ in range(c.integer(1, max_ops)):
        r = c.integer(0, 99)
        if r < 34:
            ops.append(_step(c, info, large))
        elif r < 56:
            ops.append(_set_input(c, info, p_special, large))
        elif r < 64:
            ops.append(_get(c, info))
        elif r < 70:
            ops.append(_set_param(c, info, p_special))  # after initialisation: refused
        elif r < 73:
            ops.append(["set", "Real", c.choice(UNKNOWN_VRS), c.choice(SPECIAL)])
        elif r < 75:
            ops.append(["set", "Real", c.choice(info.of("output")).vr, 1.0])  # not settable
        elif r < 77:
            ops.append(["exit"])  # exitInitializationMode twice
        elif r < 78:
            ops.append(["enter"])
        elif r < 79:
            ops.append(["setup", c.choice((0.0, 0.3, NAN)), None, None])
        elif r < 84:
            ops.append(["save"])
        elif r < 88:
            ops.append(["restore", c.integer(0, 3)])
        elif r < 90:
            ops.append(["serialize", c.integer(0, 3)])
        elif r < 92:
            ops.append(["corrupt", c.integer(0, 3), c.integer(0, 2**31 - 1)])
        elif r < 94:
            ops.append(["reset"])
            if c.chance(0.7):
                ops.extend(_init(c, info, p_special))
        elif r < 96:
            ops.append(["terminate"])
        elif r < 97:
            ops.append(["cancel"])
        elif r < 98:
            ops.append(["lastTime"])
        else:
            ops.append(["garbled", c.choice(("empty", "text", "list", "nan-x", "truncated"))])
    return ops


# ---------------------------------------------------------------------------- the refusal classifier
_NUM = re.compile(r"[-+]?(?:\d+\.?\d*(?:e[-+]?\d+)?|nan|inf)\b", re.IGNORECASE)
_PARAM_ERR = r"(?P<var>[A-Za-z_][\w\[\].]*) = (?P<val>.+?): (?P<rule>.+)"
_VAR = r"(?P<var>[\w\[\]]+)"
#: (kind of rule, pattern); the first match wins. ``var`` names the variable (or the call).
_PATTERNS = [
    (kind, re.compile(pattern))
    for kind, pattern in [
        ("lifecycle", r"^(?P<var>doStep) before initialization (?P<rule>\(call exitInitializationMode first\))$"),
        ("lifecycle", r"^(?P<var>\w+): (?P<rule>not allowed (?:in|after|before) .+)$"),
        ("lifecycle", r"^\w+\(" + _VAR + r"\): (?P<rule>not allowed (?:in|after|before) .+)$"),
        ("step size", r"^(?P<var>doStep)\(t = .+?, h = .+?\): (?P<rule>t and h must be finite, h >= 0)$"),
        ("invalid parameter", r"^(?:doStep refused: )?invalid parameter: " + _PARAM_ERR + "$"),
        (
            "non-finite input",
            r"^(?:doStep refused|get(?:Real|Float64)\(\w+\)): (?P<var>\w+) = .+?: (?P<rule>input must be finite).*$",
        ),
        (
            "non-finite result",
            r"^doStep refused: the (?P<var>state|estimates|step) (?P<rule>became non-finite) over .+$",
        ),
        (  # the step-aware law's named refusals (SampleOutput.refusal): read as u (reads 0), then the doStep
            "no finite control",
            r"^(?:doStep refused|get(?:Real|Float64)\(\w+\)): at t = [^:]+: "
            r"(?P<var>stage \d+|the estimators|the chain prediction|u = rho_hat \* ubar)"
            r"(?:: | )(?P<rule>.+ over the elapsed step|\w+ = \S+? \(the virtual control alpha\d+ is not finite\)"
            r"|\w+ = \S+?(?=,)|the gain K = \S+ is not finite|gives u = \S+|= \S+ is not finite)"
            r".*$",
        ),
        ("non-finite output", r"^get(?:Real|Float64)\(" + _VAR + r"\) = .+?: (?P<rule>non-finite value refused).*$"),
        ("integration", r"^doStep refused: (?P<var>plant) (?P<rule>integration failed.+|needs .+)$"),
        ("step domain", r"^doStep refused: " + _PARAM_ERR + "$"),
        (
            "fixed parameter",
            r"^"
            + _VAR
            + r": (?P<rule>parameter \(variability fixed\) cannot be set after initialization) \(ignored\)$",
        ),
        ("not settable", r"^set\w+: " + _VAR + r" (?P<rule>is not settable) \(causality \w+\) \(ignored\)$"),
        (
            "unknown valueReference",
            r"^(?:get|set)\w+: valueReference (?P<var>-?\d+): (?P<rule>no variable)(?: \(ignored\))?$",
        ),
        (
            "wrong type",
            r"^(?:get|set)\w+: valueReference -?\d+: variable '(?P<var>[^']+)' (?P<rule>is not an? \w+)"
            r"(?: \(ignored\))?$",
        ),
        ("wrong type", r"^(?:get|set)\w+\(" + _VAR + r"\): (?P<rule>value .+ is not an? \w+).*$"),
        (  # native: an Enumeration (a String in pythonfmu, whose refusal of an unknown item is the law's)
            "wrong type",
            r"^set\w+\(" + _VAR + r" = .+?\): (?P<rule>not an item of its Enumeration) .*$",
        ),
        (
            "bad FMU state",
            r"^(?P<var>setFMUstate|deSerializeFMUstate|setFMUState|deserializeFMUState): "
            r"(?P<rule>not a state of this FMU|.+\(state unchanged\)).*$",
        ),
        (
            "experiment",
            r"^(?P<var>setupExperiment|enterInitializationMode): \w+ = .+?: (?P<rule>must be .+) \(ignored\)$",
        ),
        ("unsupported", r"^(?P<rule>FMI function not supported): (?P<var>\w+)$"),
        ("unsupported", r"^(?P<var>\w+): (?P<rule>not supported)\b.*$"),  # native: why, after the rule
        ("status inquiry", r"^(?P<rule>Invalid status inquire) for (?P<var>\w+).*$"),
    ]
]


def classify(message: str) -> tuple[str, str, str] | None:
    """(kind of rule, variable or call, rule) of a refusal message, None if it names neither.

    Parameters
    ----------
    message : str
        A message the FMU logged with status Discard, Error or Fatal.
    """
    for kind, pattern in _PATTERNS:
        m = pattern.match(message)
        if m:
            var, rule = m.group("var"), m.group("rule")
            if var and rule:
                return kind, var, _NUM.sub("#", rule)
    return None


# ---------------------------------------------------------------------------- the worker
def _finite(v: Any) -> bool:
    return isinstance(v, float) and math.isfinite(v)


def _same(a: list, b: list) -> bool:
    """Bitwise equality of two value lists (NaN equals NaN)."""
    return len(a) == len(b) and all(repr(x) == repr(y) for x, y in zip(a, b, strict=True))


class _Player:
    """Plays one sequence on a fresh instance and checks every call (see the module docstring)."""

    def __init__(self, fmu: Path, unzip_dir: Path, info: ModelInfo, name: str) -> None:
        from ptac_cosim.fmus.fmi import FmuInstance

        self.info = info
        self.outputs = info.of("output")
        self.out_vrs = [v.vr for v in self.outputs]
        self.inputs = info.of("input")
        self.by_vr = {v.vr: v for v in info.variables}
        self.inst = FmuInstance(fmu, name, unzip_dir=unzip_dir)
        slave = self.inst.slave
        # fmpy raises on Discard, Error and Fatal but hands back nothing of a Warning: the
        # statuses of the fmi2 (fmi3) calls are recorded on the way (the worst one of a call counts)
        self._seen: list[int] = []
        slave._call = self._spy(slave, slave._call)
        self.fmi3 = info.fmi3
        self.slave = _Fmi3Face(slave, info) if self.fmi3 else slave
        # instantiated | init | stepping | terminated | unknown (native: after a corrupted state
        # was accepted, until the next reset; the checks that need the lifecycle then pause)
        self.lifecycle = "instantiated"
        self.native = info.native
        self.ok_with_error: dict[str, int] = {}  # native calls that logged an Error yet returned OK, by rule
        self.time = 0.0  # the master's current communication point
        self.start = 0.0
        # (FMU state, what restoring it does): pythonfmu keeps a terminated instance terminated and
        # takes the state's 'initialized' flag (a bool); a native FMU restores the lifecycle saved
        # in the state (a lifecycle name); None: unknown (a corrupted state)
        self.states: list[tuple[Any, bool | str | None]] = []
        self.calls = 0
        self.early_returns = 0  # FMI 3.0: doSteps that ended early
        self.statuses = dict.fromkeys(STATUS[:5], 0)
        self.refusals: list[dict] = []
        self.violations: list[str] = []
        self.fatal = False

    def _spy(self, slave, call):
        from ctypes import c_int

        functions = slave._functions

        def spied(fname: str, *args):
            res = call(fname, *args)
            if functions[fname].restype == c_int:
                self._seen.append(int(res))
            return res

        return spied

    # -------------------------------------------------------------- one FMI call
    def call(self, label: str, fn, allowed: tuple[int, ...] = (OK,)) -> tuple[int, Any, list]:
        """Run one FMI call: (status, return value, log records of the call); checks status and logs."""
        from fmpy.fmi1 import FMICallException

        if OK in allowed:  # FMI allows a Warning wherever OK; a native refusal may come back as Error
            allowed = (*allowed, WARNING, ERROR) if self.native else (*allowed, WARNING)
        before = len(self.inst.log)
        value = None
        self._seen.clear()
        try:
            value = fn()
            status = max(self._seen, default=OK)
        except FMICallException as exc:
            status = int(exc.status)
        self.calls += 1
        self.statuses[STATUS[min(status, FATAL)]] += 1
        logs = self.inst.log[before:]
        if status not in allowed:
            self.violations.append(f"{label}: status {STATUS[status]} (allowed: {[STATUS[s] for s in allowed]})")
        if status >= FATAL or any(r.status >= FATAL for r in logs):
            self.fatal = True
            self.violations.append(f"{label}: Fatal ({[r.message for r in logs]})")
        refusals = [r for r in logs if r.status >= DISCARD]
        if status == DISCARD and not refusals:
            self.violations.append(f"{label}: Discard without a logged message")
        if self.native and status == ERROR and not refusals:
            self.violations.append(f"{label}: Error without a logged message")
        if self.native and status == WARNING and not any(r.status >= WARNING for r in logs):
            self.violations.append(f"{label}: Warning without a logged message")
        ok_with_error = self.native and status == OK
        for r in refusals:
            what = classify(r.message)
            kind = "Discard" if status == DISCARD else "Error"
            if what is None:
                self.violations.append(f"{label}: refusal names no variable and rule: {r.message!r}")
                what = ("unclassified", "?", r.message)
            if ok_with_error and r.status >= ERROR:
                key = f"{what[0]}: {what[2]}"
                self.ok_with_error[key] = self.ok_with_error.get(key, 0) + 1
            self.refusals.append({"kind": kind, "call": label, "rule": what[0], "var": what[1], "detail": what[2]})
        return status, value, logs

    def outputs_now(self, label: str) -> list[float]:
        """getReal of every output, each of which must be finite."""
        _, values, _ = self.call(f"getReal(outputs) after {label}", lambda: self.slave.getReal(self.out_vrs))
        values = list(values or [])
        for var, v in zip(self.outputs, values, strict=False):
            if not _finite(v):
                self.violations.append(f"non-finite output {var.name} = {v!r} after {label}")
        return values

    def read(self, var: Var) -> list:
        """The value of one variable, through the getter of its type (Strings decoded)."""
        getter = {"Real": self.slave.getReal, "Integer": self.slave.getInteger, "Boolean": self.slave.getBoolean}
        fn = getter.get(var.type, self.slave.getString)
        _, value, _ = self.call(f"get{var.type}({var.name})", lambda: fn([var.vr]))
        return [v.decode("utf-8", "replace") if isinstance(v, bytes) else v for v in value or []]

    def expect_error(self, label: str, logs: list, *parts: str) -> None:
        """A violation unless one of ``logs`` is an Error whose text contains every part."""
        if not any(r.status == ERROR and all(p in r.message for p in parts) for r in logs):
            self.violations.append(f"{label}: expected a logged Error with {parts}, got {[r.message for r in logs]}")

    # -------------------------------------------------------------- the calls of the grammar
    def play(self, ops: list[list]) -> None:
        """Each call of the sequence, then every output read; stops after a Fatal."""
        self.check_fresh("instantiate")
        for i, op in enumerate(ops):
            label = f"#{i} {op[0]}"
            getattr(self, "op_" + op[0])(label, *op[1:])
            if self.fatal:
                return
            self.outputs_now(label)
            if self.fatal:
                return

    def check_fresh(self, label: str) -> None:
        """A fresh (or reset) instance reads the start values of its model description."""
        for var in self.info.of("parameter") + self.inputs:
            got = self.read(var)
            want = var.start if var.type != "Real" else float(var.start)
            if got != [want]:
                self.violations.append(f"{label}: {var.name} reads {got}, its start value is {want!r}")

    def op_setup(self, label: str, start: float, stop: float | None, tol: float | None) -> None:
        if self.fmi3:  # no call: the times go with enterInitializationMode (op_enter checks them)
            self.call(label, lambda: self.slave.setupExperiment(tolerance=tol, startTime=start, stopTime=stop))
            return
        outs = self.outputs_now(label + " (before)")
        status, _, logs = self.call(
            label, lambda: self.slave.setupExperiment(tolerance=tol, startTime=start, stopTime=stop)
        )
        bad = (
            not math.isfinite(start)
            or (stop is not None and not stop >= start)
            or (tol is not None and not (math.isfinite(tol) and tol > 0))
        )
        if self.lifecycle == "unknown":
            if status <= WARNING and not any(r.status >= ERROR for r in logs):
                self.time = self.start = start
        elif self.lifecycle != "instantiated":
            self.expect_error(label, logs, "setupExperiment", "not allowed")
            if not _same(outs, self.outputs_now(label)):
                self.violations.append(f"{label}: a refused setupExperiment changed the outputs")
        elif bad:
            self.expect_error(label, logs, "setupExperiment", "must be")
        else:
            self.time = self.start = start

    def op_enter(self, label: str) -> None:
        status, _, logs = self.call(label, self.slave.enterInitializationMode)
        if self.fmi3 and self.lifecycle == "instantiated":
            start, stop, tol = self.slave.experiment
            bad = (
                not math.isfinite(start)
                or (stop is not None and not stop >= start)
                or (tol is not None and not (math.isfinite(tol) and tol > 0))
            )
            if bad:
                self.expect_error(label, logs, "enterInitializationMode", "must be")
            else:
                self.lifecycle, self.time, self.start = "init", start, start
        elif self.fmi3 and self.lifecycle == "unknown":
            if status <= WARNING and not any(r.status >= ERROR for r in logs):
                self.time = self.start = self.slave.experiment[0]
        elif self.lifecycle == "instantiated":
            self.lifecycle = "init"
        elif self.lifecycle != "unknown":
            self.expect_error(label, logs, "enterInitializationMode", "not allowed")

    def op_exit(self, label: str) -> None:
        outs = self.outputs_now(label + " (before)")
        _, _, logs = self.call(label, self.slave.exitInitializationMode)
        if self.lifecycle == "init":
            self.lifecycle = "stepping"
            self.time = self.start
        elif self.lifecycle != "unknown":
            self.expect_error(label, logs, "exitInitializationMode", "not allowed")
            if not _same(outs, self.outputs_now(label)):
                self.violations.append(f"{label}: a refused exitInitializationMode changed the outputs")

    def op_set(self, label: str, kind: str, vr: int, value: Any) -> None:
        var = self.by_vr.get(vr)
        label = f"{label} set{kind}({var.name if var else vr} = {value!r})"
        setter = {"Real": self.slave.setReal, "Integer": self.slave.setInteger, "Boolean": self.slave.setBoolean}
        fn = setter.get(kind, self.slave.setString)
        before = self.read(var) if var is not None else None
        _, _, logs = self.call(label, lambda: fn([vr], [value]))
        if var is None:  # pythonfmu prints a value reference as a signed int, a native FMU as the unsigned one
            shown = vr if self.native else (vr - 2**32 if vr >= 2**31 else vr)
            self.expect_error(label, logs, f"valueReference {shown}: no variable")
            return
        after = self.read(var)
        refused = False
        if var.type != kind:  # FMI 3.0 names its own type: "is not a Float64", "is not an Int32" ...
            self.expect_error(label, logs, f"variable {var.name!r} is not a" + ("" if self.fmi3 else f" {kind}"))
            refused = True
        elif self.lifecycle == "terminated":
            self.expect_error(label, logs, var.name, "not allowed after terminate")
            refused = True
        elif var.causality == "output" and self.lifecycle != "unknown":
            self.expect_error(label, logs, var.name, "is not settable")
            refused = True
        elif var.causality == "parameter" and self.lifecycle == "stepping":
            self.expect_error(label, logs, var.name, "cannot be set after initialization")
            refused = True
        if refused and not _same(before, after):
            self.violations.append(f"{label}: refused, yet {var.name} changed from {before} to {after}")

    def op_get(self, label: str, kind: str, vrs: list[int]) -> None:
        getter = {"Real": self.slave.getReal, "Integer": self.slave.getInteger, "Boolean": self.slave.getBoolean}
        fn = getter.get(kind, self.slave.getString)
        status, values, logs = self.call(f"{label} get{kind}({vrs})", lambda: fn(vrs))
        values = list(values or [])
        if status >= ERROR:  # native: refused; fmpy hands back no values
            if any(v not in self.by_vr or self.by_vr[v].type != kind for v in vrs):
                self.expect_error(label, logs, "valueReference")
            return
        if len(values) != len(vrs):
            self.violations.append(f"{label}: {len(values)} values for {len(vrs)} value references")
        for vr, v in zip(vrs, values, strict=False):
            var = self.by_vr.get(vr)
            if var is None or var.type != kind:
                self.expect_error(label, logs, "valueReference")
            elif var.causality == "output" and kind == "Real" and not _finite(v):
                self.violations.append(f"{label}: non-finite output {var.name} = {v!r}")

    def op_step(self, label: str, t: float | None, h: Any) -> None:
        t = self.time if t is None else t
        if isinstance(h, str):
            rest = self.info.T - t
            h = {"land": rest, "cross": 1.5 * rest + 1e-3, "near": rest - 1e-12 * self.info.T}[h]
            h = h if h > 0 else 1e-9
        label = f"{label} doStep(t = {t!r}, h = {h!r})"
        _, inputs, _ = self.call(f"{label} getReal(inputs)", lambda: self.slave.getReal([v.vr for v in self.inputs]))
        inputs = list(inputs or [])
        status, _, _ = self.call(label, lambda: self.slave.doStep(t, h), allowed=(OK, DISCARD))
        must_refuse = (
            self.lifecycle not in ("stepping", "unknown")
            or not (math.isfinite(t) and math.isfinite(h) and h >= 0)
            or not all(math.isfinite(v) for v in inputs)
        )
        refused = (DISCARD, ERROR) if self.native else (DISCARD,)
        if must_refuse and status not in refused:
            self.violations.append(f"{label}: not refused in {self.lifecycle} state with inputs {inputs}")
        end = t + h
        if self.fmi3 and status <= WARNING and self.slave.early is not None:  # an early return
            end = self.slave.early
            self.early_returns += 1
            if not t < end < t + h:
                self.violations.append(f"{label}: returned early at {end!r}, outside ({t!r}, {t + h!r})")
        if status <= WARNING and t == self.time:
            self.time = end

    def op_terminate(self, label: str) -> None:
        _, _, logs = self.call(label, self.slave.terminate)
        if self.lifecycle == "stepping":
            self.lifecycle = "terminated"
        elif self.lifecycle != "unknown":
            self.expect_error(label, logs, "terminate", "not allowed")

    def op_reset(self, label: str) -> None:
        self.call(label, self.slave.reset)
        self.lifecycle, self.time, self.start = "instantiated", 0.0, 0.0
        self.check_fresh(label)

    def op_save(self, label: str) -> None:
        _, state, _ = self.call(label, self.slave.getFMUstate)
        if state is not None:
            if self.lifecycle == "unknown":
                tag: bool | str | None = None
            elif self.native:
                tag = self.lifecycle
            else:
                tag = self.lifecycle in ("stepping", "terminated")
            self.states.append((state, tag))

    def _restore(self, label: str, state: Any, initialized: bool | str | None) -> None:
        status, _, logs = self.call(label, lambda: self.slave.setFMUstate(state))
        if status >= ERROR or any(r.status >= ERROR for r in logs):
            return  # refused: the state is unchanged
        if isinstance(initialized, str):  # native: the lifecycle the state was saved in
            self.lifecycle = initialized
        elif initialized is None or self.lifecycle == "unknown":
            self.lifecycle = "unknown"  # a state of unknown lifecycle was accepted
        elif self.lifecycle != "terminated":
            init_mode = self.lifecycle == "init"
            self.lifecycle = "stepping" if initialized else ("init" if init_mode else "instantiated")

    def op_restore(self, label: str, k: int) -> None:
        if self.states:
            state, initialized = self.states[k % len(self.states)]
            self._restore(label, state, initialized)

    def op_serialize(self, label: str, k: int) -> None:
        if not self.states:
            return
        state, initialized = self.states[k % len(self.states)]
        _, blob, _ = self.call(label + " serialize", lambda: self.slave.serializeFMUstate(state))
        if blob is None:
            return
        _, copy, _ = self.call(label + " deSerialize", lambda: self.slave.deSerializeFMUstate(blob))
        if copy is not None:
            self._restore(label + " setFMUstate", copy, initialized)
            self.slave.freeFMUstate(copy)

    def op_corrupt(self, label: str, k: int, seed: int) -> None:
        """A serialized state with one value replaced (NaN, Infinity, a string, a list, null ...)."""
        if not self.states:
            return
        state, _ = self.states[k % len(self.states)]
        _, blob, _ = self.call(label + " serialize", lambda: self.slave.serializeFMUstate(state))
        if blob is None:
            return
        if self.native:  # a byte blob: a byte-level corruption, of unknown lifecycle if accepted
            self._inject(label, _corrupt_bytes(bytes(blob), random.Random(seed)), None)
            return
        doc = json.loads(bytes(blob).decode("utf-8"))
        rng = random.Random(seed)
        paths = list(_leaves(doc))
        path = paths[rng.randrange(len(paths))]
        new = rng.choice([NAN, INF, -INF, 1e308, -0.0, 0, 7, "junk", "%s%n", None, [], [1.0], {}, True, 2**70])
        if path == ("refused",) and isinstance(new, str):
            new = None  # any text is a valid reason: the FMU would rightly refuse with it
        _put(doc, path, new)
        initialized = bool(doc.get("initialized")) if isinstance(doc, dict) else False
        self._inject(label, json.dumps(doc).encode("utf-8"), initialized)

    def op_garbled(self, label: str, what: str) -> None:
        blob = {
            "empty": b"",
            "text": b"not a state",
            "list": b"[1, 2, 3]",
            "nan-x": b'{"x": [NaN, Infinity], "initialized": true}',
            "truncated": b'{"x": [0.1, ',
        }[what]
        self._inject(label, blob, None if self.native else True)

    def _inject(self, label: str, blob: bytes, initialized: bool | None) -> None:
        _, copy, _ = self.call(label + " deSerialize", lambda: self.slave.deSerializeFMUstate(blob))
        if copy is not None:
            self._restore(label + " setFMUstate", copy, initialized)
            self.slave.freeFMUstate(copy)

    def op_cancel(self, label: str) -> None:
        self.call(label, self.slave.cancelStep, allowed=(ERROR,))

    def op_lastTime(self, label: str) -> None:
        self.call(label, lambda: self.slave.getRealStatus(2))  # fmi2LastSuccessfulTime

    def free(self) -> None:
        for state, _ in self.states:
            try:
                self.slave.freeFMUstate(state)
            except Exception:  # noqa: BLE001 - the instance is going anyway
                pass
        self.inst.free()


class _Fmi3Face:
    """fmpy's ``FMU3Slave`` under the FMI 2.0 names :class:`_Player` calls (see the module docstring).

    ``experiment`` holds the times of the last ``setupExperiment`` (given to
    fmi3EnterInitializationMode); ``early`` the ``lastSuccessfulTime`` of the last doStep if it
    returned early, else None."""

    def __init__(self, fmu, info: ModelInfo) -> None:
        self.fmu = fmu
        self.enums = info.enums
        self.time_vr = max(v.vr for v in info.variables) + 1  # model_description3.time_vr
        self.experiment: tuple = (0.0, None, None)
        self.early: float | None = None

    def getReal(self, vrs):
        return self.fmu.getFloat64(list(vrs))

    def setReal(self, vrs, values):
        self.fmu.setFloat64(list(vrs), list(values))

    def _each(self, vrs, call):
        """An Integer call split by value reference (fmi3*Int64 for an Enumeration, fmi3*Int32
        otherwise), every part made in order; the worst refusal raised after them."""
        from fmpy.fmi1 import FMICallException

        out, worst = [], None
        for k, vr in enumerate(vrs):
            try:
                out += call(k, vr, vr in self.enums) or []
            except FMICallException as exc:
                worst = exc if worst is None or exc.status > worst.status else worst
                out.append(0)
        if worst is not None:
            raise worst
        return out

    def getInteger(self, vrs):
        return self._each(vrs, lambda k, vr, enum: (self.fmu.getInt64 if enum else self.fmu.getInt32)([vr]))

    def setInteger(self, vrs, values):
        self._each(vrs, lambda k, vr, enum: (self.fmu.setInt64 if enum else self.fmu.setInt32)([vr], [values[k]]))

    def getBoolean(self, vrs):
        return self.fmu.getBoolean(list(vrs))

    def setBoolean(self, vrs, values):
        self.fmu.setBoolean(list(vrs), list(values))

    def getString(self, vrs):
        return self.fmu.getString(list(vrs))

    def setString(self, vrs, values):
        self.fmu.setString(list(vrs), list(values))

    def setupExperiment(self, tolerance=None, startTime=0.0, stopTime=None):
        self.experiment = (startTime, stopTime, tolerance)

    def enterInitializationMode(self):
        start, stop, tol = self.experiment
        self.fmu.enterInitializationMode(tolerance=tol, startTime=start, stopTime=stop)

    def exitInitializationMode(self):
        self.fmu.exitInitializationMode()

    def doStep(self, t, h):
        self.early = None
        _, _, early, last = self.fmu.doStep(t, h)
        self.early = float(last) if early else None

    def terminate(self):
        self.fmu.terminate()

    def reset(self):
        self.experiment = (0.0, None, None)
        self.fmu.reset()

    def getFMUstate(self):
        return self.fmu.getFMUState()

    def setFMUstate(self, state):
        self.fmu.setFMUState(state)

    def freeFMUstate(self, state):
        self.fmu.freeFMUState(state)

    def serializeFMUstate(self, state):
        return self.fmu.serializeFMUState(state)

    def deSerializeFMUstate(self, blob):
        return self.fmu.deserializeFMUState(blob)

    def cancelStep(self):  # FMI 3.0 has none: an unsupported call of its own
        self.fmu.enterEventMode()

    def getRealStatus(self, kind):  # fmi2LastSuccessfulTime: FMI 3.0 reads the independent variable
        return self.fmu.getFloat64([self.time_vr])


def _corrupt_bytes(blob: bytes, rng: random.Random) -> bytes:
    """A serialized native state with one corruption: an aligned double or int overwritten with
    an odd value, a few bytes flipped, the blob truncated or extended, or all of it random;
    half of them with the checksum rewritten for the new content (:func:`_reseal`)."""
    data = bytearray(blob)
    how = rng.randrange(6)
    if how == 0 and len(data) >= 8:
        at = 8 * rng.randrange(len(data) // 8)
        data[at : at + 8] = struct.pack("<d", rng.choice(SPECIAL))
    elif how == 1 and len(data) >= 4:
        at = 4 * rng.randrange(len(data) // 4)
        data[at : at + 4] = struct.pack("<i", rng.choice(INTS))
    elif how == 2 and data:
        for _ in range(rng.randint(1, 8)):
            data[rng.randrange(len(data))] ^= rng.randint(1, 255)
    elif how == 3 and data:
        del data[rng.randrange(len(data)) :]
    elif how == 4:
        data += bytes(rng.randrange(256) for _ in range(rng.randint(1, 64)))
    else:
        data = bytearray(rng.randrange(256) for _ in range(len(data)))
    if rng.random() < 0.5:  # half of them sealed again, so they get past the checksum to the state checks
        _reseal(data)
    return bytes(data)


#: The native FMU state's header (ptac_cosim/fmus/native/c/ptac_fmi2.c, ptac_fmi3.c): magic, four uint32,
#: the GUID (64 bytes), the FNV-1a checksum (uint64) of the bytes after the header, padded to 96 bytes.
STATE_MAGIC, STATE_CHECKSUM_AT, STATE_HEADER = b"PTACFMU\0", 88, 96
STATE_MAGIC3 = b"PTACFM3\0"


def _reseal(data: bytearray) -> None:
    """Write the checksum of a native FMU state blob for its (corrupted) content, in place
    (a blob of another layout is left as it is)."""
    if len(data) < STATE_HEADER or bytes(data[:8]) not in (STATE_MAGIC, STATE_MAGIC3):
        return
    h = 14695981039346656037
    for b in data[STATE_HEADER:]:
        h = ((h ^ b) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    data[STATE_CHECKSUM_AT : STATE_CHECKSUM_AT + 8] = struct.pack("<Q", h)


def _leaves(doc: Any, path: tuple = ()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(doc, list) and doc:
        for i, v in enumerate(doc):
            yield from _leaves(v, (*path, i))
    else:
        yield path


def _put(doc: Any, path: tuple, value: Any) -> None:
    for key in path[:-1]:
        doc = doc[key]
    if path:
        doc[path[-1]] = value


def play(job: dict, fmu_dir: Path, unzip_dir: Path, infos: dict[str, ModelInfo], backend: str = "pythonfmu") -> dict:
    """Play one job ``{"id", "model", "ops"}``; the report (see :class:`Worker`)."""
    model = job["model"]
    info = infos.get(model) or infos.setdefault(model, ModelInfo.read(fmu_dir / f"{model}.fmu", backend))
    start = time.perf_counter()
    player = None
    report: dict = {"id": job.get("id"), "model": model, "ops": len(job["ops"])}
    try:
        player = _Player(fmu_dir / f"{model}.fmu", unzip_dir / model, info, f"{model}-{job.get('id')}")
        player.play(job["ops"])
    except Exception:  # noqa: BLE001 - a harness failure is reported, not a crash
        report["harness_error"] = traceback.format_exc()
    finally:
        if player is not None and not player.fatal:
            try:
                player.free()
            except Exception:  # noqa: BLE001
                report["harness_error"] = traceback.format_exc()
    if player is not None:
        report.update(
            calls=player.calls,
            statuses=player.statuses,
            refusals=player.refusals,
            violations=player.violations,
            fatal=player.fatal,
            ok_with_error=player.ok_with_error,
            early_returns=player.early_returns,
        )
    report["seconds"] = time.perf_counter() - start
    return report


def worker_main(argv: list[str] | None = None) -> int:
    """The worker: JSON jobs on stdin, one JSON report a line on stdout; 3 after a Fatal."""
    parser = argparse.ArgumentParser(prog="fuzz_harness.py worker")
    parser.add_argument("--fmu-dir", type=Path, required=True)
    parser.add_argument("--unzip-dir", type=Path, required=True)
    parser.add_argument("--backend", choices=BACKENDS, default="pythonfmu")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", RuntimeWarning)  # numpy overflow chatter of hostile values
    infos: dict[str, ModelInfo] = {}
    out = sys.stdout
    sys.stdout = sys.stderr  # nothing but reports on the report channel
    for line in sys.stdin:
        if not line.strip():
            continue
        report = play(json.loads(line), args.fmu_dir, args.unzip_dir, infos, args.backend)
        out.write(json.dumps(report) + "\n")
        out.flush()
        if report.get("fatal"):
            return 3
    return 0


# ---------------------------------------------------------------------------- the client side
def prepare(
    root: Path, models: Sequence[str] = MODELS, backend: str = "pythonfmu"
) -> tuple[Path, Path, dict[str, ModelInfo]]:
    """Build the FMUs of ``backend`` into ``root/fmus`` (native: ``root/native/fmus``) and
    extract each into the ``unzipped`` folder beside it.

    Returns
    -------
    fmu_dir, unzip_dir, infos
    """
    from fmpy import extract

    from ptac_cosim.fmus.build import build_all

    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r}: not one of {BACKENDS}")
    base = root if backend == "pythonfmu" else root / backend
    fmu_dir, unzip_dir = base / "fmus", base / "unzipped"
    if backend == "pythonfmu":
        build_all(fmu_dir, only=list(models), progress=None)
    elif backend == "native3":
        build_all(fmu_dir, only=list(models), progress=None, backend="native", fmi_version=3)
    else:
        build_all(fmu_dir, only=list(models), progress=None, backend=backend)
    infos = {}
    for model in models:
        shutil.rmtree(unzip_dir / model, ignore_errors=True)  # a stale copy would fuzz an old build
        extract(str(fmu_dir / f"{model}.fmu"), unzipdir=str(unzip_dir / model))
        infos[model] = ModelInfo.read(fmu_dir / f"{model}.fmu", backend)
    return fmu_dir, unzip_dir, infos


@dataclass
class Worker:
    """A worker subprocess: :meth:`run` a job, get its report (or a crash record).

    Parameters
    ----------
    fmu_dir, unzip_dir : Path
        From :func:`prepare`.
    timeout : float
        Seconds one sequence may take; past it the worker is killed and the sequence
        reported as a hang.
    backend : str
        The back end the FMUs of ``fmu_dir`` were built with (:data:`BACKENDS`).
    env : dict, optional
        Extra environment variables of the worker process (e.g. ``LD_PRELOAD`` of a
        sanitizer runtime, for FMUs built with one).
    stderr_limit : int
        How many characters of the end of the worker's stderr a crash record keeps (a
        sanitizer's report starts well before the end of its stack trace).
    """

    fmu_dir: Path
    unzip_dir: Path
    timeout: float = 120.0
    backend: str = "pythonfmu"
    env: dict | None = None
    stderr_limit: int = 3000
    proc: subprocess.Popen | None = field(default=None, init=False)
    crashes: list[dict] = field(default_factory=list, init=False)
    _lines: queue.Queue | None = field(default=None, init=False)
    _stderr: Any = field(default=None, init=False)

    def start(self) -> None:
        """Start the subprocess (done by :meth:`run` when needed)."""
        self._stderr = tempfile.TemporaryFile(mode="w+", encoding="utf-8")
        env = {**os.environ, "PYTHONFAULTHANDLER": "1", **(self.env or {})}
        argv = [sys.executable, __file__, "worker", "--fmu-dir", str(self.fmu_dir), "--unzip-dir", str(self.unzip_dir)]
        self.proc = subprocess.Popen(
            [*argv, "--backend", self.backend],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            text=True,
            encoding="utf-8",
            env=env,
        )
        lines: queue.Queue = queue.Queue()
        self._lines = lines

        def pump(stream, sink) -> None:
            for line in stream:
                sink.put(line)
            sink.put(None)

        threading.Thread(target=pump, args=(self.proc.stdout, lines), daemon=True).start()

    def stderr_tail(self) -> str:
        """The end of what the worker wrote on stderr (a crash's traceback, a fault handler dump)."""
        if self._stderr is None:
            return ""
        self._stderr.flush()
        self._stderr.seek(0)
        return self._stderr.read()[-self.stderr_limit :]

    def run(self, job: dict) -> dict:
        """Play one job; its report, or ``{"crash": {...}}`` if the worker died or hung on it."""
        if self.proc is None or self.proc.poll() is not None:
            self.start()
        assert self.proc is not None and self._lines is not None
        try:
            self.proc.stdin.write(json.dumps(job) + "\n")
            self.proc.stdin.flush()
            line = self._lines.get(timeout=self.timeout)
            kind = "exit"
        except queue.Empty:
            line, kind = None, "hang"
        except (BrokenPipeError, OSError):
            line, kind = None, "exit"
        if line is not None:
            report = json.loads(line)
            if report.get("fatal"):
                self._reap("fatal", job)
            return report
        return {"id": job.get("id"), "model": job.get("model"), "crash": self._reap(kind, job)}

    def _reap(self, kind: str, job: dict) -> dict:
        assert self.proc is not None
        if kind == "hang":
            self.proc.kill()
        try:
            rc = self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        crash = {"kind": kind, "returncode": rc, "job": job, "stderr": self.stderr_tail()}
        self.crashes.append(crash)
        self.proc = None
        return crash

    def close(self) -> int:
        """End the worker (EOF on its stdin); its exit status (0 if it was never started)."""
        if self.proc is None:
            return 0
        self.proc.stdin.close()
        try:
            rc = self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self.proc = None
        return rc

    def __enter__(self) -> Worker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _exit_now(code: int) -> None:
    """Flush and end the process without running the C-level exit handlers.

    pythonfmu 0.7's library destructor (``onLibraryUnload`` → ``finalizePythonInterpreter``)
    assigns to its global ``shared_ptr<PyState>`` after the C++ static destructors have
    already destroyed it: a use-after-free at process exit (valgrind: "Invalid read ... in
    finalizePythonInterpreter ... inside a block free'd"), which, depending on the heap
    layout, aborts the process afterwards ("corrupted double-linked list" in libgfortran's
    close_units). It happens in any process that loaded a pythonfmu FMU and has nothing to
    do with the calls fuzzed here, so the worker skips those handlers: its exit status is
    then about the sequences it played.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "worker":
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
        _exit_now(worker_main(sys.argv[2:]))
    raise SystemExit("usage: fuzz_harness.py worker --fmu-dir DIR --unzip-dir DIR")

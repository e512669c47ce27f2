"""Emit a C law unit (``ptac_law.h`` + ``ptac_law.c``) from a synthesised law graph.

The unit follows the contract of ``ptac_cosim/fmus/native/c/ptac_law_api.h``: the header defines
``PTAC_N``, ``PTAC_Q``, ``PTAC_FORM``, ``PTAC_MU_ORDER``, ``PTAC_SPEC_HASH`` and
``PTAC_HAS_EVALUATE`` and ``PTAC_HAS_STAGED`` and declares ``ptac_law_regressors`` (every form),
for the strict-feedback and hua forms ``ptac_law_evaluate`` (``evaluate_point`` of the Python
module: z, ubar, gain, theta_hat_dot, delta_hat_dot, Psi, wnwn) and, for the strict-feedback
form, ``ptac_law_evaluate_staged`` (``evaluate_point_staged``: one input more, ``stage_c``, and
one output more, ``wsum``). The bodies are the same assignments
as the Python module's (:func:`~ptac_cosim.synthesis.assembly.assemble`), printed by
:mod:`.cprinter`.

A body longer than ``max_function`` assignments is split into consecutive parts, each a
``static`` function of the same arguments plus a workspace ``s`` (on the caller's stack) that
carries the values one part hands to a later one; workspace slots are reused once a value is
dead, so ``s`` holds the largest number of values live across a part boundary, not all of
them (n = 7 benchmark: 88,811 assignments in 45 parts, a 2,814-double workspace, 22 KiB of
stack). Splitting keeps the compile time about linear in the law's size (n = 6: 5.5 s at -O2
split, 28 s as one function); the arithmetic is unchanged.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import sympy

from .assembly import LawAssembly, Section, assemble, flatten
from .codegen import SynthesisStats
from .cprinter import SIGN_DEFINITION, c_assignment, c_atom, uses_sign
from .spec import SYNTHESIS_VERSION, ControllerSpec

__all__ = ["DEFAULT_MAX_FUNCTION", "HEADER_NAME", "SOURCE_NAME", "SPEC_HASH_MARK", "emit_c"]

HEADER_NAME = "ptac_law.h"
"""File name the header must have (the source includes it by this name)."""
SOURCE_NAME = "ptac_law.c"
"""Conventional file name of the source."""
DEFAULT_MAX_FUNCTION = 2000
"""Assignments per C function before a body is split into parts (see the module docstring)."""

SPEC_HASH_MARK = " * spec hash "
"""Both files carry the line ``SPEC_HASH_MARK + spec.spec_hash()`` in their opening comment
(the cache reads it to tell a current unit from a stale one)."""

_FORM_CODES = {
    "strict-feedback": "PTAC_FORM_STRICT_FEEDBACK",
    "normal": "PTAC_FORM_NORMAL",
    "hua": "PTAC_FORM_HUA",
    "linear": "PTAC_FORM_LINEAR",
}
_REGRESSORS_PARAMS = "const double x[PTAC_N], double phi[PTAC_N][PTAC_Q]"
_EVALUATE_INPUTS = (
    "const double x[PTAC_N], const double theta_hat[PTAC_Q], double delta_hat,\n"
    "    const double mu[PTAC_MU_ORDER + 1], const double eps[PTAC_MU_ORDER + 1],\n"
    "    const double k[PTAC_N], const double Gamma[PTAC_Q][PTAC_Q], double gamma_delta"
)
_EVALUATE_PARAMS = (
    _EVALUATE_INPUTS + ",\n"
    "    double z[PTAC_N], double *ubar, double *gain, double theta_hat_dot[PTAC_Q],\n"
    "    double *delta_hat_dot, double *Psi, double *wnwn"
)
_EVALUATE_INPUT_NAMES = ("x", "theta_hat", "delta_hat", "mu", "eps", "k", "Gamma", "gamma_delta")
_STAGED_INPUTS = _EVALUATE_INPUTS + ", double stage_c"
_STAGED_PARAMS = (
    _STAGED_INPUTS + ",\n"
    "    double z[PTAC_N], double *ubar, double *gain, double theta_hat_dot[PTAC_Q],\n"
    "    double *delta_hat_dot, double *Psi, double *wnwn, double *wsum"
)
_STAGED_INPUT_NAMES = (*_EVALUATE_INPUT_NAMES, "stage_c")


def _comment(text: str) -> str:
    return text.replace("*/", "* /")


@dataclass(frozen=True)
class _Function:
    """How one body binds its leaves: (symbol, C source of its value) in binding order, and
    the input parameter names every leaf group comes from."""

    bindings: list[tuple[sympy.Symbol, str]]
    leaf_param: dict[sympy.Symbol, str]
    params: str
    inputs: tuple[str, ...]


def _regressor_binding(parts: LawAssembly) -> _Function:
    x = parts.regressor_law.leaves["x"]
    return _Function(
        bindings=[(s, f"x[{i}]") for i, s in enumerate(x)],
        leaf_param={s: "x" for s in x},
        params=_REGRESSORS_PARAMS,
        inputs=("x",),
    )


def _evaluate_binding(parts: LawAssembly, *, staged: bool = False) -> _Function:
    law = parts.staged if staged else parts.law
    assert law is not None
    leaves = law.leaves
    bindings: list[tuple[sympy.Symbol, str]] = []
    param: dict[sympy.Symbol, str] = {}

    def vector(name: str, symbols: Sequence[sympy.Symbol]) -> None:
        for i, s in enumerate(symbols):
            bindings.append((s, f"{name}[{i}]"))
            param[s] = name

    vector("x", leaves["x"])
    vector("theta_hat", leaves["theta_hat"])
    vector("mu", leaves["mu"][: parts.mu_order + 1])
    vector("eps", leaves["eps"][: parts.mu_order + 1])
    vector("k", leaves["k"])
    for a, row in enumerate(leaves["Gamma"]):
        for b, s in enumerate(row):
            bindings.append((s, f"Gamma[{a}][{b}]"))
            param[s] = "Gamma"
    for name in ("delta_hat", "gamma_delta", *(("stage_c",) if staged else ())):
        s = leaves[name]
        bindings.append((s, name))
        param[s] = name
    if staged:
        return _Function(bindings=bindings, leaf_param=param, params=_STAGED_INPUTS, inputs=_STAGED_INPUT_NAMES)
    return _Function(bindings=bindings, leaf_param=param, params=_EVALUATE_INPUTS, inputs=_EVALUATE_INPUT_NAMES)


def _bind(function: _Function, used: set[sympy.Symbol], indent: str = "    ") -> list[str]:
    """``const double x1 = x[0];`` for the used leaves (a leaf named as its parameter is read
    directly)."""
    return [
        f"{indent}const double {s.name} = {value};" for s, value in function.bindings if s in used and s.name != value
    ]


def _voids(function: _Function, used: set[sympy.Symbol], names: Sequence[str]) -> list[str]:
    """``(void)name;`` for the input parameters no used leaf comes from (no unused warnings)."""
    read = {function.leaf_param[s] for s in used if s in function.leaf_param}
    return [f"    (void){name};" for name in names if name not in read]


def _output_lines(targets: Sequence[tuple[str, sympy.Expr]], value: dict[sympy.Symbol, str]) -> list[str]:
    """``target = atom;`` where a node atom's source is ``value[atom]`` (its local name or its
    workspace slot) and a leaf or number prints as itself."""
    return [f"    {target} = {value.get(atom, c_atom(atom))};" for target, atom in targets]


def _leaves_of(assignments: Sequence[tuple[sympy.Symbol, sympy.Expr]], nodes: set[sympy.Symbol]) -> set[sympy.Symbol]:
    return {s for _, e in assignments for s in e.free_symbols if s not in nodes}


def _single(
    name: str, function: _Function, sec: Section, targets: Sequence[tuple[str, sympy.Expr]], params: str
) -> list[str]:
    """One C function: bind the leaves, evaluate the assignments, write the outputs."""
    used = sec.used
    return [
        f"void {name}({params})",
        "{",
        *_voids(function, used, function.inputs),
        *_bind(function, used),
        *(f"    {c_assignment(s, e)}" for s, e in sec.assignments),
        *_output_lines(targets, {}),
        "}",
    ]


def _split(
    name: str,
    function: _Function,
    sec: Section,
    targets: Sequence[tuple[str, sympy.Expr]],
    params: str,
    max_function: int,
) -> list[str]:
    """The body in parts of at most ``max_function`` assignments, linked by a workspace."""
    assignments = sec.assignments
    chunks = [assignments[i : i + max_function] for i in range(0, len(assignments), max_function)]
    last = len(chunks)  # the calling function, which writes the outputs
    defined: dict[sympy.Symbol, int] = {}
    for c, chunk in enumerate(chunks):
        for s, _ in chunk:
            defined[s] = c
    last_use: dict[sympy.Symbol, int] = {}
    for c, chunk in enumerate(chunks):
        for _, e in chunk:
            for s in e.free_symbols:
                if s in defined and defined[s] < c:
                    last_use[s] = c
    for _, atom in targets:
        if atom in defined:
            last_use[atom] = last
    # interval colouring: a value holds its slot from the end of its part to the start of its
    # last reader; a slot freed at a part's start can take a value stored at that part's end
    slot: dict[sympy.Symbol, int] = {}
    free: list[int] = []
    live: list[tuple[int, int]] = []  # (last use, slot)
    size = 0
    for c, chunk in enumerate(chunks):
        still = []
        for end, k in live:
            if end <= c:
                free.append(k)
            else:
                still.append((end, k))
        live = still
        free.sort(reverse=True)
        for s, _ in chunk:
            if s in last_use:
                k = free.pop() if free else size
                size = max(size, k + 1)
                slot[s] = k
                live.append((last_use[s], k))
    lines: list[str] = []
    nodes = set(defined)
    for c, chunk in enumerate(chunks):
        loaded = sorted(
            {s for _, e in chunk for s in e.free_symbols if s in defined and defined[s] < c},
            key=lambda s: int(s.name[1:]),
        )
        leaves = _leaves_of(chunk, nodes)
        stores = [s for s, _ in chunk if slot.get(s) is not None and last_use[s] > c]
        lines += [
            f"static void {name}_part{c}({function.params}, double *s)",
            "{",
            *_voids(function, leaves, function.inputs),
            *_bind(function, leaves),
            *(f"    const double {s.name} = s[{slot[s]}];" for s in loaded),
            *(f"    {c_assignment(s, e)}" for s, e in chunk),
            *(f"    s[{slot[s]}] = {s.name};" for s in stores),
            "}",
            "",
        ]
    direct = {atom for _, atom in targets if atom.is_Symbol and atom not in nodes}
    call_args = ", ".join(function.inputs)
    lines += [
        f"void {name}({params})",
        "{",
        f"    double s[{max(size, 1)}];",
        *_bind(function, direct),
        *(f"    {name}_part{c}({call_args}, s);" for c in range(len(chunks))),
        *_output_lines(targets, {atom: f"s[{slot[atom]}]" for _, atom in targets if atom in slot}),
        "}",
    ]
    return lines


def _function(
    name: str,
    function: _Function,
    sec: Section,
    targets: Sequence[tuple[str, sympy.Expr]],
    params: str,
    max_function: int,
) -> list[str]:
    if len(sec.assignments) <= max_function:
        return _single(name, function, sec, targets, params)
    return _split(name, function, sec, targets, params, max_function)


def _regressor_targets(parts: LawAssembly) -> list[tuple[str, sympy.Expr]]:
    phi = parts.regressor_law.outputs["phi"]
    return [(f"phi[{i}][{a}]", atom) for i, row in enumerate(phi) for a, atom in enumerate(row)]


def _evaluate_targets(parts: LawAssembly, *, staged: bool = False) -> list[tuple[str, sympy.Expr]]:
    law = parts.staged if staged else parts.law
    assert law is not None
    o = law.outputs
    targets = [(f"z[{i}]", atom) for i, atom in enumerate(flatten(o["z"]))]
    targets += [("*ubar", o["ubar"]), ("*gain", o["gain"])]
    targets += [(f"theta_hat_dot[{a}]", atom) for a, atom in enumerate(flatten(o["theta_hat_dot"]))]
    targets += [("*delta_hat_dot", o["delta_hat_dot"]), ("*Psi", o["Psi"]), ("*wnwn", o["wnwn"])]
    if staged:
        targets.append(("*wsum", o["wsum"]))
    return targets


_TITLES = {
    "strict-feedback": "Theorem 1 strict-feedback law",
    "hua": "Hua et al.'s reduction of the Theorem 1 law",
    "normal": "Theorem 2 normal-form regressors",
    "linear": "regressors of the linear baseline's design model",
}


def _preamble(spec: ControllerSpec, file: str) -> list[str]:
    phi = [f" *     phi_{i + 1} = ({', '.join(row)},)" for i, row in enumerate(spec.canonical_phi)]
    return [
        f"/* {file} - {_TITLES[spec.form]}; generated by ptac-cosim, do not edit.",
        " *",
        " * Ye & Song, robust adaptive prescribed-time control; docs/equations.md of ptac-cosim.",
        f" * Generated by ptac_cosim.synthesis (synthesis version {SYNTHESIS_VERSION}) from the spec",
        f"{SPEC_HASH_MARK}{spec.spec_hash()}",
        f" *     form = {spec.form!r}, n = {spec.n}, q = {spec.q}",
        *(_comment(line) for line in phi),
        " * Contract: ptac_cosim/fmus/native/c/ptac_law_api.h. IEEE arithmetic: where the Python",
        " * module's point functions raise, these return inf/nan and raise the FE flags.",
        " */",
    ]


def _header(spec: ControllerSpec, parts: LawAssembly) -> str:
    has = 1 if parts.has_evaluate else 0
    has_staged = 1 if parts.point_staged is not None else 0
    lines = [
        *_preamble(spec, HEADER_NAME),
        "#ifndef PTAC_LAW_H",
        "#define PTAC_LAW_H",
        "",
        '#include "ptac_law_api.h"',
        "",
        f"#define PTAC_N {spec.n}",
        f"#define PTAC_Q {spec.q}",
        f"#define PTAC_FORM {_FORM_CODES[spec.form]}",
        f"#define PTAC_MU_ORDER {parts.mu_order}",
        f'#define PTAC_SPEC_HASH "{spec.spec_hash()}"',
        f"#define PTAC_HAS_EVALUATE {has}",
        f"#define PTAC_HAS_STAGED {has_staged}",
        "",
        f"void ptac_law_regressors({_REGRESSORS_PARAMS});",
        "",
        "#if PTAC_HAS_EVALUATE",
        f"void ptac_law_evaluate({_EVALUATE_PARAMS});",
        "#endif",
        "#if PTAC_HAS_STAGED",
        f"void ptac_law_evaluate_staged({_STAGED_PARAMS});",
        "#endif",
        "",
        "#endif",
    ]
    return "\n".join(lines) + "\n"


def emit_c(spec: ControllerSpec, *, max_function: int = DEFAULT_MAX_FUNCTION) -> tuple[str, str, SynthesisStats]:
    """Synthesise the law of ``spec`` and emit it as a C law unit.

    Parameters
    ----------
    spec : ControllerSpec
        Any form. Every form gets ``ptac_law_regressors``; ``"strict-feedback"`` and ``"hua"``
        also ``ptac_law_evaluate`` (``PTAC_HAS_EVALUATE`` 1).
    max_function : int, optional
        Assignments per C function before a body is split into parts (default
        :data:`DEFAULT_MAX_FUNCTION`); the arithmetic does not depend on it.

    Returns
    -------
    header : str
        ``ptac_law.h`` (includes ``ptac_law_api.h``, so compile with ``-I`` on
        ``ptac_cosim/fmus/native/c``).
    source : str
        ``ptac_law.c`` (includes only ``<math.h>`` and ``ptac_law.h``); C99, warning-free
        under ``-std=c99 -Wall -Wextra -pedantic``. Compile without ``-ffast-math`` and
        without FP contraction (``-std=c99`` implies ``-ffp-contract=off`` in GCC) to keep
        Python's arithmetic. GCC folds ``pow(v, 2.0)`` into ``v*v``, the correctly rounded
        square, where glibc's ``pow`` (and so Python's ``v**2``) is now and then an ulp off;
        add ``-fno-builtin-pow`` for results bit for bit those of the Python module.
    stats : SynthesisStats
        Timing, assignments (``ptac_law_regressors`` and ``ptac_law_evaluate`` together),
        graph nodes, and size of ``source``.

    Notes
    -----
    The bodies are those of the Python module's ``regressors_point`` and ``evaluate_point``
    (see :func:`~ptac_cosim.synthesis.codegen.emit_module`), from the same graphs.
    """
    if max_function < 1:
        raise ValueError(f"max_function must be >= 1, got {max_function}")
    start = time.perf_counter()
    parts = assemble(spec)
    sections = [parts.regressors]
    functions = _function(
        "ptac_law_regressors",
        _regressor_binding(parts),
        parts.regressors,
        _regressor_targets(parts),
        _REGRESSORS_PARAMS,
        max_function,
    )
    if parts.point is not None:
        sections.append(parts.point)
        functions += [""] + _function(
            "ptac_law_evaluate",
            _evaluate_binding(parts),
            parts.point,
            _evaluate_targets(parts),
            _EVALUATE_PARAMS,
            max_function,
        )
    if parts.point_staged is not None:
        sections.append(parts.point_staged)
        functions += [""] + _function(
            "ptac_law_evaluate_staged",
            _evaluate_binding(parts, staged=True),
            parts.point_staged,
            _evaluate_targets(parts, staged=True),
            _STAGED_PARAMS,
            max_function,
        )
    sign = any(uses_sign(e) for sec in sections for _, e in sec.assignments)
    lines = [
        *_preamble(spec, SOURCE_NAME),
        "#include <math.h>",
        "",
        f'#include "{HEADER_NAME}"',
        "",
        *([SIGN_DEFINITION] if sign else []),
        *functions,
    ]
    source = "\n".join(lines) + "\n"
    header = _header(spec, parts)
    stats = SynthesisStats(
        seconds=time.perf_counter() - start,
        assignments=sum(len(sec.assignments) for sec in sections),
        graph_nodes=parts.graph_nodes,
        source_bytes=len(source.encode("utf-8")),
        source_lines=source.count("\n"),
    )
    return header, source, stats

"""Generate a plant's code from its equations: one graph, printed to numpy and to C.

Each right-hand side of a :class:`~ptac_cosim.synthesis.plant_spec.PlantEquations` is parsed by
the safe parser (:func:`~ptac_cosim.synthesis.expressions.parse_expression`, the names being the
states, the input, the parameters and ``t``). Every ``sign(g)`` and ``abs(g)`` is then *frozen*:
its argument g becomes switching argument k and the call becomes the sign leaf ``s_k``
(``abs(g)`` = ``s_k*g``), innermost first, so a switching argument may itself hold frozen signs.
The frozen right-hand sides and the switching arguments are interned into one SSA graph
(:class:`~ptac_cosim.synthesis.graph.Graph`) and printed by the law's printers
(:mod:`.printer`, :mod:`.cprinter`), so the numpy module and the C unit evaluate the same
operations in the same order.

The generated numpy module (``ptac_plantmod_<hash[:16]>``) defines ``N``, ``NP``, ``NS``,
``STATES``, ``INPUT``, ``OUTPUTS``, ``PARAMETERS``, ``SWITCHES`` (each argument as text),
``SWITCHES_USE_U`` (whether one reads the input), ``SPEC_HASH`` and

* ``rhs(t, x, u, p, s)`` — ẋ with the signs ``s`` frozen (numpy, trailing axes broadcast) and
  ``rhs_point`` (Python floats);
* ``switches(t, x, u, p, s)`` / ``switches_point`` — the switching arguments g_k;
* ``signs(t, x, u, p)`` / ``signs_point`` — the signs sgn g_k in force at a point (inner first).

The C unit (``ptac_eqplant_model.h`` and ``ptac_eqplant_model.c``) defines the same three
point functions (``ptac_eq_rhs``, ``ptac_eq_switches``, ``ptac_eq_signs``).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy

from .cprinter import SIGN_DEFINITION, SIGN_FUNCTION, c_assignment, c_atom
from .expressions import parse_expression
from .graph import Graph
from .plant_spec import PlantEquations
from .printer import atom_source, print_assignment

__all__ = ["PlantGraph", "plant_graph", "emit_plant_module", "emit_plant_c", "C_HEADER", "C_SOURCE", "HASH_MARK"]

C_HEADER = "ptac_eqplant_model.h"
C_SOURCE = "ptac_eqplant_model.c"
HASH_MARK = " * plant spec hash: "


@dataclass(frozen=True)
class PlantGraph:
    """The graph of a plant: its leaves, frozen right-hand sides and switching arguments.

    Attributes
    ----------
    eq : PlantEquations
    graph : Graph
    x, p, s : list of sympy.Symbol
        The leaves of the states, the parameters and the frozen signs.
    t, u : sympy.Symbol
    rhs : list of sympy.Expr
        The atoms of ẋ_i (signs frozen).
    switches : list of sympy.Expr
        The atoms of the switching arguments g_k (inner signs frozen), inner first.
    switch_text : list of str
        Each g_k written with the user's names (for messages).
    """

    eq: PlantEquations
    graph: Graph
    x: list
    p: list
    s: list
    t: sympy.Symbol
    u: sympy.Symbol
    rhs: list
    switches: list
    switch_text: list


def plant_graph(eq: PlantEquations) -> PlantGraph:
    """Parse, freeze the switches (module docstring) and intern a plant's equations."""
    graph = Graph()
    t, u = graph.parameter("t"), graph.parameter("u")
    x = [graph.parameter(f"x_{i}") for i in range(eq.n)]
    p = [graph.parameter(f"p_{j}") for j in range(len(eq.parameters))]
    symbols = {name: x[i] for i, name in enumerate(eq.states)}
    symbols.update({eq.input: u, "t": t})
    symbols.update({name: p[j] for j, name in enumerate(eq.parameter_names)})
    user = {v: sympy.Symbol(k, real=True) for k, v in symbols.items()}
    exprs = [parse_expression(text, eq.n, symbols) for text in eq.equations]
    signs: list[sympy.Symbol] = []
    args: list[sympy.Expr] = []

    def leaf(g: sympy.Expr) -> sympy.Symbol:
        for k, a in enumerate(args):
            if a == g:
                return signs[k]
        args.append(g)
        signs.append(graph.parameter(f"s_{len(signs)}"))
        return signs[-1]

    def freeze(expr: sympy.Expr) -> sympy.Expr:
        while True:
            found = [f for f in expr.atoms(sympy.sign, sympy.Abs) if not f.args[0].has(sympy.sign, sympy.Abs)]
            if not found:
                return expr
            subs = {}
            for f in sorted(found, key=sympy.default_sort_key):
                s = leaf(f.args[0])
                subs[f] = s if f.func is sympy.sign else s * f.args[0]
            expr = expr.xreplace(subs)

    frozen = [freeze(e) for e in exprs]
    rhs = [graph.intern(e) for e in frozen]
    switches = [graph.intern(g) for g in args]
    names = {**user, **{s: sympy.Symbol(f"sign[{k}]") for k, s in enumerate(signs)}}
    text = [str(g.xreplace(names)) for g in args]
    return PlantGraph(eq, graph, x, p, signs, t, u, rhs, switches, text)


def _switches_use_u(pg: PlantGraph) -> bool:
    """Whether any switching argument reads the input u (else its events need no control law)."""
    assignments = pg.graph.assignments(pg.switches)
    return pg.u in pg.graph.leaves_used(assignments, pg.switches)


def _bind(pg: PlantGraph, used: set, lib: str) -> list[str]:
    lines = [f"    {s.name} = x[{i}]" for i, s in enumerate(pg.x) if s in used]
    lines += [f"    {s.name} = p[{j}]" for j, s in enumerate(pg.p) if s in used]
    return lines


def _bind_signs(pg: PlantGraph, used: set) -> list[str]:
    return [f"    {s.name} = s[{k}]" for k, s in enumerate(pg.s) if s in used]


def _py_function(pg: PlantGraph, name: str, outputs: list, lib: str, doc: str, signs: bool = True) -> list[str]:
    assignments = pg.graph.assignments(outputs)
    used = pg.graph.leaves_used(assignments, outputs)
    head = f"def {name}(t, x, u, p, s):"
    body = [*_bind(pg, used, lib), *(_bind_signs(pg, used) if signs else [])]
    body += [f"    {print_assignment(sym, e, lib)}" for sym, e in assignments]
    values = [atom_source(a) if a.is_Symbol else repr(float(a)) for a in outputs]
    if lib == "math":
        ret = f"    return [{', '.join(values)}]"
    else:
        ret = f"    return _stack([{', '.join(values)}], t, x, u)"
    return [head, f'    """{doc}"""', *body, ret]


def _py_signs(pg: PlantGraph, lib: str) -> list[str]:
    name = "signs_point" if lib == "math" else "signs"
    sign = "_sign" if lib == "math" else "np.sign"
    lines = [f"def {name}(t, x, u, p):", '    """The signs sgn g_k in force at a point, inner arguments first."""']
    done: set = set()
    bound: set = set()
    for k, g in enumerate(pg.switches):
        assignments = [a for a in pg.graph.assignments([g]) if a[0] not in done]
        used = pg.graph.leaves_used(assignments, [g]) - bound
        lines += _bind(pg, used, lib)
        bound |= used
        lines += [f"    {print_assignment(sym, e, lib)}" for sym, e in assignments]
        done |= {a[0] for a in assignments}
        value = atom_source(g) if g.is_Symbol else repr(float(g))
        lines.append(f"    {pg.s[k].name} = {sign}({value})")
        bound.add(pg.s[k])
    values = ", ".join(s.name for s in pg.s)
    lines.append(f"    return [{values}]" if lib == "math" else f"    return _stack([{values}], t, x, u)")
    return lines


_HELPERS = """

def _sign(v):
    return float(v > 0) - float(v < 0)


def _stack(values, t, x, u):
    shape = np.broadcast_shapes(np.shape(t), np.shape(x)[1:], np.shape(u))
    if not values:
        return np.zeros((0,) + shape)
    return np.stack([np.broadcast_to(np.asarray(v, dtype=float), shape) for v in values])
"""


def emit_plant_module(eq: PlantEquations) -> str:
    """The numpy module of a plant (see the module docstring)."""
    pg = plant_graph(eq)
    doc = f'''"""Plant {eq.name!r} from its equations; generated by ptac-cosim, do not edit.

Needs only numpy (and math). States {list(eq.states)}, input {eq.input!r}, parameters
{list(eq.parameter_names)}; the right-hand sides as given:

{chr(10).join(f"    {s}' = {e}" for s, e in zip(eq.states, eq.equations, strict=True))}

Switching arguments (sign and abs frozen as s_k = sgn g_k, abs(g_k) = s_k g_k):

{chr(10).join(f"    g_{k} = {g}" for k, g in enumerate(pg.switch_text)) or "    (none)"}
"""'''
    header = [
        doc,
        "",
        "import math",
        "",
        "import numpy as np",
        "",
        f"N = {eq.n}",
        f"NP = {len(eq.parameters)}",
        f"NS = {len(pg.s)}",
        f"STATES = {eq.states!r}",
        f"INPUT = {eq.input!r}",
        f"OUTPUTS = {eq.outputs!r}",
        f"PARAMETERS = {eq.parameter_names!r}",
        f"SWITCHES = {tuple(pg.switch_text)!r}",
        f"SWITCHES_USE_U = {_switches_use_u(pg)!r}",
        f"SPEC_HASH = {eq.spec_hash()!r}",
    ]
    functions = [
        *_py_function(pg, "rhs", pg.rhs, "np", "x' with the signs s frozen (numpy; trailing axes broadcast)."),
        "",
        "",
        *_py_function(pg, "rhs_point", pg.rhs, "math", "x' with the signs s frozen, in Python floats."),
        "",
        "",
        *_py_function(pg, "switches", pg.switches, "np", "The switching arguments g_k (numpy)."),
        "",
        "",
        *_py_function(pg, "switches_point", pg.switches, "math", "The switching arguments g_k, Python floats."),
        "",
        "",
        *_py_signs(pg, "np"),
        "",
        "",
        *_py_signs(pg, "math"),
    ]
    return "\n".join([*header, _HELPERS, "", *functions]) + "\n"


# ---------------------------------------------------------------------------------------------- C
def _c_bind(pg: PlantGraph, used: set, signs: bool) -> list[str]:
    lines = [f"    const double {s.name} = x[{i}];" for i, s in enumerate(pg.x) if s in used]
    lines += [f"    const double {s.name} = p[{j}];" for j, s in enumerate(pg.p) if s in used]
    if signs:
        lines += [f"    const double {s.name} = s[{k}];" for k, s in enumerate(pg.s) if s in used]
    return lines


def _c_voids(pg: PlantGraph, used: set, names: list[str]) -> list[str]:
    leaf = {"t": pg.t, "u": pg.u}
    out = [f"    (void){n};" for n in names if n in leaf and leaf[n] not in used]
    if "x" in names and not any(s in used for s in pg.x):
        out.append("    (void)x;")
    if "p" in names and not any(s in used for s in pg.p):
        out.append("    (void)p;")
    if "s" in names and not any(s in used for s in pg.s):
        out.append("    (void)s;")
    return out


def _c_function(pg: PlantGraph, name: str, outputs: list, out: str, doc: str) -> list[str]:
    assignments = pg.graph.assignments(outputs)
    used = pg.graph.leaves_used(assignments, outputs)
    sig = f"void {name}(double t, const double *x, double u, const double *p, const double *s, double *{out})"
    lines = [f"/* {doc} */", sig, "{"]
    lines += _c_voids(pg, used, ["t", "u", "x", "p", "s"])
    lines += _c_bind(pg, used, True)
    lines += [f"    {c_assignment(sym, e)}" for sym, e in assignments]
    lines += [f"    {out}[{i}] = {c_atom(a)};" for i, a in enumerate(outputs)]
    if not outputs:
        lines.append(f"    (void){out};")
    lines.append("}")
    return lines


def _c_signs(pg: PlantGraph) -> list[str]:
    lines = [
        "/* The signs sgn g_k in force at a point, inner arguments first. */",
        "void ptac_eq_signs(double t, const double *x, double u, const double *p, double *s)",
        "{",
    ]
    every = pg.graph.assignments(pg.switches)
    used_all = pg.graph.leaves_used(every, pg.switches)
    lines += _c_voids(pg, used_all, ["t", "u", "x", "p"])
    if not pg.switches:
        lines.append("    (void)s;")
    done: set = set()
    bound: set = set()
    for k, g in enumerate(pg.switches):
        assignments = [a for a in pg.graph.assignments([g]) if a[0] not in done]
        used = pg.graph.leaves_used(assignments, [g]) - bound - set(pg.s)
        lines += _c_bind(pg, used, False)
        bound |= used
        lines += [f"    {c_assignment(sym, e)}" for sym, e in assignments]
        done |= {a[0] for a in assignments}
        lines.append(f"    const double {pg.s[k].name} = {SIGN_FUNCTION}({c_atom(g)});")
        lines.append(f"    s[{k}] = {pg.s[k].name};")
    lines.append("}")
    return lines


def emit_plant_c(eq: PlantEquations) -> tuple[str, str]:
    """The C unit of a plant: (``ptac_eqplant_model.h``, ``ptac_eqplant_model.c``) texts."""
    pg = plant_graph(eq)
    spec_hash = eq.spec_hash()
    comment = [
        f"/* ptac_eqplant_model - plant {eq.name!r} from its equations; generated by ptac-cosim, do not edit.",
        " *",
        " * The right-hand sides with the signs s_k = sgn g_k frozen, the switching arguments g_k and",
        " * the signs at a point (ptac_cosim.synthesis.plant_codegen).",
        HASH_MARK + spec_hash,
        " */",
    ]
    nsa = max(len(pg.s), 1)
    header = [
        *comment,
        "#ifndef PTAC_EQPLANT_MODEL_H",
        "#define PTAC_EQPLANT_MODEL_H",
        "",
        f"#define PTAC_EQ_N {eq.n}",
        f"#define PTAC_EQ_NP {len(eq.parameters)}",
        f"#define PTAC_EQ_NS {len(pg.s)}",
        f"#define PTAC_EQ_NS_ARRAY {nsa} /* NS, at least 1 (for array sizes) */",
        f"#define PTAC_EQ_NP_ARRAY {max(len(eq.parameters), 1)}",
        "",
        "void ptac_eq_rhs(double t, const double *x, double u, const double *p, const double *s, double *dx);",
        "void ptac_eq_switches(double t, const double *x, double u, const double *p, const double *s, double *g);",
        "void ptac_eq_signs(double t, const double *x, double u, const double *p, double *s);",
        "/* each switching argument as text, for the messages */",
        "extern const char *const ptac_eq_switch_text[PTAC_EQ_NS_ARRAY];",
        "/* the parameters' names, in the order of p */",
        "extern const char *const ptac_eq_param_names[PTAC_EQ_NP_ARRAY];",
        "",
        "#endif",
        "",
    ]
    rhs = _c_function(pg, "ptac_eq_rhs", pg.rhs, "dx", "x' with the signs s frozen")
    sw = _c_function(pg, "ptac_eq_switches", pg.switches, "g", "the switching arguments g_k")
    texts = [f'"{t}"' for t in pg.switch_text] or ['""']
    pnames = [f'"{n}"' for n in eq.parameter_names] or ['""']
    source = [
        *comment,
        "#include <math.h>",
        "",
        f'#include "{C_HEADER}"',
        "",
        f"const char *const ptac_eq_switch_text[PTAC_EQ_NS_ARRAY] = {{{', '.join(texts)}}};",
        f"const char *const ptac_eq_param_names[PTAC_EQ_NP_ARRAY] = {{{', '.join(pnames)}}};",
        "",
        *([SIGN_DEFINITION] if pg.s else []),
        *rhs,
        "",
        *sw,
        "",
        *_c_signs(pg),
        "",
    ]
    return "\n".join(header), "\n".join(source)

"""What the printers print: the graphs of a spec and the SSA assignments of each function.

One graph, two printers. :func:`assemble` builds the graphs of a
:class:`~ptac_cosim.synthesis.spec.ControllerSpec` once (the regressor graph, and for the
strict-feedback and hua forms the Theorem 1 graph) and lists, per generated function, the
assignments it evaluates and the leaves it reads. :mod:`.codegen` prints them as a numpy
module, :mod:`.ccodegen` as a C unit; both therefore evaluate the same operations.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import sympy

from .backstepping import LawGraph, regressor_graph, strict_feedback_graph
from .spec import ControllerSpec

__all__ = ["POINT_OUTPUTS", "STAGED_POINT_OUTPUTS", "LawAssembly", "Section", "assemble", "flatten", "section"]

POINT_OUTPUTS = ("z", "ubar", "gain", "theta_hat_dot", "delta_hat_dot", "Psi", "wnwn")
"""Outputs of the point evaluation (``evaluate_point`` in Python, ``ptac_law_evaluate`` in C)."""
STAGED_POINT_OUTPUTS = (*POINT_OUTPUTS, "wsum")
"""Outputs of the staged law's point evaluation (``evaluate_point_staged``,
``ptac_law_evaluate_staged``): the same, and the regressor energy W = Σ_i w_iᵀw_i."""


def flatten(value: Any) -> list[sympy.Expr]:
    """The atoms of a nested list of atoms (or of a single atom), in order.

    Parameters
    ----------
    value : sympy.Expr or list
        An atom or a nested list of atoms (an output of a :class:`LawGraph`).

    Returns
    -------
    list of sympy.Expr
        The atoms, depth first.
    """
    if isinstance(value, list):
        return [atom for v in value for atom in flatten(v)]
    return [value]


@dataclass(frozen=True)
class Section:
    """The body of one generated function.

    Attributes
    ----------
    assignments : list of (sympy.Symbol, sympy.Expr)
        The SSA assignments the outputs need, in dependency order.
    used : set of sympy.Symbol
        Leaf symbols the assignments or the outputs read (bind only these).
    """

    assignments: list[tuple[sympy.Symbol, sympy.Expr]]
    used: set[sympy.Symbol]


def section(law: LawGraph, outputs: Sequence[str] | None = None) -> Section:
    """The assignments and leaves that ``outputs`` of ``law`` need.

    Parameters
    ----------
    law : LawGraph
        The graph and its outputs.
    outputs : sequence of str, optional
        Output names; default all of ``law.outputs``.

    Returns
    -------
    Section
    """
    names = list(law.outputs) if outputs is None else list(outputs)
    flat = [atom for name in names for atom in flatten(law.outputs[name])]
    assignments = law.graph.assignments(flat)
    return Section(assignments=assignments, used=law.graph.leaves_used(assignments, flat))


def _mu_order(law: LawGraph, used: set[sympy.Symbol]) -> int:
    """Highest derivative index j of μ^(j) or ε^(j) that the law reads."""
    orders = [j for group in ("mu", "eps") for j, s in enumerate(law.leaves[group]) if s in used]
    return max(orders, default=0)


@dataclass(frozen=True)
class LawAssembly:
    """The graphs of one spec and the bodies of the functions generated from them.

    Attributes
    ----------
    spec : ControllerSpec
        The spec.
    regressor_law : LawGraph
        Graph of φ (output ``"phi"``).
    regressors : Section
        Body of the regressor functions.
    law : LawGraph or None
        The Theorem 1 graph (strict-feedback and hua forms), else None.
    staged : LawGraph or None
        The staged strict-feedback graph (``strict_feedback_graph(spec, staged=True)``, the
        step-aware sampled controller's law), else None.
    evaluate_staged, point_staged : Section or None
        Its full and point evaluations (:data:`STAGED_POINT_OUTPUTS`).
    evaluate : Section or None
        Body of the full evaluation (every output of ``law``).
    point : Section or None
        Body of the point evaluation (:data:`POINT_OUTPUTS`).
    mu_order : int
        Highest μ/ε derivative index the full evaluation reads (0 without ``law``).
    graph_nodes : int
        Nodes built in the graphs, before pruning.
    """

    spec: ControllerSpec
    regressor_law: LawGraph
    regressors: Section
    law: LawGraph | None
    evaluate: Section | None
    point: Section | None
    mu_order: int
    graph_nodes: int
    staged: LawGraph | None = None
    evaluate_staged: Section | None = None
    point_staged: Section | None = None

    @property
    def has_evaluate(self) -> bool:
        """Whether the spec's form has a Theorem 1 evaluation (strict-feedback, hua)."""
        return self.law is not None


def assemble(spec: ControllerSpec) -> LawAssembly:
    """Build the graphs of ``spec`` and the function bodies both printers print.

    Parameters
    ----------
    spec : ControllerSpec
        Any form; ``"strict-feedback"`` and ``"hua"`` also get the Theorem 1 graph
        (:func:`~ptac_cosim.synthesis.backstepping.strict_feedback_graph`), and
        ``"strict-feedback"`` its staged variant too.

    Returns
    -------
    LawAssembly
    """
    phi_law = regressor_graph(spec)
    regressors = section(phi_law)
    nodes = len(phi_law.graph)
    law = evaluate = point = staged = evaluate_staged = point_staged = None
    mu_order = 0
    if spec.form in ("strict-feedback", "hua"):
        law = strict_feedback_graph(spec)
        evaluate = section(law)
        point = section(law, POINT_OUTPUTS)
        mu_order = _mu_order(law, evaluate.used)
        nodes += len(law.graph)
    if spec.form == "strict-feedback":
        staged = strict_feedback_graph(spec, staged=True)
        evaluate_staged = section(staged)
        point_staged = section(staged, STAGED_POINT_OUTPUTS)
        mu_order = max(mu_order, _mu_order(staged, evaluate_staged.used))
        nodes += len(staged.graph)
    return LawAssembly(
        spec=spec,
        regressor_law=phi_law,
        regressors=regressors,
        law=law,
        evaluate=evaluate,
        point=point,
        mu_order=mu_order,
        graph_nodes=nodes,
        staged=staged,
        evaluate_staged=evaluate_staged,
        point_staged=point_staged,
    )

"""Controller specification: form, order and regressors (sympy-free).

A :class:`ControllerSpec` says which law to synthesise: Theorem 1 (``"strict-feedback"``,
backstepping with two tuning functions), Theorem 2 (``"normal"``, filter variable s), or one
of the comparison controllers — Hua et al.'s reduction of Theorem 1 (``"hua"``, the paper's
remark after [dVntau_mid]) and the linear baseline (``"linear"``, u = −K x designed on the
linearisation of the regressor model) — the order n, and the regressors φ_1..φ_n as
expression strings. Construction validates every
expression against the whitelist (on the AST, see :mod:`ptac_cosim.synthesis.syntax`) and the
index structure, without importing sympy.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.errors import ExpressionError, ParameterError
from .syntax import canonical_text, check_expression, is_literal_zero, variables_used

__all__ = ["FORMS", "SYNTHESIS_VERSION", "ControllerSpec"]


def _source_digest() -> str:
    """Digest of the synthesis package's sources: a changed derivation never reuses a cached law."""
    h = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


#: Enters every spec hash (and so every cached law's name): the format version and the sources.
SYNTHESIS_VERSION = f"1+{_source_digest()}"
"""Version of the synthesis algorithm and of the generated module layout; part of every
spec hash, so bumping it invalidates cached law modules."""

FORMS = ("strict-feedback", "normal", "hua", "linear")
"""Admitted values of :attr:`ControllerSpec.form`."""

_DICT_KEYS = frozenset({"form", "n", "phi", "phi_n", "name"})


def _as_entry(i: int, entry: object) -> tuple[str, ...]:
    if isinstance(entry, str):
        entry = (entry,)
    if not isinstance(entry, Sequence) or not entry:
        raise ParameterError(f"phi[{i}]", entry, "must be a non-empty sequence of expression strings")
    for a, component in enumerate(entry):
        if not isinstance(component, str):
            raise ParameterError(f"phi[{i}][{a}]", component, "must be an expression string")
    return tuple(entry)


@dataclass(frozen=True)
class ControllerSpec:
    """What to synthesise: the form of the plant and its regressors.

    Parameters
    ----------
    form : str
        ``"strict-feedback"`` (Theorem 1, TABLE I), ``"normal"`` (Theorem 2, [u-normal]),
        ``"hua"`` (Theorem 1 with v_i ≡ 0 and the certainty-equivalence ū of the remark after
        [dVntau_mid]: Hua et al.'s controller, for b known) or ``"linear"`` (a fixed state
        feedback; φ serves as the design model, linearised at the origin).
    n : int
        System order, >= 1.
    phi : tuple of tuple of str
        The regressors: ``phi[i]`` is φ_{i+1} as a tuple of q >= 1 expression strings (the same
        q for every entry) in ``x1 .. xn``. Entry i (0-based) may use only ``x1 .. x{i+1}``
        (the strict-feedback structure of [system]). For ``"normal"``, entries 0..n-2 must be
        the literal ``"0"``. Lists are accepted and stored as tuples; a bare string entry
        stands for a one-component tuple.
    name : str, optional
        Human-readable label; not part of :meth:`spec_hash`.

    Raises
    ------
    ParameterError
        ``form``, ``n``, ``phi`` or ``name`` malformed (the message names the field).
    ExpressionError
        A component breaks the expression whitelist, or uses a state beyond its index.
    """

    form: str
    n: int
    phi: tuple[tuple[str, ...], ...]
    name: str = "controller"

    def __post_init__(self) -> None:
        if self.form not in FORMS:
            raise ParameterError("form", self.form, f"must be one of {', '.join(FORMS)}")
        n = self.n
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParameterError("n", n, "must be an int >= 1 (the system order)")
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError("name", self.name, "must be a non-empty str")
        phi = self.phi
        if isinstance(phi, str) or not isinstance(phi, Sequence) or len(phi) != n:
            raise ParameterError("phi", phi, f"must be a sequence of exactly n = {n} entries")
        entries = tuple(_as_entry(i, entry) for i, entry in enumerate(phi))
        q = len(entries[0])
        for i, entry in enumerate(entries):
            if len(entry) != q:
                raise ParameterError(f"phi[{i}]", entry, f"must have q = {q} components, like phi[0]")
        object.__setattr__(self, "phi", entries)
        canonical = []
        for i, entry in enumerate(entries):
            row = []
            for a, text in enumerate(entry):
                tree = check_expression(text, n)
                for j in sorted(variables_used(tree)):
                    if j > i + 1:
                        raise ExpressionError(
                            expression=text,
                            token=f"x{j}",
                            reason=(
                                f"phi[{i}] (phi_{i + 1}) may depend only on x1..x{i + 1} (strict-feedback structure)"
                            ),
                        )
                if self.form == "normal" and i < n - 1 and not is_literal_zero(tree):
                    raise ParameterError(
                        f"phi[{i}][{a}]",
                        text,
                        "must be 0 in normal form (Theorem 2: phi_i = 0 for i < n)",
                    )
                row.append(canonical_text(text))
            canonical.append(tuple(row))
        object.__setattr__(self, "_canonical", tuple(canonical))

    @property
    def q(self) -> int:
        """Number of unknown parameters, the length of every φ_i."""
        return len(self.phi[0])

    @property
    def canonical_phi(self) -> tuple[tuple[str, ...], ...]:
        """The regressors in canonical spelling (tokens without whitespace), as hashed."""
        return self._canonical  # type: ignore[attr-defined]

    def spec_hash(self) -> str:
        """SHA-256 hex digest of the canonical JSON of (form, n, phi, SYNTHESIS_VERSION).

        ``phi`` enters in canonical spelling, so whitespace and comments do not change the
        hash; ``name`` does not enter.
        """
        payload = {
            "form": self.form,
            "n": self.n,
            "phi": [list(row) for row in self.canonical_phi],
            "synthesis_version": SYNTHESIS_VERSION,
        }
        text = json.dumps(payload, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
        return hashlib.sha256(text.encode("ascii")).hexdigest()

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, accepted back by :meth:`from_dict`."""
        return {
            "form": self.form,
            "n": self.n,
            "phi": [list(row) for row in self.phi],
            "name": self.name,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ControllerSpec:
        """Build a spec from plain data (a TOML/JSON table).

        Parameters
        ----------
        d : mapping
            ``{"form": ..., "n": ..., "phi": [[...], ...], "name": ...}``; also the shorthand
            ``{"form": "normal", "n": 2, "phi_n": ["x1", "x2"]}`` (any form), which fills
            φ_1..φ_{n-1} with zeros. ``name`` is optional.

        Raises
        ------
        ParameterError
            Unknown or missing keys, or both ``phi`` and ``phi_n``; and everything the
            constructor rejects.
        """
        if not isinstance(d, Mapping):
            raise ParameterError("spec", d, "must be a mapping")
        unknown = sorted(set(d) - _DICT_KEYS)
        if unknown:
            raise ParameterError("spec", unknown, f"unknown keys (known: {sorted(_DICT_KEYS)})")
        for key in ("form", "n"):
            if key not in d:
                raise ParameterError(key, None, "is required")
        form, n = d["form"], d["n"]
        if "phi_n" in d:
            if "phi" in d:
                raise ParameterError("phi_n", d["phi_n"], "give either phi or phi_n, not both")
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise ParameterError("n", n, "must be an int >= 1 (the system order)")
            last = _as_entry(n - 1, d["phi_n"])
            phi: Any = (("0",) * len(last),) * (n - 1) + (last,)
        elif "phi" in d:
            phi = d["phi"]
        else:
            raise ParameterError("phi", None, "is required (or phi_n for the normal form)")
        return cls(form=form, n=n, phi=phi, name=d.get("name", "controller"))

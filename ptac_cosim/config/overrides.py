"""The scenario tree: ``--set`` overrides by dotted path or unique suffix, ``[modes.*]`` merges.

A value is named by its dotted path (``controller.params.T``) or any unique suffix of it
(``T``, ``params.k``, ``x0``); it is read as a TOML value (``1e-3``, ``[1, 0]``, ``true``) or
else taken as a string. :mod:`ptac_cosim.config.scenario` resolves the tree these functions edit.
"""

from __future__ import annotations

import copy
import tomllib
from typing import Any

from .errors import ScenarioError

__all__ = ["parse_override", "apply_override", "merge", "leaf_paths"]


#: Tables a scenario may leave out that an override by full path creates (a plant FMU's start
#: values, the controller's sampling parameters).
CREATABLE = frozenset({"plant.start", "controller.sampling"})


def merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def leaf_paths(tree: dict, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out = []
    for key, value in tree.items():
        if key == "modes" and not prefix:
            continue
        path = (*prefix, key)
        out.extend(leaf_paths(value, path) if isinstance(value, dict) else [path])
    return out


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``name=value`` and read the value as TOML (falling back to a bare string)."""
    if "=" not in text:
        raise ScenarioError(f"override {text!r}: expected name=value")
    name, raw = (s.strip() for s in text.split("=", 1))
    if not name:
        raise ScenarioError(f"override {text!r}: empty name")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return name, value


def apply_override(tree: dict, name: str, value: Any, defaults: dict[str, str] | None = None) -> None:
    """Set the value ``name`` (a dotted path or a unique suffix of one) of a scenario tree.

    Parameters
    ----------
    tree : dict
        The scenario tree (changed in place).
    name, value
        As ``--set name=value``.
    defaults : dict, optional
        Values a scenario may set without the file listing them: their name → dotted path
        (``b_upper`` → ``controller.params.b_upper``). A name the file does not hold but this
        knows — by its name or any suffix of its path — is created at that path (with the
        tables it needs).

    Raises
    ------
    ScenarioError
        A name matching no value (the message lists the file's values and ``defaults``'s
        names) or several.
    """
    parts = tuple(name.split("."))
    leaves = leaf_paths(tree)
    matches = [p for p in leaves if p[-len(parts) :] == parts]
    known = {n: tuple(path.split(".")) for n, path in (defaults or {}).items()}
    hits = [path for path in known.values() if path[-len(parts) :] == parts]
    if not matches and len(hits) == 1:
        node = tree
        for key in hits[0][:-1]:
            if not isinstance(node.get(key), dict):
                node[key] = {}
            node = node[key]
        node[hits[0][-1]] = value
        return
    if not matches:
        # a new key inside an existing table, given by its full path (e.g. controller.params.rate),
        # or inside one of the tables a scenario may leave out (CREATABLE: plant.start.theta0)
        parent = tree
        for depth, key in enumerate(parts[:-1], start=1):
            if not isinstance(parent.get(key), dict) and key not in parent and ".".join(parts[:depth]) in CREATABLE:
                parent[key] = {}
            parent = parent.get(key) if isinstance(parent, dict) else None
            if parent is None:
                break
        if isinstance(parent, dict) and len(parts) > 1:
            parent[parts[-1]] = value
            return
        extra = sorted(set(known) - {p[-1] for p in leaves})
        also = f"; and, not in the file: {', '.join(extra)}" if extra else ""
        raise ScenarioError(
            f"--set {name}: no such scenario value (the file's: {', '.join('.'.join(p) for p in leaves)}{also})"
        )
    if len(matches) > 1:
        raise ScenarioError(
            f"--set {name}: ambiguous, matches {', '.join('.'.join(p) for p in matches)}; use a longer path"
        )
    node = tree
    for key in matches[0][:-1]:
        node = node[key]
    node[matches[0][-1]] = value

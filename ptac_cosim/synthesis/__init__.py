"""Symbolic synthesis of the Ye & Song control laws (build time only).

From a :class:`ControllerSpec` (form, order, regressors as expression strings) the synthesis
derives the Theorem 1 backstepping law (α_i and their derivatives, Ψ, the gain K and the
estimator right-hand sides) with sympy and emits a plain numpy module, cached on disk and
importable under a unique name.

Importing this package does not import sympy: every name below is loaded lazily on first
use, and :class:`ControllerSpec` validates its expressions without sympy.

Public API
----------
parse_expression(text, n)                 safe whitelist parser → sympy expression
ControllerSpec(form, n, phi, name)        frozen, validated spec; ``spec_hash()``, ``from_dict``
synthesize(spec, *, verbose=False)        → generated module source (str)
law_module_path(spec, cache_dir=None)     → cached file, written only if missing
load_law_module(spec, cache_dir=None)     → imported module ``ptac_law_<hash[:16]>``
emit_c(spec)                              → (ptac_law.h, ptac_law.c, stats): the law in C
law_c_sources(spec, cache_dir=None)       → cached (ptac_law.h, ptac_law.c) paths
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CACHE_ENV": "cache",
    "ControllerSpec": "spec",
    "FORMS": "spec",
    "SYNTHESIS_VERSION": "spec",
    "SynthesisStats": "codegen",
    "default_cache_dir": "cache",
    "emit_c": "ccodegen",
    "emit_module": "codegen",
    "law_c_sources": "cache",
    "law_module_name": "cache",
    "law_module_path": "cache",
    "load_law_module": "cache",
    "parse_expression": "expressions",
    "synthesize": "cache",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))

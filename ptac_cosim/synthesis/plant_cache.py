"""Generate a plant's code once, cache it on disk, import it by a unique name.

The numpy module of a :class:`~ptac_cosim.synthesis.plant_spec.PlantEquations` is written to
``<cache_dir>/ptac_plantmod_<hash[:16]>.py`` and imported under that module name; its C unit to
``<cache_dir>/c/ptac_plantmod_<hash[:16]>/`` (:data:`~.plant_codegen.C_HEADER`,
:data:`~.plant_codegen.C_SOURCE`). The cache directory is the laws' (:func:`~.cache.default_cache_dir`);
a file is reused while it carries the plant's spec hash.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

from .cache import _is_current, _write_atomic, default_cache_dir
from .plant_spec import PlantEquations

__all__ = ["plant_module_name", "plant_module_path", "load_plant_module", "plant_c_sources"]


def plant_module_name(eq: PlantEquations) -> str:
    """``ptac_plantmod_<hash[:16]>``: the generated module's unique name."""
    return f"ptac_plantmod_{eq.spec_hash()[:16]}"


def _dir(cache_dir: str | os.PathLike[str] | None) -> Path:
    return Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()


def plant_module_path(eq: PlantEquations, cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """The cached numpy module of a plant, generated (atomically) only if missing or stale."""
    from .plant_codegen import emit_plant_module

    directory = _dir(cache_dir)
    path = directory / f"{plant_module_name(eq)}.py"
    if _is_current(path, eq.spec_hash()):
        return path
    directory.mkdir(parents=True, exist_ok=True)
    _write_atomic(path, emit_plant_module(eq))
    return path


def load_plant_module(eq: PlantEquations, cache_dir: str | os.PathLike[str] | None = None) -> ModuleType:
    """Import the plant's generated module (generating it first if needed)."""
    name = plant_module_name(eq)
    loaded = sys.modules.get(name)
    if loaded is not None and getattr(loaded, "SPEC_HASH", None) == eq.spec_hash():
        return loaded
    path = plant_module_path(eq, cache_dir)
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:  # pragma: no cover - defensive
        raise ImportError(f"cannot import plant module from {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def plant_c_sources(eq: PlantEquations, cache_dir: str | os.PathLike[str] | None = None) -> tuple[Path, Path]:
    """The cached C unit of a plant (header, source), generated only if missing or stale."""
    from .plant_codegen import C_HEADER, C_SOURCE, HASH_MARK, emit_plant_c

    directory = _dir(cache_dir) / "c" / plant_module_name(eq)
    header, source = directory / C_HEADER, directory / C_SOURCE
    mark = HASH_MARK + eq.spec_hash()

    def current(path: Path) -> bool:
        try:
            return mark in path.read_text(encoding="utf-8").splitlines()[:10]
        except (OSError, UnicodeDecodeError):
            return False

    if current(header) and current(source):
        return header, source
    header_text, source_text = emit_plant_c(eq)
    directory.mkdir(parents=True, exist_ok=True)
    _write_atomic(source, source_text)
    _write_atomic(header, header_text)
    return header, source

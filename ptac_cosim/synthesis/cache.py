"""Synthesise once, cache the generated law module on disk, import it by a unique name.

The generated source of a spec is written to ``<cache_dir>/ptac_law_<hash[:16]>.py`` (hash:
:meth:`ControllerSpec.spec_hash`, which includes the synthesis version) and imported under
the module name ``ptac_law_<hash[:16]>``, so two laws never share a module name (which two
FMUs in one process need). A cached file is reused as long as its ``SPEC_HASH`` line matches.

The C law unit of a spec (:func:`~ptac_cosim.synthesis.ccodegen.emit_c`) is cached the same
way, as ``<cache_dir>/c/ptac_law_<hash[:16]>/ptac_law.h`` and ``ptac_law.c`` (the source
includes the header by that name, hence one directory per spec); :func:`law_c_sources` returns
the two paths, synthesising only if either file is missing or stale.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

from .spec import ControllerSpec

__all__ = [
    "CACHE_ENV",
    "default_cache_dir",
    "law_c_sources",
    "law_module_name",
    "law_module_path",
    "load_law_module",
    "synthesize",
]

CACHE_ENV = "PTAC_COSIM_CACHE"
"""Environment variable overriding the default cache directory."""

_log = logging.getLogger(__name__)


def default_cache_dir() -> Path:
    """``$PTAC_COSIM_CACHE`` if set, else ``~/.cache/ptac-cosim/laws``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "ptac-cosim" / "laws"


def law_module_name(spec: ControllerSpec) -> str:
    """Unique module name of the law of ``spec``: ``ptac_law_<hash[:16]>``."""
    return f"ptac_law_{spec.spec_hash()[:16]}"


def synthesize(spec: ControllerSpec, *, verbose: bool | Callable[[str], None] = False) -> str:
    """Synthesise the law of ``spec`` and return the numpy module source.

    Parameters
    ----------
    spec : ControllerSpec
        What to synthesise (Theorem 1 for ``"strict-feedback"``, regressors only for
        ``"normal"``).
    verbose : bool or callable, optional
        True prints a one-line summary (time, assignments, size) to stderr; a callable
        receives that line instead. The summary is always logged at INFO level.

    Returns
    -------
    str
        Source of a module that imports only numpy (see :mod:`.codegen` for its contents).

    Notes
    -----
    Implements docs/equations.md "Theorem 1 — strict feedback": [alpha1], [alpha-i], [Psi_theta],
    [Psi_delta_theta], [Psi], [K], [d_theta], [update law of delta]. Uses sympy (imported
    here, at build time only).
    """
    from .codegen import emit_module

    source, stats = emit_module(spec)
    line = f"synthesised {spec.name!r} ({spec.form}, n={spec.n}, q={spec.q}): {stats.summary()}"
    _log.info(line)
    if callable(verbose):
        verbose(line)
    elif verbose:
        print(line, file=sys.stderr)
    return source


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file renamed into place."""
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _is_current(path: Path, spec_hash: str) -> bool:
    """Whether ``path`` holds the law of ``spec_hash`` (reads up to its ``SPEC_HASH`` line)."""
    try:
        with path.open(encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("SPEC_HASH = "):
                    return line.strip() == f"SPEC_HASH = {spec_hash!r}"
    except (OSError, UnicodeDecodeError):
        return False
    return False


def law_module_path(
    spec: ControllerSpec,
    cache_dir: str | os.PathLike[str] | None = None,
    *,
    verbose: bool | Callable[[str], None] = False,
) -> Path:
    """Path of the cached law module of ``spec``, synthesising it only if missing.

    Parameters
    ----------
    spec : ControllerSpec
        The controller spec.
    cache_dir : path-like, optional
        Cache directory; default :func:`default_cache_dir`. Created if needed.
    verbose : bool or callable, optional
        Passed to :func:`synthesize` when synthesis runs.

    Returns
    -------
    Path
        ``<cache_dir>/ptac_law_<hash[:16]>.py``. The file is written atomically (a temporary
        file renamed into place), so concurrent processes never read half a module.
    """
    directory = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    spec_hash = spec.spec_hash()
    path = directory / f"{law_module_name(spec)}.py"
    if _is_current(path, spec_hash):
        return path
    source = synthesize(spec, verbose=verbose)
    directory.mkdir(parents=True, exist_ok=True)
    _write_atomic(path, source)
    return path


def _is_current_c(path: Path, spec_hash: str) -> bool:
    """Whether the C file ``path`` carries the spec-hash line of ``spec_hash`` in its opening
    comment (line 5; the first 40 lines are read)."""
    from .ccodegen import SPEC_HASH_MARK

    try:
        with path.open(encoding="utf-8") as handle:
            for _, line in zip(range(40), handle, strict=False):
                if line.startswith(SPEC_HASH_MARK):
                    return line.rstrip("\n") == SPEC_HASH_MARK + spec_hash
    except (OSError, UnicodeDecodeError):
        return False
    return False


def law_c_sources(
    spec: ControllerSpec,
    cache_dir: str | os.PathLike[str] | None = None,
    *,
    verbose: bool | Callable[[str], None] = False,
) -> tuple[Path, Path]:
    """Paths of the cached C law unit of ``spec``, synthesising it only if missing or stale.

    Parameters
    ----------
    spec : ControllerSpec
        The controller spec (any form; see :func:`~ptac_cosim.synthesis.ccodegen.emit_c`).
    cache_dir : path-like, optional
        Cache directory; default :func:`default_cache_dir`. Created if needed.
    verbose : bool or callable, optional
        As for :func:`synthesize`, when synthesis runs.

    Returns
    -------
    header, source : Path
        ``<cache_dir>/c/ptac_law_<hash[:16]>/ptac_law.h`` and ``.../ptac_law.c``. Each file is
        written atomically and carries the full spec hash, so a reader never sees half a unit
        or a unit of another synthesis version. Compile ``source`` with ``-I`` on
        ``ptac_cosim/fmus/native/c`` (the header includes ``ptac_law_api.h``) and on the returned
        directory.
    """
    from .ccodegen import HEADER_NAME, SOURCE_NAME, emit_c

    base = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    directory = base / "c" / law_module_name(spec)
    header, source = directory / HEADER_NAME, directory / SOURCE_NAME
    spec_hash = spec.spec_hash()
    if _is_current_c(header, spec_hash) and _is_current_c(source, spec_hash):
        return header, source
    header_text, source_text, stats = emit_c(spec)
    line = f"synthesised C law {spec.name!r} ({spec.form}, n={spec.n}, q={spec.q}): {stats.summary()}"
    _log.info(line)
    if callable(verbose):
        verbose(line)
    elif verbose:
        print(line, file=sys.stderr)
    directory.mkdir(parents=True, exist_ok=True)
    _write_atomic(source, source_text)
    _write_atomic(header, header_text)
    return header, source


def load_law_module(
    spec: ControllerSpec,
    cache_dir: str | os.PathLike[str] | None = None,
    *,
    verbose: bool | Callable[[str], None] = False,
) -> ModuleType:
    """Import the law module of ``spec`` (synthesising and caching it first if needed).

    Parameters
    ----------
    spec : ControllerSpec
        The controller spec.
    cache_dir : path-like, optional
        Cache directory; default :func:`default_cache_dir`.
    verbose : bool or callable, optional
        Passed to :func:`synthesize` when synthesis runs.

    Returns
    -------
    module
        The module ``ptac_law_<hash[:16]>`` (registered in ``sys.modules``; a module already
        imported there with the same ``SPEC_HASH`` is returned as is).
    """
    name = law_module_name(spec)
    loaded = sys.modules.get(name)
    if loaded is not None and getattr(loaded, "SPEC_HASH", None) == spec.spec_hash():
        return loaded
    path = law_module_path(spec, cache_dir, verbose=verbose)
    module_spec = importlib.util.spec_from_file_location(name, path)
    if module_spec is None or module_spec.loader is None:  # pragma: no cover - defensive
        raise ImportError(f"cannot import law module from {path}")
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[name] = module
    try:
        module_spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module

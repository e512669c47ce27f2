"""The C ↔ Python mirror checked: :func:`check_mirror` holds the manifest against the sources.

The C side is read by :func:`c_functions`, a lexer good enough for this code base: comments,
string and character literals and preprocessor lines (with their continuations) are blanked
out, then every ``{`` at brace depth 0 whose preceding text (since the last ``;`` or ``}`` at
depth 0) ends in ``name(<parameters>)`` is a function definition named ``name``. A prototype
ends in ``;`` and a ``struct``/``enum``/initialiser ``{`` follows no parenthesis, so neither
counts; a function defined twice under ``#if`` branches counts once. (A macro that expands to a
function definition would be missed: the mirrored files have none.)

The Python side: a twin is imported (:func:`resolve_twin`), or read from a module's source for
``source:`` twins; a test ``tests/x.py::name`` (or ``::Class::name``) must be a function of that
file (read by :mod:`ast`, not run). The C comments are checked too: a citation of a core
module's name (``/* implicit._damping */``, ``/* SampledController._x_at */``) must resolve, so
a comment cannot name a Python function that moved.
"""

from __future__ import annotations

import ast
import functools
import importlib
import importlib.util
import re
from collections.abc import Iterable
from pathlib import Path

from .manifest import MIRROR, MIRRORED_FILES, Twin

__all__ = ["c_functions", "check_mirror", "resolve_twin", "test_exists", "stale_citations", "PLAIN_KINDS"]

#: Twins that name no Python function: the text after the colon says what they mirror or why none.
PLAIN_KINDS = ("python-semantics:", "c-only:")
_SOURCE = "source:"

_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
_LITERAL = re.compile(r'"(?:\\.|[^"\\\n])*"|\'(?:\\.|[^\'\\\n])*\'')
_PREPROCESSOR = re.compile(r"^[ \t]*#(?:[^\n]*\\\n)*[^\n]*", re.M)
_DEFINITION = re.compile(r"\b([A-Za-z_]\w*)\s*\((?:[^;{}()]|\([^;{}()]*\))*\)\s*\{\Z")
_KEYWORDS = {"if", "for", "while", "switch", "return", "sizeof"}
_CORE = "ptac_cosim.core"
_CORE_MODULES = (
    "clock", "equations", "errors", "gains", "implicit", "law", "laws", "linear", "normal_form", "params",
    "plants", "sampled", "sampling", "stepping", "strict_feedback",
)  # fmt: skip
_CITATION = re.compile(
    r"(?<![\w/.])(?:core\.)?(" + "|".join(_CORE_MODULES) + r"|[A-Z]\w+)\.([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)"
)


def _blank(m: re.Match[str]) -> str:
    return re.sub(r"[^\n]", " ", m.group(0))


def c_functions(text: str) -> list[tuple[str, int]]:
    """The function definitions of a C source: ``(name, line)`` in order, each name once."""
    text = _PREPROCESSOR.sub(_blank, _LITERAL.sub(_blank, _COMMENT.sub(_blank, text)))
    found: dict[str, int] = {}
    depth, start = 0, 0
    for m in re.finditer(r"[{};]", text):
        ch, at = m.group(0), m.start()
        if ch == "{":
            if depth == 0:
                d = _DEFINITION.search(text, start, at + 1)
                if d and d.group(1) not in _KEYWORDS:
                    found.setdefault(d.group(1), text.count("\n", 0, d.start(1)) + 1)
            depth += 1
        elif ch == "}":
            depth -= 1
            if depth == 0:
                start = at + 1
        elif depth == 0:
            start = at + 1
    return list(found.items())


def _import_longest(parts: list[str]) -> tuple[object, list[str]]:
    for cut in range(len(parts), 0, -1):
        name = ".".join(parts[:cut])
        try:
            return importlib.import_module(name), parts[cut:]
        except ModuleNotFoundError as exc:
            if exc.name is None or not name.startswith(exc.name):
                raise
    raise ModuleNotFoundError(f"no module in {'.'.join(parts)!r}")


def _source_twin(qualname: str) -> str | None:
    parts = qualname.split(".")
    spec = None
    for cut in range(1, len(parts)):  # down through the packages (imported), to the module (only found)
        spec = importlib.util.find_spec(".".join(parts[:cut]))
        if spec is None or spec.submodule_search_locations is None:
            break
    if spec is None or not (spec.origin or "").endswith(".py") or spec.submodule_search_locations is not None:
        return f"no module in {qualname!r}"
    scope: list[ast.stmt] = ast.parse(Path(spec.origin).read_text()).body
    for name in parts[cut:]:
        hits = [n for n in scope if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and n.name == name]
        if not hits:
            return f"{'.'.join(parts[:cut])} ({spec.origin}) defines no {name!r}"
        scope = hits[0].body
    return None


def resolve_twin(twin: str) -> str | None:
    """None if a manifest's Python twin resolves, else why not (one line)."""
    for kind in PLAIN_KINDS:
        if twin.startswith(kind):
            return None if twin[len(kind) :].strip() else f"{kind} without a description"
    if twin.startswith(_SOURCE):
        return _source_twin(twin[len(_SOURCE) :].strip())
    parts = twin.split(".")
    try:
        obj, rest = _import_longest(parts)
    except ImportError as exc:
        return f"{twin!r} does not import ({exc})"
    for i, name in enumerate(rest):
        if not hasattr(obj, name):
            return f"{'.'.join(parts[: len(parts) - len(rest) + i])} has no attribute {name!r}"
        obj = getattr(obj, name)
    return None


def test_exists(test: str, root: Path) -> str | None:
    """None if ``tests/x.py::name`` (or ``::Class::name``) is a test function under ``root``."""
    path, _, rest = test.partition("::")
    names = rest.split("::") if rest else []
    file = root / path
    if not names:
        return f"test {test!r} names no function (tests/x.py::test_name)"
    if not file.is_file():
        return f"test file {path} does not exist"
    scope: list[ast.stmt] = ast.parse(file.read_text()).body
    for name in names:
        hits = [n for n in scope if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and n.name == name]
        if not hits:
            return f"{path} has no {name!r}"
        scope = hits[0].body
    return None


test_exists.__test__ = False  # a checker, not a pytest test


def _resolves_citation(owner: str, attrs: str, classes: dict[str, object]) -> bool:
    if owner in _CORE_MODULES:  # the first name must be the module's own, not one it imports
        obj: object = importlib.import_module(f"{_CORE}.{owner}")
        if attrs.split(".")[0] not in _own_names(obj):
            return False
    elif owner in classes:
        obj = classes[owner]
    else:
        return True  # not a name of the core (math.exp, dataclasses.fields, ...)
    for name in attrs.split("."):
        if not hasattr(obj, name):
            return False
        obj = getattr(obj, name)
    return True


@functools.cache
def _own_names(module: object) -> frozenset[str]:
    """The names a module defines at its top level (def, class, assignment), read from its source."""
    names: set[str] = set()
    for node in ast.parse(Path(module.__file__).read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                names.update(n.id for n in ast.walk(target) if isinstance(n, ast.Name))
    return frozenset(names)


@functools.cache
def _core_classes() -> dict[str, object]:
    classes: dict[str, object] = {}
    for module in _CORE_MODULES:
        mod = importlib.import_module(f"{_CORE}.{module}")
        for name, value in vars(mod).items():
            if isinstance(value, type) and value.__module__ == mod.__name__:
                classes[name] = value
    return classes


def stale_citations(text: str, file: str) -> list[str]:
    """Comments of a C source that cite a name of ``ptac_cosim.core`` which does not resolve."""
    classes = _core_classes()
    problems = []
    for comment in _COMMENT.finditer(text):
        for m in _CITATION.finditer(comment.group(0)):
            owner, attrs = m.group(1), m.group(2)
            if attrs.split(".")[0] in ("py", "c", "h"):  # a file name
                continue
            if not _resolves_citation(owner, attrs, classes):
                line = text.count("\n", 0, comment.start() + m.start()) + 1
                problems.append(f"{file}:{line}: the comment cites {owner}.{attrs}, not defined in ptac_cosim.core")
    return problems


def check_mirror(
    c_dir: Path,
    manifest: Iterable[Twin] = MIRROR,
    *,
    tests_root: Path | None = None,
    files: Iterable[str] = MIRRORED_FILES,
) -> list[str]:
    """Every way the C sources, the manifest, the Python twins and the tests disagree (one line each).

    Parameters
    ----------
    c_dir : Path
        The folder of the C sources (``ptac_cosim/fmus/native/c`` or a copy).
    manifest : iterable of Twin
        The rows (default :data:`.manifest.MIRROR`).
    tests_root : Path, optional
        The folder the test paths are relative to (default: the repository, beside the package).
    files : iterable of str
        The C files whose every function must have a row.

    Returns
    -------
    list of str
        Empty when the mirror holds; else each problem, naming the file, the C function and the row.
    """
    c_dir = Path(c_dir)
    root = Path(tests_root) if tests_root is not None else Path(__file__).resolve().parents[3]
    rows = list(manifest)
    problems: list[str] = []
    defined: dict[str, set[str]] = {}
    for file in files:
        path = c_dir / file
        if not path.is_file():
            problems.append(f"{file}: no such C file in {c_dir}")
            continue
        text = path.read_text()
        defined[file] = {name for name, _ in c_functions(text)}
        problems += stale_citations(text, file)
    listed: dict[tuple[str, str], Twin] = {}
    for row in rows:
        key = (row.file, row.c)
        where = f"row {row.file}:{row.c}"
        if key in listed:
            problems.append(f"{where}: listed twice")
        listed[key] = row
        if row.file not in defined:
            if row.file not in files:
                problems.append(f"{where}: {row.file} is not a mirrored file")
            continue
        if row.c not in defined[row.file]:
            problems.append(f"{where}: {row.c} is not defined in {row.file} (renamed or removed?)")
        why = resolve_twin(row.python)
        if why is not None:
            problems.append(f"{where}: the Python twin {row.python!r} does not resolve: {why}")
        why = test_exists(row.test, root)
        if why is not None:
            problems.append(f"{where}: the test {row.test!r} does not exist: {why}")
    for file, names in defined.items():
        for name in sorted(names - {c for f, c in listed if f == file}):
            problems.append(f"{file}:{name}: a C function with no row in the manifest")
    return problems

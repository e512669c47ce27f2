"""The package's layers: imports run only downward, no module imports itself back.

The scan reads every module of ``ptac_cosim`` with :mod:`ast` — imports at module level and
inside functions alike — and resolves each to the package module it loads. An import under
``if TYPE_CHECKING:`` counts for the layers (an annotation that names an upper layer is an upward
dependency too) but not for the cycles: it never runs, so it closes no loop of imports (the
result types' annotations: ``results.reports`` names the ``Trajectory`` whose ``summary()``
calls it).
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "ptac_cosim"

#: The layers from the ground up: a module may import its own layer's modules and any lower
#: layer's. One layer may hold several subpackages (they may not import each other).
LAYERS: tuple[tuple[str, ...], ...] = (
    ("core",),
    ("synthesis",),
    ("config",),
    ("fmus",),
    ("results",),
    ("cosim",),
    ("engines",),
    ("compare", "ssp", "campaign"),
    ("validate",),
    ("cli",),
)
#: Data folders (no code of their own beyond a package marker).
DATA = ("data",)
#: The package's face: ``ptac_cosim/__init__.py`` hands the public API on (lazily); nothing
#: inside the package imports it.
FACE = "ptac_cosim"


def modules(package: Path) -> dict[str, Path]:
    """Dotted name -> file of every module of the package at ``package``."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """The ids of the nodes under an ``if TYPE_CHECKING:`` block."""
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and ast.unparse(node.test) in {"TYPE_CHECKING", "typing.TYPE_CHECKING"}:
            out.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    return out


def imports(package: Path, *, runtime: bool = False) -> dict[str, set[str]]:
    """Module -> the package modules it imports (a name imported from a package is the
    submodule when there is one, else the package); ``runtime``: only the imports that run
    (not those under ``if TYPE_CHECKING:``)."""
    mods = modules(package)
    edges: dict[str, set[str]] = {}
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        targets = set()
        tree = ast.parse(path.read_text(encoding="utf-8"))
        skip = _type_checking_nodes(tree) if runtime else set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    module = ".".join([*base, *([node.module] if node.module else [])])
                else:
                    module = node.module or ""
                if module.split(".")[0] != FACE:
                    continue
                for alias in node.names:
                    sub = f"{module}.{alias.name}"
                    targets.add(sub if sub in mods else module)
            elif isinstance(node, ast.Import):
                targets.update(a.name for a in node.names if a.name.split(".")[0] == FACE)
        edges[name] = {t for t in targets if t != name}
    return edges


def layer_of(module: str) -> int | None:
    """The index of a module's layer in :data:`LAYERS` (None: the face or a data folder)."""
    parts = module.split(".")
    if len(parts) < 2 or parts[1] in DATA:
        return None
    for i, layer in enumerate(LAYERS):
        if parts[1] in layer:
            return i
    raise AssertionError(f"{module}: its subpackage {parts[1]!r} is in no layer of LAYERS")


def layer_violations(package: Path) -> list[str]:
    """Every import that runs upward, sideways between two subpackages of one layer, or into
    the package's face."""
    out = []
    for src, targets in sorted(imports(package).items()):
        if src == FACE:
            continue
        a = layer_of(src)
        for dst in sorted(targets):
            if dst == FACE:
                out.append(f"{src} imports the package's face {FACE}")
                continue
            b = layer_of(dst)
            if a is None or b is None:
                continue
            if b > a:
                out.append(f"{src} (layer {'/'.join(LAYERS[a])}) imports {dst} (layer {'/'.join(LAYERS[b])}): upward")
            elif b == a and src.split(".")[1] != dst.split(".")[1]:
                out.append(f"{src} imports {dst}: two subpackages of one layer")
    return out


def cycles(package: Path) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan) of the imports that run."""
    graph = imports(package, runtime=True)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_imports_run_only_downward():
    assert layer_violations(PACKAGE) == []


def test_no_import_cycle():
    assert cycles(PACKAGE) == []


def test_the_top_level_holds_the_layers():
    entries = sorted(p.name for p in PACKAGE.iterdir() if p.name != "__pycache__")
    code = [e for e in entries if e not in {"__init__.py", *DATA}]
    assert len(code) <= 12, code
    assert sorted(code) == sorted(name for layer in LAYERS for name in layer), (
        "every top-level entry is a layer's subpackage (and every layer's subpackage exists)"
    )


def test_every_module_is_reached_by_the_scan():
    """The scan's module list is the package's files: nothing is left out of the checks above."""
    files = {p for p in PACKAGE.rglob("*.py")}
    assert set(modules(PACKAGE).values()) == files


@pytest.mark.parametrize(
    "planted, expected",
    [
        (("cosim/master.py", "from ..engines import simulation\n"), "upward"),
        (("core/clock.py", "def _late():\n    from ..config import scenario\n"), "upward"),
        (("compare/run.py", "from ..ssp import files\n"), "two subpackages of one layer"),
        (("results/metrics.py", "from .. import __version__\n"), "face"),
    ],
)
def test_the_scan_finds_a_planted_upward_import(tmp_path, planted, expected):
    """The checks can fail: the package copied, one import planted — a function-local one among
    them — and the scan names it."""
    copy = tmp_path / "ptac_cosim"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "*.c", "*.h", "*.csv"))
    rel, line = planted
    target = copy / rel
    target.write_text(target.read_text(encoding="utf-8") + "\n" + line, encoding="utf-8")
    found = layer_violations(copy)
    assert len(found) == 1 and expected in found[0] and rel.split("/")[0] in found[0], found


def test_the_scan_finds_a_planted_cycle(tmp_path):
    copy = tmp_path / "ptac_cosim"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "*.c", "*.h", "*.csv"))
    clock = copy / "core" / "clock.py"
    clock.write_text(clock.read_text(encoding="utf-8") + "\ndef _late():\n    from . import gains\n", encoding="utf-8")
    gains = copy / "core" / "gains.py"
    gains.write_text(gains.read_text(encoding="utf-8") + "\ndef _later():\n    from . import clock\n", encoding="utf-8")
    assert any({"ptac_cosim.core.clock", "ptac_cosim.core.gains"} <= set(c) for c in cycles(copy))

"""docs/architecture.md matches the tree: every module it names exists, every module of the
package is named in it, and its table of layers is the order tests/test_layers.py checks."""

from __future__ import annotations

import re
from pathlib import Path

from test_layers import LAYERS, PACKAGE

DOC = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"

#: A module named by its path in the package, in backticks: `config/experiment.py`.
MODULE = re.compile(r"`([a-z_]+(?:/[a-z_0-9]+)*\.py)`")


def named_modules(text: str) -> set[str]:
    """The package modules the text names (paths under one of the layers' subpackages; a test's
    or a script's path, ``tests/test_layers.py``, is not one)."""
    layers = {name for layer in LAYERS for name in layer}
    return {m for m in MODULE.findall(text) if m.split("/")[0] in layers}


def package_modules() -> set[str]:
    """Every module of the package but the subpackages' faces and the data folders' markers."""
    return {
        p.relative_to(PACKAGE).as_posix()
        for p in PACKAGE.rglob("*.py")
        if p.name != "__init__.py" and "data" not in p.relative_to(PACKAGE).parts
    }


def test_every_module_the_doc_names_exists():
    missing = sorted(named_modules(DOC.read_text(encoding="utf-8")) - package_modules())
    assert missing == [], f"docs/architecture.md names modules the package does not have: {missing}"


def test_the_doc_names_every_module():
    unnamed = sorted(package_modules() - named_modules(DOC.read_text(encoding="utf-8")))
    assert unnamed == [], f"modules docs/architecture.md does not name: {unnamed}"


def test_the_doc_lists_the_layers_in_order():
    text = DOC.read_text(encoding="utf-8")
    table = text.split("## The layers", 1)[1].split("\n\n", 2)[2]
    rows = [line for line in table.splitlines() if line.startswith("| `")]
    listed = [tuple(re.findall(r"`([a-z]+)`", row.split("|")[1])) for row in rows]
    assert listed == list(LAYERS)


def test_the_checks_can_fail(tmp_path):
    """A module renamed in the package, or named in the doc without existing, is found."""
    text = DOC.read_text(encoding="utf-8")
    assert "`fmus/parameters.py`" in text
    renamed = text.replace("`fmus/parameters.py`", "`fmus/parameter_interface.py`")
    assert named_modules(renamed) - package_modules() == {"fmus/parameter_interface.py"}
    assert package_modules() - named_modules(renamed) == {"fmus/parameters.py"}

"""pyproject.toml lists every package of the source tree: a wheel (``pip install .``, the README's
quick start) ships only the packages named there, so a new sub-package left out of the list
would install a ptac-cosim that fails on import."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_is_listed_in_pyproject():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "ptac_cosim").rglob("__init__.py")
        if "__pycache__" not in p.parts and not any(part.startswith("_") for part in p.parent.relative_to(ROOT).parts)
    }
    assert found, "no package found"
    assert found <= listed, f"packages missing from pyproject.toml: {sorted(found - listed)}"
    for name, folder in config["package-dir"].items():  # the mapped ones exist
        assert (ROOT / folder).is_dir(), (name, folder)

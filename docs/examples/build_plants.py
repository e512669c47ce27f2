"""Build a user's pythonfmu plant FMUs from their sources, on demand.

    python docs/examples/build_plants.py                  # every docs/examples/*/*_plant.py, beside its source
    python docs/examples/build_plants.py escape2 --out DIR
    python docs/examples/build_plants.py --force          # rebuild even where the FMU is newer

Each ``<folder>/<name>_plant.py`` holds one ``Fmi2Slave`` class; pythonfmu builds it into
``<ClassName>.fmu`` — by default in the source's own folder, where the scenario beside it
(``[plant] fmu = "<ClassName>.fmu"``, a path relative to the scenario file) finds it. An FMU newer
than its source is left as it is. The FMUs can save and restore their state (the error-controlled
schedule, ``--schedule error``, needs that).
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def plant_sources(names: list[str] | None = None) -> list[Path]:
    """The plant sources of the example folders ``names`` (default: every folder with one)."""
    sources = sorted(HERE.glob("*/*_plant.py"))
    if not names:
        return sources
    chosen = [s for s in sources if s.parent.name in names]
    missing = sorted(set(names) - {s.parent.name for s in chosen})
    if missing:
        known = ", ".join(s.parent.name for s in sources)
        raise ValueError(f"no plant source in docs/examples/{missing[0]}/ (examples with one: {known})")
    return chosen


def slave_class(source: Path) -> str:
    """The name of the one ``Fmi2Slave`` class of a plant source (the FMU's name)."""
    tree = ast.parse(source.read_text())
    names = [
        node.name
        for node in tree.body
        if isinstance(node, ast.ClassDef) and any(getattr(b, "id", None) == "Fmi2Slave" for b in node.bases)
    ]
    if len(names) != 1:
        raise ValueError(f"{source}: must define exactly one Fmi2Slave class, found {len(names)}")
    return names[0]


def build_plant(source: str | Path, dest: str | Path | None = None, *, force: bool = False) -> Path:
    """Build one plant source into ``dest/<ClassName>.fmu`` (default: the source's folder).

    Parameters
    ----------
    source : str or Path
        A pythonfmu script with one ``Fmi2Slave`` class.
    dest : str or Path, optional
        The folder of the FMU (created if missing).
    force : bool
        Rebuild even when the FMU is newer than the source.

    Returns
    -------
    Path
        The ``.fmu`` file.
    """
    from pythonfmu.builder import FmuBuilder

    source = Path(source).resolve()
    folder = Path(dest).resolve() if dest is not None else source.parent
    fmu = folder / f"{slave_class(source)}.fmu"
    if not force and fmu.is_file() and fmu.stat().st_mtime_ns >= source.stat().st_mtime_ns:
        return fmu
    folder.mkdir(parents=True, exist_ok=True)
    built = FmuBuilder.build_FMU(source, dest=folder, canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    return Path(built)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("examples", nargs="*", help="example folders (default: every one with a *_plant.py)")
    parser.add_argument("--out", help="folder of the FMUs (default: each source's own folder)")
    parser.add_argument("--force", action="store_true", help="rebuild even where the FMU is newer")
    args = parser.parse_args(argv)
    try:
        sources = plant_sources(args.examples)
    except ValueError as exc:
        print(f"build_plants: {exc}", file=sys.stderr)
        return 2
    for source in sources:
        fmu = build_plant(source, args.out, force=args.force)
        print(f"{source.parent.name}/{source.name} -> {fmu}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The campaign's table, ``<out>/runs.csv``: one row per finished run, written at once (so a
killed campaign keeps its rows and ``--resume`` skips them), and :func:`read_table`.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

from ..config.errors import ScenarioError

__all__ = ["TABLE", "RunTable", "read_table"]

TABLE = "runs.csv"
_INT_COLUMNS = {"run", "grid", "sample", "steps", "attempts", "worker"}
_STR_COLUMNS = {"status", "error"}


def _parse(column: str, text: str) -> Any:
    if column in _STR_COLUMNS:
        return text
    if column == "met":
        return text == "True"
    if column in _INT_COLUMNS:
        return int(text) if text else -1
    try:
        return float(text) if text else math.nan
    except ValueError:
        return text


class RunTable:
    """``<out>/runs.csv``: the header once, one row per finished run, flushed as it comes."""

    def __init__(self, path: Path, columns: list[str], *, resume: bool) -> None:
        self.path, self.columns = path, columns
        self.done: set[int] = set()
        if path.is_file() and len(path.read_text().splitlines()) > 1:
            if not resume:
                raise ScenarioError(f"{path} exists: pass --resume to continue that campaign, or choose another --out")
            text = path.read_text()
            if not text.endswith("\n"):  # a row cut short by a kill: drop it, that run runs again
                text = text[: text.rfind("\n") + 1]
                path.write_text(text)
            reader = csv.reader(text.splitlines())
            header = next(reader, [])
            if header != columns:
                raise ScenarioError(
                    f"--resume: {path} has other columns than this campaign spec writes; use another --out"
                )
            for rec in reader:
                if len(rec) == len(columns):
                    self.done.add(int(rec[0]))
            self._file = path.open("a", newline="")
        else:
            self._file = path.open("w", newline="")
            csv.writer(self._file).writerow(columns)
            self._file.flush()
        self._writer = csv.writer(self._file)

    def append(self, row: dict) -> None:
        self._writer.writerow(["" if row.get(c) is None else row.get(c) for c in self.columns])
        self._file.flush()
        self.done.add(int(row["run"]))

    def close(self) -> None:
        self._file.close()


def read_table(path: str | Path) -> list[dict]:
    """The rows of a ``runs.csv``, typed (ints, floats, ``met`` as bool), sorted by run."""
    with Path(path).open(newline="") as f:
        reader = csv.DictReader(f)
        rows = [{k: _parse(k, v) for k, v in rec.items()} for rec in reader if None not in (*rec, *rec.values())]
    return sorted(rows, key=lambda r: r["run"])

"""The master's record of one run: its rows in a preallocated array, and the outputs at the
current point as a schedule reads them.

A :class:`Recorder` keeps every row — the point t, the step h taken from it, and every value of
the exchange at t (the slots of the system's :class:`~ptac_cosim.cosim.stepper.ExchangePlan`) — in one
float64 array, allocated ahead and doubled when full: recording a point is one row copy, and
the trajectory's structured array is cut from it once, at the end. A point is pending until
its step is known (:meth:`Recorder.commit`, the stepper's ``on_step``), so a point whose step
failed before it was taken, or was only tried, is not recorded — and, given ``on_row``, each
row is handed on as soon as it is committed (to stream it to a file).

:class:`PointOutputs` is the mapping a schedule's ``advance`` gets: output name → value at the
pending point, read from the recorder's row (one object per run, nothing copied per step).
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Iterator, Mapping, Sequence

import numpy as np

__all__ = ["PointOutputs", "Recorder"]

#: The columns of a row before the exchange's values.
TIME, STEP = 0, 1
_FIRST_VALUE = 2


class Recorder:
    """The rows of one run.

    Parameters
    ----------
    names : sequence of str
        The trajectory's fields: ``time``, the recorded variables, ``h``.
    slots : sequence of int
        For each recorded variable (``names[1:-1]``), its slot in the exchange's values.
    size : int
        The number of slots of the exchange's values.
    on_row : callable, optional
        Called as ``on_row(names, row)`` with each row (a tuple of floats in ``names``'
        order) when it is committed.
    capacity : int
        The rows allocated at first (doubled whenever full).

    Attributes
    ----------
    count : int
        The rows committed.
    """

    def __init__(
        self,
        names: Sequence[str],
        slots: Sequence[int],
        size: int,
        *,
        on_row: Callable[[Sequence[str], tuple], None] | None = None,
        capacity: int = 512,
    ) -> None:
        if len(slots) != len(names) - 2:
            raise ValueError(f"{len(names)} fields (time, ..., h) need {len(names) - 2} slots, not {len(slots)}")
        self.names = tuple(names)
        self._columns = (TIME, *(_FIRST_VALUE + s for s in slots), STEP)
        self._pick = operator.itemgetter(*self._columns)
        self._store = np.empty((max(1, int(capacity)), _FIRST_VALUE + size))
        self._on_row = on_row
        self.count = 0
        self.at = 0  # the row of the latest point (pending until committed)
        self._pending = False

    def point(self, t: float, values: np.ndarray) -> None:
        """Record the point t with the exchange's ``values`` (pending until :meth:`commit`)."""
        n = self.count
        if n == len(self._store):
            self._store = np.concatenate([self._store, np.empty_like(self._store)])
        row = self._store[n]
        row[TIME] = t
        row[_FIRST_VALUE:] = values
        self.at = n
        self._pending = True

    def commit(self, h: float) -> None:
        """The pending point's step is ``h`` (0 for the last point of a finished run): the row
        is recorded — and handed to ``on_row``. Without a pending point, nothing happens."""
        if not self._pending:
            return
        self._pending = False
        n = self.count
        self._store[n, STEP] = h
        self.count = n + 1
        if self._on_row is not None:
            self._on_row(self.names, self._pick(self._store[n].tolist()))

    def on_step(self, t: float, t_next: float) -> None:
        """The stepper's ``on_step``: the pending point t is committed with the step to ``t_next``."""
        self.commit(t_next - t)

    def value(self, slot: int) -> float:
        """The value of slot ``slot`` at the latest point."""
        return float(self._store[self.at, _FIRST_VALUE + slot])

    def data(self) -> np.ndarray:
        """The committed rows as a structured array (one float64 field per name)."""
        dtype = np.dtype([(name, np.float64) for name in self.names])
        n = self.count
        if n == 0:
            return np.zeros(0, dtype=dtype)
        table = np.ascontiguousarray(self._store[:n, list(self._columns)])
        return table.view(dtype).reshape(n)


class PointOutputs(Mapping):
    """Output name → its value at the recorder's latest point: a schedule's ``outputs``.

    Parameters
    ----------
    recorder : Recorder
    index : mapping
        Bare variable name → its slot (:attr:`~ptac_cosim.cosim.stepper.ExchangePlan.flat`).
    """

    def __init__(self, recorder: Recorder, index: Mapping[str, int]) -> None:
        self._recorder = recorder
        self._index = dict(index)

    def __getitem__(self, name: str) -> float:
        return self._recorder.value(self._index[name])

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __iter__(self) -> Iterator[str]:
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)

    def __repr__(self) -> str:
        return f"PointOutputs({dict(self)!r})"

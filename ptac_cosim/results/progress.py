"""The one progress bar: a co-simulation's time, a campaign's runs.

``label [#########                     ] text`` on stderr. On a terminal it is redrawn in place
(at most five times a second); into a file or a pipe it writes a line every ten seconds, so a
CI log stays readable. It shows itself only once the work has taken ``after`` seconds, and
:meth:`ProgressBar.close` draws it a last time (at the value reached) when it was shown.
"""

from __future__ import annotations

import math
import sys
import time

__all__ = ["ProgressBar", "RunProgress", "duration"]


def duration(seconds: float) -> str:
    """``3m10s``, ``42s``, ``?`` (not finite)."""
    if not math.isfinite(seconds):
        return "?"
    m, s = divmod(int(round(seconds)), 60)
    return f"{m}m{s:02d}s" if m else f"{s}s"


class ProgressBar:
    """A progress bar from ``start`` to ``total``.

    Parameters
    ----------
    label : str
        What is progressing (``co-simulation``, ``campaign wing-rock-mc``).
    total, start : float
        The value at the end and at the start.
    after : float
        Seconds before the bar first shows (short work shows none).
    enabled : bool
        False: never show (the work is still counted).
    stream : file, optional
        Default: ``sys.stderr``.
    """

    def __init__(
        self, label: str, total: float, *, start: float = 0.0, after: float = 0.0, enabled: bool = True, stream=None
    ) -> None:
        self.label, self.total, self.start_value = label, float(total), float(start)
        self.after, self.enabled = after, enabled
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.started = self.last = time.perf_counter()
        self.shown = False
        self.value, self.text = self.start_value, ""

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def update(self, value: float, text: str = "", *, force: bool = False) -> None:
        """Advance to ``value`` with ``text`` after the bar; drawn when due (or ``force``)."""
        self.value, self.text = value, text
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and (now - self.started < self.after or now - self.last < (0.2 if self.tty else 10.0)):
            return
        self._draw(now)

    def _draw(self, now: float) -> None:
        self.last, self.shown = now, True
        span = self.total - self.start_value
        frac = min(1.0, max(0.0, (self.value - self.start_value) / span)) if span > 0 else 1.0
        line = f"{self.label} [{'#' * int(30 * frac):<30}] {self.text}"
        self.stream.write(f"\r{line}" if self.tty else f"{line}\n")
        self.stream.flush()

    def close(self) -> None:
        """Draw the bar a last time (if it was shown) and end its line."""
        if self.shown:
            self._draw(time.perf_counter())
            if self.tty:
                self.stream.write("\n")
            self.stream.flush()


class RunProgress:
    """A co-simulation's bar: called with the time after every step (the master's ``progress``)."""

    def __init__(self, t0: float, t1: float, *, label: str = "co-simulation", after: float = 1.0, stream=None) -> None:
        self.bar = ProgressBar(label, t1, start=t0, after=after, stream=stream)
        self.steps = 0

    def __call__(self, t: float) -> None:
        self.steps += 1
        self.bar.update(t, self._text(t))

    def _text(self, t: float) -> str:
        return f"t = {t:.6g} s, {self.steps} steps, {self.bar.elapsed:.1f} s"

    def close(self) -> None:
        self.bar.text = self._text(self.bar.value)
        self.bar.close()

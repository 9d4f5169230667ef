"""Progress of the long jobs (Monte-Carlo, comparisons, sweeps) on standard error.

On a terminal a :mod:`tqdm` bar redraws one line; anywhere else (a CI log, a file, a pipe)
the carriage returns of a redrawn line would pile up, so whole lines are written instead,
at most one every ``interval`` seconds and always the last.
"""

from __future__ import annotations

import math
import sys
import time
from contextlib import AbstractContextManager
from typing import Any, TextIO

from tqdm import tqdm

__all__ = ["LOG_INTERVAL", "Progress"]

#: Least time between two lines of progress in a log (not a terminal), seconds.
LOG_INTERVAL = 10.0


def _isatty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # no isatty, or a closed stream
        return False


class Progress(AbstractContextManager["Progress"]):
    """``done/total`` of one job, shown as it goes; a context manager.

    Parameters
    ----------
    total : int
        Steps of the whole job.
    what : str
        What a step is, e.g. ``"runs"``; the label of the bar or line.
    enabled : bool, optional
        ``False`` shows nothing (the default of every ``progress=`` argument).
    stream : TextIO or None, optional
        Where to write; ``None`` means :data:`sys.stderr` at the time of the call (nothing
        at all if that is ``None``, as under ``pythonw``).
    interval : float, optional
        Least time between two lines when ``stream`` is not a terminal, seconds.
    """

    def __init__(
        self,
        total: int,
        what: str,
        *,
        enabled: bool = True,
        stream: TextIO | None = None,
        interval: float = LOG_INTERVAL,
    ) -> None:
        out = sys.stderr if stream is None else stream
        self.total = total
        self.done = 0
        self._what = what
        self._stream: TextIO | None = out if enabled and out is not None else None
        self._interval = interval
        self._last = -math.inf
        self._bar: tqdm[Any] | None = None
        if self._stream is not None and _isatty(self._stream):
            self._bar = tqdm(
                total=total, desc=what, unit="", file=self._stream, dynamic_ncols=True,
                mininterval=0.2, leave=True,
            )  # fmt: skip

    def update(self, n: int = 1) -> None:
        """Count ``n`` more steps done.

        Parameters
        ----------
        n : int, optional
        """
        self.done += n
        if self._bar is not None:
            self._bar.update(n)
        elif self._stream is not None:
            now = time.monotonic()
            if self.done >= self.total or now - self._last >= self._interval:
                self._last = now
                print(f"{self._what}: {self.done}/{self.total}", file=self._stream, flush=True)

    def close(self) -> None:
        """End the bar (a terminal's line is left as it stands)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __exit__(self, *exc: object) -> None:
        self.close()

"""Progress of long work: a tqdm bar on a terminal, plain lines everywhere else.

On a terminal the bar redraws in place (tqdm: rate, ETA, terminal width).  When the
stream is not a terminal (a batch job, a log file, a pipe) redraws would fill the file
with carriage returns, so :class:`PlainProgress` prints one self-contained line at the
start, then every ``DEM_PROGRESS_SECONDS`` seconds of wall time (default 30), and at the
end: ``settle: 12000/50000 step (24 %), 3.1e+03 step/s, 12 s left``.
"""

from __future__ import annotations

import os
import sys
import time


def _interval() -> float:
    try:
        return max(0.0, float(os.environ.get("DEM_PROGRESS_SECONDS", "30")))
    except ValueError:
        return 30.0


def _seconds(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


class PlainProgress:
    """The subset of tqdm's interface used here (``update``, ``close``), as plain lines."""

    def __init__(self, total: int | None, desc: str, unit: str, file, initial: int = 0):
        self.total, self.desc, self.unit, self.file = total, desc, unit, file
        self.n = int(initial)
        self._start_n = self.n
        self._t0 = time.monotonic()
        self._last = self._t0
        self._every = _interval()
        self._closed = False
        self._print()

    def _print(self) -> None:
        elapsed = time.monotonic() - self._t0
        done = self.n - self._start_n
        rate = done / elapsed if elapsed > 0 and done else 0.0
        text = f"{self.desc}: {self.n}"
        if self.total:
            text += f"/{self.total} {self.unit} ({100.0 * self.n / self.total:.0f} %)"
        else:
            text += f" {self.unit}"
        if rate:
            text += f", {rate:.3g} {self.unit}/s"
            if self.total and self.n < self.total:
                text += f", {_seconds((self.total - self.n) / rate)} left"
        print(text, file=self.file, flush=True)

    def update(self, k: int = 1) -> None:
        self.n += k
        now = time.monotonic()
        if now - self._last >= self._every:
            self._last = now
            self._print()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._print()


class _Silent:
    def __init__(self, initial: int = 0):
        self.n = initial

    def update(self, k: int = 1) -> None:
        self.n += k

    def close(self) -> None:
        pass


def progress_bar(total: int | None, desc: str, unit: str = "it", enabled: bool = True,
                 file=None, initial: int = 0, leave: bool = True):
    """A progress reporter: tqdm on a terminal, :class:`PlainProgress` otherwise, nothing
    when ``enabled`` is false."""
    file = sys.stderr if file is None else file
    if not enabled:
        return _Silent(initial)
    isatty = getattr(file, "isatty", None)
    if isatty is not None and isatty():
        from tqdm import tqdm

        return tqdm(total=total, initial=initial, desc=desc, unit=unit, file=file,
                    dynamic_ncols=True, leave=leave)
    return PlainProgress(total, desc, unit, file, initial)


def track(iterable, desc: str, unit: str = "it", enabled: bool = True, total: int | None = None,
          file=None):
    """Iterate ``iterable`` while reporting progress (see :func:`progress_bar`)."""
    if total is None:
        try:
            total = len(iterable)
        except TypeError:
            total = None
    bar = progress_bar(total, desc, unit, enabled, file)
    try:
        for x in iterable:
            yield x
            bar.update(1)
    finally:
        bar.close()

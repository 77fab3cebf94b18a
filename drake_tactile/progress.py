"""Progress bars for the long commands (data collection, training, trials, replays).

:class:`Progress` draws a tqdm bar on stderr when stderr is a terminal; otherwise it draws
nothing. Either way, closing it with a ``summary`` prints that one line (the bar itself is
erased), so a log file gets one line per stage and a terminal a live bar. Work on a
process pool (drake_tactile/pool.py) is counted in the parent as its results come back.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Iterable, Iterator

from tqdm import tqdm


def stderr_is_terminal() -> bool:
    """Whether stderr is an interactive terminal (bars are drawn only then)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stream
        return False


class Progress:
    """A progress bar over ``total`` items (``None``: unknown), labelled ``desc``.

    ``enabled=False`` draws and prints nothing. ``update(n, postfix)`` counts ``n`` items
    done and shows ``postfix`` (e.g. the last item's result) beside the bar.
    ``close(summary)`` erases the bar and prints ``summary`` (if given) as one line on
    stderr. Use as a context manager to have the bar erased on errors too.
    """

    def __init__(self, total: int | None, desc: str, unit: str = "it", *, enabled: bool = True):
        self.total = total
        self.desc = desc
        self.n = 0
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self._lock = threading.Lock()
        self._bar = None
        if enabled and stderr_is_terminal():
            self._bar = tqdm(total=total, desc=desc, unit=unit, leave=False, file=sys.stderr, dynamic_ncols=True)

    @property
    def elapsed(self) -> float:
        """Seconds since the bar was made."""
        return time.perf_counter() - self.t0

    def update(self, n: int = 1, postfix: str | None = None) -> None:
        with self._lock:
            self.n += n
            if self._bar is not None:
                if postfix:
                    self._bar.set_postfix_str(postfix, refresh=False)
                self._bar.update(n)

    def close(self, summary: str | None = None) -> None:
        with self._lock:
            if self._bar is not None:
                self._bar.close()
                self._bar = None
            if summary and self.enabled:
                print(summary, file=sys.stderr, flush=True)
                self.enabled = False  # at most one summary line

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress_bar(iterable: Iterable, desc: str, unit: str = "it", *, total: int | None = None,
                 enabled: bool = True, summary: str | None = None) -> Iterator:
    """Iterates over ``iterable`` with a :class:`Progress` bar; at the end prints
    ``summary`` (default ``"<desc>: <n> <unit>s in <s> s"``) if ``enabled``."""
    if total is None:
        try:
            total = len(iterable)  # type: ignore[arg-type]
        except TypeError:
            total = None
    bar = Progress(total, desc, unit, enabled=enabled)
    try:
        for item in iterable:
            yield item
            bar.update(1)
    finally:
        bar.close(summary or f"{desc}: {bar.n} {unit}{'s' if bar.n != 1 else ''} in {bar.elapsed:.1f} s")

"""Progress of a run of many points on stderr, on a terminal and in a log file alike.

On a terminal a tqdm bar (redrawn at most every ``mininterval`` seconds); elsewhere (a log file, a pipe,
a notebook's captured stderr) a plain line each time another ``every`` fraction of the points is done, so
a log shows progress at a modest rate without carriage returns. Both end with one summary line.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from tqdm import tqdm

__all__ = ["Progress"]

MODES = ("bar", "lines", "off")


class Progress:
    """Counts ``total`` points (or batches, ``unit``), of which some come from a cache.

    Args:
        total: points expected.
        desc: what runs (the start of every line).
        mode: "bar", "lines", "off", or None: a bar when ``file`` is a terminal, else lines.
        every: with lines, report each time this fraction more of the points is done (0.1: every 10 %).
        mininterval: the bar's least time between redraws [s].
        unit: what is counted ("point"; a sweep counts "batch"es, read back from their files).
        cache: where the read-back ones come from, in the summary line.
    """

    def __init__(
        self,
        total: int,
        desc: str,
        *,
        mode: str | None = None,
        file: TextIO | None = None,
        every: float = 0.1,
        mininterval: float = 0.5,
        unit: str = "point",
        cache: str = "the resume file",
    ):
        self.file = sys.stderr if file is None else file
        if mode is None:
            isatty = getattr(self.file, "isatty", None)
            mode = "bar" if isatty is not None and isatty() else "lines"
        if mode not in MODES:
            raise ValueError(f"progress mode: got {mode!r}, expected one of {MODES} or None")
        if not 0.0 < every <= 1.0:
            raise ValueError(f"every: got {every!r}, expected a fraction in (0, 1]")
        self.total, self.desc, self.mode, self.every = int(total), desc, mode, float(every)
        self.done = self.cached = 0
        self.unit, self.units, self.cache = unit, unit + ("es" if unit.endswith(("s", "sh", "ch", "x")) else "s"), cache
        self._next = self.every
        self._t0 = time.perf_counter()
        self._bar = (
            tqdm(total=self.total, desc=desc, unit=unit, file=self.file, mininterval=mininterval, dynamic_ncols=True)
            if mode == "bar"
            else None
        )

    def set_total(self, total: int) -> None:
        """Change the number of points expected (some were found to be copies of others)."""
        self.total = int(total)
        if self._bar is not None:
            self._bar.total = self.total
            self._bar.refresh()

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self._t0

    def step(self, label: str, *, cached: bool = False) -> None:
        """One more point done (``cached``: read back rather than evaluated)."""
        self.done += 1
        self.cached += bool(cached)
        if self._bar is not None:
            self._bar.set_postfix_str(label, refresh=False)
            self._bar.update(1)
        elif self.mode == "lines" and (self.done >= self.total or self.done >= self._next * self.total):
            while self._next * self.total <= self.done:
                self._next += self.every
            print(
                f"{self.desc}: {self.done}/{self.total} {self.units} ({100.0 * self.done / max(self.total, 1):.0f} %), "
                f"{self.elapsed:.1f} s, last {label}",
                file=self.file,
                flush=True,
            )

    def close(self, note: str = "") -> None:
        """End the bar and print the summary line: points evaluated / read back, wall time, ``note``."""
        if self._bar is not None:
            self._bar.close()
        if self.mode == "off":
            return
        print(
            f"{self.desc}: done, {self.done} {self.units} ({self.done - self.cached} evaluated, {self.cached} from "
            f"{self.cache}) in {self.elapsed:.1f} s" + (f"; {note}" if note else ""),
            file=self.file,
            flush=True,
        )

"""Progress for long work: a bar with counts and ETA on a terminal, log lines otherwise."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int, label: str, enabled: bool = True, stream=None):
        self.total, self.label, self.enabled = max(1, total), label, enabled
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.done = 0
        self.t0 = time.monotonic()
        self._last_logged = -1

    def advance(self, n: int = 1) -> None:
        self.done += n
        if not self.enabled:
            return
        el = time.monotonic() - self.t0
        eta = el / self.done * (self.total - self.done) if self.done else 0.0
        if self.tty:
            w = 30
            fill = int(w * self.done / self.total)
            self.stream.write(f"\r{self.label} [{'#' * fill}{'.' * (w - fill)}] {self.done}/{self.total}"
                              f"  {el:5.1f}s elapsed, ETA {eta:5.1f}s ")
            if self.done >= self.total:
                self.stream.write("\n")
            self.stream.flush()
        else:
            decile = int(10 * self.done / self.total)
            if decile != self._last_logged or self.done >= self.total:
                self._last_logged = decile
                self.stream.write(f"{self.label}: {self.done}/{self.total} done, {el:.1f}s elapsed, ETA {eta:.1f}s\n")
                self.stream.flush()

"""A stage clock: seconds and exact collision checks per named stage.

    clock = StageClock(checker)            # counts checker.n_checks inside stages
    with clock.stage("astar"):
        ...
    clock.add("check", checks=n)           # a stage that counts its own work
    outer.merge(clock)                     # a stage's report folded into its caller's
    clock.timings()                        # {"astar": s, ..., "total": s}

Stages keep the order they first appear in (or are declared in, ``stages=``); ``total``
is the time since the clock was made, frozen by ``stop()``.
"""

from __future__ import annotations

import time
from contextlib import contextmanager


class StageClock:
    def __init__(self, counter=None, stages=()):
        self.seconds: dict[str, float] = {s: 0.0 for s in stages}
        self.checks: dict[str, int] = {s: 0 for s in stages}
        self._counter = counter           # anything with an ``n_checks`` count, or None
        self._t0 = time.perf_counter()
        self._total: float | None = None

    @contextmanager
    def stage(self, name: str):
        t0 = time.perf_counter()
        n0 = self._counter.n_checks if self._counter is not None else 0
        try:
            yield self
        finally:
            n = self._counter.n_checks - n0 if self._counter is not None else 0
            self.add(name, time.perf_counter() - t0, n)

    def add(self, name: str, seconds: float = 0.0, checks: int = 0) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + float(seconds)
        self.checks[name] = self.checks.get(name, 0) + int(checks)

    def merge(self, other: "StageClock") -> None:
        for name, s in other.seconds.items():
            self.add(name, s, other.checks.get(name, 0))

    def stop(self) -> "StageClock":
        if self._total is None:
            self._total = time.perf_counter() - self._t0
        return self

    @property
    def total_s(self) -> float:
        return self._total if self._total is not None else time.perf_counter() - self._t0

    def n_checks(self, exclude=()) -> int:
        """Exact checks over all stages but ``exclude``."""
        return sum(n for k, n in self.checks.items() if k not in exclude)

    def timings(self) -> dict:
        """Seconds per stage and ``total``."""
        return {**self.seconds, "total": self.total_s}

"""Stopping a build on SIGINT or SIGTERM, promptly and cleanly.

While a build runs (``interruptible()``), both signals only set a flag: a KeyboardInterrupt
raised at an arbitrary bytecode can leave a lock of ``concurrent.futures`` or ``threading``
held, and a thread that later needs it blocks the interpreter's exit for good (the cause of
a build that did not exit after Ctrl-C on a loaded machine). The build checks the flag at
safe points - between task results, between the blocks of a shard or of the assembly -
and raises ``Interrupted`` there; running C++ tasks poll a ``_core.Cancel`` that the
build's thread pool sets, and Dask workers watch for a marker file (distributed.py). The
third signal acts as if no handler were installed (KeyboardInterrupt, termination).

Test hooks (environment): ``ARMDB_BUILD_TRACE=1`` prints ``trace: <event>`` lines on stderr
(task start / done / cancelled, shard written, assembly block); ``ARMDB_BUILD_PAUSE=<phase>``
(task, shard, assemble, verify; ``phase:n`` for its n-th occurrence) stops there until
interrupted: every task waits at its first poll inside its C++ work loop, a shard write
before its last dataset, the assembly after a block, the resume check before its shards.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from contextlib import contextmanager

from ..errors import Interrupted

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
FORCE_AFTER = 3         # signals before the default action (a signal can come twice: timeout(1) sends two)


class Interrupt:
    """The interruption flag of a build: ``signal`` is the name of the signal received."""

    def __init__(self):
        self.signal: str | None = None
        self.count = 0
        self._old: dict = {}

    def install(self) -> None:
        """Catch SIGINT and SIGTERM (main thread only; handlers a caller set stay)."""
        if threading.current_thread() is not threading.main_thread():
            return
        for s in _SIGNALS:
            old = signal.getsignal(s)
            if old in (signal.default_int_handler, signal.SIG_DFL):
                self._old[s] = old
                signal.signal(s, self._on_signal)

    def restore(self) -> None:
        for s, old in self._old.items():
            signal.signal(s, old)
        self._old = {}

    def _on_signal(self, signum, _frame) -> None:
        # only plain assignments here: the main thread may be inside any lock's code
        self.signal = self.signal or signal.Signals(signum).name
        self.count += 1
        if self.count >= FORCE_AFTER:       # asked again and again: act as if we were not here
            self.restore()
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            os.kill(os.getpid(), signum)

    def check(self) -> None:
        if self.signal is not None:
            raise Interrupted(f"interrupted by {self.signal}")

    def pause(self, phase: str) -> None:
        """The ARMDB_BUILD_PAUSE test hook: wait here until interrupted, at the phase's n-th
        occurrence in this process (``phase:n``; default 1)."""
        want, _, nth = os.environ.get("ARMDB_BUILD_PAUSE", "").partition(":")
        if want != phase:
            return
        _seen[phase] = _seen.get(phase, 0) + 1
        if _seen[phase] != int(nth or 1):
            return
        trace(f"paused at {phase}")
        while True:
            self.check()
            time.sleep(0.01)


_seen: dict[str, int] = {}
_active: Interrupt | None = None


@contextmanager
def interruptible():
    """The build's Interrupt, its handlers installed for the duration (re-entrant)."""
    global _active
    if _active is not None:
        yield _active
        return
    intr = _active = Interrupt()
    intr.install()
    try:
        yield intr
    finally:
        intr.restore()
        _active = None


def trace(event: str) -> None:
    """One ``trace: <event>`` line on stderr when ARMDB_BUILD_TRACE is set."""
    if os.environ.get("ARMDB_BUILD_TRACE"):
        sys.stderr.write(f"trace: {event}\n")
        sys.stderr.flush()


def hold_tasks(cancel) -> None:
    """ARMDB_BUILD_PAUSE=task: the tasks polling ``cancel`` wait at their first poll."""
    if os.environ.get("ARMDB_BUILD_PAUSE", "").partition(":")[0] == "task":
        cancel.hold = True

"""Ctrl-C between chunks: a run's state stays whole, so that it can go on where it stopped.

A chunk's substeps, its flags (a rebuild due, events), the step counter, the
fluid update and the writers belong together: a ``KeyboardInterrupt`` that
lands between two of them (after the substeps but before the step counter
moves, say) leaves a state that a later ``run()`` would continue from wrongly
(a due rebuild skipped, a fluid update or an output missed).  So while a run
loops over chunks, :func:`between_chunks` holds a first SIGINT and raises the
``KeyboardInterrupt`` at the end of the chunk it arrived in
(:meth:`Interrupts.check`).  A second SIGINT before that raises at once: the
run stops mid-chunk, the object is marked torn (:attr:`Interrupts.torn`) and
refuses to run again; its store's last checkpoint is the way on.

Only in the main thread, and only where SIGINT has Python's default handler
(a program or a library that installed its own keeps it): elsewhere the
context does nothing and :meth:`Interrupts.check` never raises.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["Interrupts", "between_chunks", "TORN_MESSAGE"]

TORN_MESSAGE = ("was stopped mid-chunk by a second Ctrl-C, so its state is not whole; continue from its store's last "
                "checkpoint instead (warpflow resume STORE, or Simulation.from_checkpoint)")


class Interrupts:
    """What arrived while a run held SIGINT.

    Attributes:
        pending: a first SIGINT arrived; :meth:`check` raises it.
        torn: a second one arrived and was raised at once (mid-chunk).
    """

    def __init__(self):
        self.pending = False
        self.torn = False

    def _handle(self, signum, frame):
        if self.pending:
            self.torn = True
            raise KeyboardInterrupt
        self.pending = True

    def check(self) -> None:
        """Raise the held ``KeyboardInterrupt`` (at a chunk boundary)."""
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt


@contextmanager
def between_chunks():
    """Hold SIGINT until :meth:`Interrupts.check` (at each chunk's end) or the end of the block; yields the
    :class:`Interrupts`."""
    interrupts = Interrupts()
    hold = threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    if hold:
        signal.signal(signal.SIGINT, interrupts._handle)
    try:
        yield interrupts
    finally:
        if hold:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    interrupts.check()

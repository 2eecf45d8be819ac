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

SIGTERM (``kill PID``, a batch scheduler's stop before its time limit) is held
the same way and raised at the chunk's end as :class:`Terminated`, a
``KeyboardInterrupt``: a run stopped either way writes a checkpoint at that
chunk's end, so ``warpflow resume`` loses nothing.

Only in the main thread, and only where SIGINT has Python's default handler
(SIGTERM: the default action) — a program or a library that installed its
own keeps it, and a signal ignored stays ignored: elsewhere the context does
nothing for that signal and :meth:`Interrupts.check` never raises.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["Interrupts", "Terminated", "between_chunks", "TORN_MESSAGE"]

TORN_MESSAGE = ("was stopped mid-chunk by a second Ctrl-C (or SIGTERM), so its state is not whole; continue from its store's last "
                "checkpoint instead (warpflow resume STORE, or Simulation.from_checkpoint)")


class Terminated(KeyboardInterrupt):
    """A SIGTERM, raised at the end of the chunk it arrived in (exit status 143 from the command line)."""


def _interrupt(signum) -> KeyboardInterrupt:
    return Terminated("SIGTERM") if signum == signal.SIGTERM else KeyboardInterrupt()


class Interrupts:
    """What arrived while a run held SIGINT and SIGTERM.

    Attributes:
        pending: a first signal arrived; :meth:`check` raises it.
        signal: the signal that is pending (or was raised last).
        torn: a second one arrived and was raised at once (mid-chunk).
    """

    def __init__(self):
        self.pending = False
        self.signal = None
        self.torn = False

    def _handle(self, signum, frame):
        if self.pending:
            self.torn = True
            raise _interrupt(signum)
        self.pending = True
        self.signal = signum

    def check(self) -> None:
        """Raise the held ``KeyboardInterrupt`` or :class:`Terminated` (at a chunk boundary)."""
        if self.pending:
            self.pending = False
            raise _interrupt(self.signal)


@contextmanager
def between_chunks():
    """Hold SIGINT and SIGTERM until :meth:`Interrupts.check` (at each chunk's end) or the end of the block;
    yields the :class:`Interrupts`."""
    interrupts = Interrupts()
    held = []
    if threading.current_thread() is threading.main_thread():
        for signum, default in ((signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, signal.SIG_DFL)):
            if signal.getsignal(signum) is default:
                signal.signal(signum, interrupts._handle)
                held.append((signum, default))
    try:
        yield interrupts
    finally:
        for signum, default in held:
            signal.signal(signum, default)
    interrupts.check()

"""Whole chunks of a store written off the run's thread: :class:`ChunkQueue`.

A run's outputs are buffered a chunk at a time (``output.chunk_outputs``
rows, ``collision_chunk_events`` events); storing a full chunk (zarr's
encoding and writes, ~45 ms for the ~30 arrays of a paper scene on this
project's CPU) is handed to one worker thread, so that it overlaps the next
substeps (a Warp launch releases the GIL, and so does the wait for a GPU).

- Order: one worker, jobs in submission order; within a job the arrays are
  written in the writer's order (data first, ``step`` and ``time`` last), so a
  killed process leaves a store as consistent as a synchronous write does.
- After a failure no later job writes anything (a later chunk's rows would
  commit the failed chunk's fill values): the error is raised in the run's
  thread at the next :meth:`ChunkQueue.submit` or :meth:`ChunkQueue.drain`,
  and again at every later one, so that the writer stores nothing more.
- Bounded: at most ``depth`` chunks wait (their rows are copies); a submit
  beyond that waits for the oldest.
- :meth:`ChunkQueue.drain` before anything reads or extends what the jobs
  write: a partial chunk's flush, a checkpoint, the writer's close.
"""

from __future__ import annotations

import collections
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Callable

__all__ = ["ChunkQueue"]


class ChunkQueue:
    """One worker thread storing jobs in order; errors come back to the submitting thread.

    Args:
        depth: the most jobs pending at once (>= 1).
    """

    def __init__(self, depth: int = 2):
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
            raise ValueError(f"depth = {depth!r}: must be an integer >= 1")
        self.depth = depth
        self._pool: ThreadPoolExecutor | None = None
        self._pending: collections.deque[Future] = collections.deque()
        self._failed = False
        self._error: BaseException | None = None

    @property
    def pending(self) -> int:
        """Jobs submitted and not yet collected (running, waiting or done)."""
        return len(self._pending)

    def _run(self, job: Callable[[], None]) -> None:
        if self._failed:
            return  # an earlier job failed: write nothing more (its error is on its way to the run's thread)
        try:
            job()
        except BaseException:
            self._failed = True
            raise

    def _collect(self) -> None:
        future = self._pending.popleft()
        try:
            future.result()
        except BaseException as error:
            self._error = error
            raise

    def _raise_earlier(self) -> None:
        if self._error is not None:
            raise RuntimeError(f"an earlier chunk could not be stored ({self._error!r}): nothing more is written; "
                               "the store keeps what was committed before it") from self._error

    def submit(self, job: Callable[[], None]) -> None:
        """Queue ``job``; first raise the error of a finished job, and wait while ``depth`` jobs are pending."""
        self._raise_earlier()
        while self._pending and (self._pending[0].done() or len(self._pending) >= self.depth):
            self._collect()
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="warpflow-store")
        self._pending.append(self._pool.submit(self._run, job))

    def drain(self) -> None:
        """Wait for every pending job; raises the first error among them (or the one raised before)."""
        self._raise_earlier()
        while self._pending:
            self._collect()

    def close(self) -> None:
        """End the worker thread once its jobs are done (their errors are :meth:`drain`'s to raise, not this)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        self._pending.clear()

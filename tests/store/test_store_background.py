"""Tests of warpflow.store.background: order, the bound on pending chunks, errors back in the run's thread."""

from __future__ import annotations

import threading
import time

import pytest

from warpflow.store.background import ChunkQueue


def test_jobs_run_in_order_on_one_other_thread():
    queue, done, threads = ChunkQueue(depth=3), [], set()
    for k in range(20):
        queue.submit(lambda k=k: (time.sleep(0.001 * (k % 3)), done.append(k), threads.add(threading.get_ident())))
    queue.drain()
    assert done == list(range(20))
    assert len(threads) == 1 and threading.get_ident() not in threads
    assert queue.pending == 0
    queue.close()


def test_no_more_than_depth_jobs_wait():
    queue, release, most = ChunkQueue(depth=2), threading.Event(), []
    queue.submit(release.wait)
    queue.submit(lambda: None)
    most.append(queue.pending)
    threading.Timer(0.05, release.set).start()
    started = time.perf_counter()
    queue.submit(lambda: None)  # waits for the first job: two are pending already
    assert time.perf_counter() - started >= 0.04
    assert queue.pending <= 2 and most == [2]
    queue.drain()
    queue.close()


def test_an_error_comes_back_and_nothing_after_it_runs():
    queue, done = ChunkQueue(depth=4), []

    def failing():
        raise OSError("disk full")

    queue.submit(lambda: done.append(0))
    queue.submit(failing)
    queue.submit(lambda: done.append(2))  # skipped: an earlier job failed
    with pytest.raises(OSError, match="disk full"):
        queue.drain()
    assert done == [0]
    with pytest.raises(RuntimeError, match="earlier chunk could not be stored") as info:
        queue.submit(lambda: done.append(3))
    assert isinstance(info.value.__cause__, OSError)
    with pytest.raises(RuntimeError, match="earlier chunk"):
        queue.drain()
    queue.close()  # ends the thread without raising again
    assert done == [0]


@pytest.mark.parametrize("depth", [0, -1, 1.5, True])
def test_depth_is_checked(depth):
    with pytest.raises(ValueError, match="depth"):
        ChunkQueue(depth=depth)

"""Running a sweep on dask.distributed: :func:`sweep`.

1. The sweep file is parsed and every point's scene built and validated
   (:meth:`SweepSpec.points`): a bad point refuses the sweep before anything runs.
2. The output is created, or continued when it is a warpflow sweep of the same
   sweep (anything else there is refused, never touched); points already done
   are skipped.
3. The points left go to the cluster in batches (:func:`warpflow.sweep.worker.run_points`,
   one point per batch today): a ``LocalCluster`` by default (on the CPU one
   worker process per core, ``threads_per_worker=1``; on a CUDA device one
   worker), or the cluster at ``scheduler`` (its workers must see the output
   path), or a ``distributed.Client`` passed in.
4. As each batch comes back, this process computes each finished point's
   summary (:func:`warpflow.analysis.summary.summary` of its store) and records
   it in the index, marking it ``done`` last; a failed point is recorded with
   its message and the others go on.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from warpflow.sweep.hierarchy import SweepStore, out_refusal, pending
from warpflow.sweep.spec import Point, SweepError, SweepSpec, load_sweep
from warpflow.sweep.worker import PointResult, PointTask, run_points

__all__ = ["sweep", "plan", "SweepReport", "summarize", "summary_keys", "default_workers"]


@dataclass(frozen=True)
class SweepReport:
    """What one call to :func:`sweep` did.

    Attributes:
        path: the sweep's hierarchy.
        points: points in the sweep.
        skipped: points already done before this call.
        done, failed: points of this call that finished / failed.
        failures: ``(point id, label, message)`` of each failed point.
        wall_time: wall seconds of this call.
        workers: the workers of the cluster used (0 when nothing ran).
    """

    path: Path
    points: int
    skipped: int
    done: int
    failed: int
    failures: tuple = ()
    wall_time: float = 0.0
    workers: int = 0
    summary_notes: tuple = field(default=())

    @property
    def complete(self) -> bool:
        return self.skipped + self.done == self.points


def _log():
    from warpflow.log import get_logger

    return get_logger("sweep")


def _float(value: Any) -> float | None:
    if isinstance(value, (bool, np.bool_)):
        return float(value)
    if isinstance(value, (int, float, np.integer, np.floating)):
        return float(value)
    if isinstance(value, np.ndarray) and value.ndim == 0 and np.issubdtype(value.dtype, np.number):
        return float(value)
    return None


def _as_mapping(values: Any) -> Mapping:
    if isinstance(values, Mapping):
        return values
    if dataclasses.is_dataclass(values):
        return {f.name: getattr(values, f.name) for f in dataclasses.fields(values)}
    return vars(values)


def summary_keys() -> tuple[str, ...]:
    """The summary table's keys: :data:`warpflow.analysis.summary.SUMMARY_KEYS` with their ``_err``, and the window."""
    try:
        from warpflow.analysis.summary import ERROR_KEYS, SUMMARY_KEYS
    except ImportError:
        from warpflow.sweep.hierarchy import SUMMARY_KEYS

        return tuple(SUMMARY_KEYS)
    keys = []
    for key in SUMMARY_KEYS:
        keys.append(key)
        if key in ERROR_KEYS:
            keys.append(key + "_err")
    return tuple(keys) + ("averaging_end", "averaging_outputs", "steady_start_index", "steady")


def summarize(store: str | Path) -> tuple[dict[str, float], str, str]:
    """The scalar summary of a run store (:func:`warpflow.analysis.summary.summary`) as floats, a note and the notes.

    A value the run cannot give (None) is NaN; the summary's ``notes`` (key ->
    why) come back as JSON.  Never raises: a summary that cannot be computed
    gives ``({}, "summary not computed: ...", "")``.
    """
    try:
        from warpflow.analysis.summary import summary
    except ImportError as error:
        return {}, f"summary not computed: warpflow.analysis.summary is not available ({error})", ""
    try:
        values = _as_mapping(summary(store))
    except Exception as error:  # noqa: BLE001 - a summary failure is a note, the run is done
        return {}, f"summary not computed: {type(error).__name__}: {' '.join(str(error).split())}", ""
    table = set(summary_keys())
    out = {}
    for key, value in values.items():
        number = math.nan if value is None and key in table else _float(value)
        if number is not None:
            out[str(key)] = number
    notes = values.get("notes")
    return out, "", json.dumps(notes, default=str) if isinstance(notes, Mapping) and notes else ""


def default_workers(device: str | None) -> int:
    """Workers of the default LocalCluster: one per core on the CPU, one on ``cuda:N``, one per GPU on ``cuda``
    (each worker then runs on its own card: :func:`warpflow.sweep.worker.pinned_device`)."""
    if device == "cuda":
        import warp as wp

        from warpflow.log import init_warp

        init_warp()
        return max(1, wp.get_cuda_device_count())
    if device and device.startswith("cuda"):
        return 1
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def plan(sweep_: Any, device: str | None = None) -> tuple[SweepSpec, list[Point]]:
    """The sweep and its points, every scene built and validated; nothing runs."""
    spec = load_sweep(sweep_)
    return spec, spec.points(device)


def _check_device(device: str | None) -> None:
    if device is None or not device.startswith("cuda"):
        return
    import warp as wp

    from warpflow.log import init_warp

    init_warp()
    count = wp.get_cuda_device_count()
    index = int(device[5:]) if device.startswith("cuda:") else 0
    if index >= count:
        raise SweepError(f"device = {device!r}: this machine has {count} CUDA device(s); "
                         "pass a scheduler whose workers have it, or use cpu")


def _client(scheduler: str | None, workers: int | None, device: str | None):
    """A dask client and what closes it: the cluster at ``scheduler``, or a new LocalCluster."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as error:
        raise SweepError("a sweep runs on dask.distributed, which is not installed: pip install 'warpflow[sweep]'") from error
    if scheduler:
        try:
            client = Client(scheduler, timeout=30)
        except (OSError, TimeoutError) as error:
            raise SweepError(f"scheduler = {scheduler!r}: cannot connect ({type(error).__name__}: {error})") from None
        return client, [client]
    n = workers or default_workers(device)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR, worker_dashboard_address=None)
    client = Client(cluster)
    return client, [client, cluster]


def sweep(sweep: Any, out: str | Path | None = None, *, device: str | None = None, scheduler: str | None = None,
          client=None, workers: int | None = None, batch_size: int | None = None, progress: bool = True) -> SweepReport:
    """Run a sweep; points already done in ``out`` are skipped (the module docstring's steps).

    Args:
        sweep: a preset sweep name (``paper-tau-sweep``), a sweep TOML path, a dict or a :class:`SweepSpec`.
        out: the hierarchy's path (default ``runs/<name>.zarr``); an existing one
            is continued only when it is a warpflow sweep of the same sweep.
        device: every point's ``numerics.device`` (default: the scenes').
        scheduler: address of a running dask scheduler (default: a new LocalCluster).
        client: a ``distributed.Client`` to use instead (not closed here).
        workers: workers of the LocalCluster (default: one per core on the CPU, one on CUDA).
        batch_size: points per task handed to a worker's :func:`run_points`
            (default: 1 on the CPU; on CUDA the points left shared evenly over
            the workers, so that each worker runs its share as batched ensembles).
        progress: log a line per finished point (the ``warpflow.sweep`` logger), and
            let a worker's ensemble report its progress every 10 s (:func:`run_points`).

    Returns:
        a :class:`SweepReport`; failed points are in it and in the index, not raised.

    Raises:
        SweepError (a SceneError): a bad sweep file or point, an output that
            is not this sweep, an unknown device or scheduler; nothing has run.
    """
    t0 = time.perf_counter()
    log = _log()
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1):
        raise SweepError(f"batch_size = {batch_size!r}: must be an integer >= 1")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SweepError(f"workers = {workers!r}: must be an integer >= 1")
    spec, points = plan(sweep, device)
    out = Path(out) if out is not None else Path("runs") / f"{spec.name}.zarr"
    if client is None and scheduler is None:
        _check_device(device)
    refusal = out_refusal(out, spec)
    if refusal:
        raise SweepError(refusal)
    todo = pending(out, points)  # of a sweep started before (read only), else None
    if todo == []:
        if progress:
            log.info(f"sweep {spec.name}: all {len(points)} points already done; {out}")
        return SweepReport(out, len(points), len(points), 0, 0, wall_time=time.perf_counter() - t0)
    closers = []
    if client is None:  # before anything is written: a cluster that cannot be had leaves nothing behind
        client, closers = _client(scheduler, workers, device)
    try:
        store = SweepStore.open(out, spec, points)
    except BaseException:
        for thing in closers:
            thing.close()
        raise
    todo = store.not_done(points)
    skipped = len(points) - len(todo)
    if progress:
        log.info(f"sweep {spec.name}: {len(points)} points ({' x '.join(f'{d} {n}' for d, n in zip(spec.dims, spec.shape))}), "
                 f"{skipped} already done, {len(todo)} to run; {out}")
    by_id = {p.id: p for p in points}
    done = failed = 0
    failures, notes = [], []
    try:
        from distributed import as_completed

        n_workers = len(client.scheduler_info().get("workers", {}))
        if batch_size is None:
            on_cuda = any(p.scene.numerics.device.startswith("cuda") for p in todo)
            batch_size = max(1, math.ceil(len(todo) / max(n_workers, 1))) if on_cuda else 1
        batches = [todo[k:k + batch_size] for k in range(0, len(todo), batch_size)]
        futures = {}
        for batch in batches:
            tasks = [PointTask(p.id, p.scene.to_toml(), p.steps, str(store.run_path(p).resolve())) for p in batch]
            future = client.submit(run_points, tasks, device, None, progress, pure=False, retries=0, key=f"warpflow-sweep-{spec.name}-{batch[0].id}-{time.time_ns()}")
            futures[future] = batch
        for future in as_completed(futures):
            batch = futures[future]
            try:
                results = future.result()
            except Exception as error:  # noqa: BLE001 - a lost worker fails its batch, not the sweep
                text = f"the worker failed: {type(error).__name__}: {' '.join(str(error).split())}"
                results = [PointResult(p.id, "failed", text, math.nan) for p in batch]
            for result in results:
                point = by_id[result.id]
                summary, note, summary_notes = summarize(store.run_path(point)) if result.done else ({}, "", "")
                message = result.message + (f"; {note}" if note else "")
                if note:
                    notes.append((point.id, note))
                store.record(point, result.status, message, result.wall_time, result.steps, result.device, summary, summary_notes,
                             result.cpu_time, result.worker)
                if result.done:
                    done += 1
                else:
                    failed += 1
                    failures.append((point.id, point.label(), result.message))
                if progress:
                    left = len(todo) - done - failed
                    log.info(f"{point.id} {result.status} in {result.wall_time:.1f} s ({point.label()}){': ' + message if not result.done or note else ''}; "
                             f"{left} left")
    finally:
        for thing in closers:
            try:
                thing.close()
            except Exception:  # noqa: BLE001 - closing a cluster that already went
                pass
    return SweepReport(out, len(points), skipped, done, failed, tuple(failures), time.perf_counter() - t0, n_workers, tuple(notes))

"""What a dask worker runs: :func:`run_points`, a batch of points.

A batch is the unit handed to a worker.  On the CPU (default) its points run
one after another, each exactly as ``warpflow run`` runs a scene
(``Simulation(scene)``, ``attach(ZarrWriter(store))``, ``run(steps=...)``).  On
CUDA (default) the points that may share one are run as batched ensembles
(:class:`warpflow.ensemble.Ensemble`: many scenes in one launch per substep,
each scene bit-identical to its single run, its store a single run's store);
points that cannot share (another substep count, a disagreeing compile-time
option, :mod:`warpflow.ensemble.agreement`) form their own ensembles, and a
point alone runs alone.  Either way a point's store is bit-identical to a
single run's of the same scene on the same device.

A point that fails (the run stops early, or any exception) is reported in its
result and does not stop the others of its batch.
"""

from __future__ import annotations

import math
import os
import socket
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

__all__ = ["PointTask", "PointResult", "run_points", "run_point", "pinned_device"]


@dataclass(frozen=True)
class PointTask:
    """One point as a worker gets it (plain data: pickled to the worker).

    Attributes:
        id: the point's id (``p0007``).
        scene_toml: its scene, ``numerics.device`` included.
        steps: substeps to run.
        store: the run store's path (inside the sweep's hierarchy).
    """

    id: str
    scene_toml: str
    steps: int
    store: str


@dataclass(frozen=True)
class PointResult:
    """What became of a point.

    Attributes:
        id: the point's id.
        status: ``"done"`` (the run finished and its store is complete) or ``"failed"``.
        message: the run's message, or why it failed (one line).
        wall_time: wall seconds of the point, set-up included.
        steps: substeps run.
        device: the device it ran on.
        cpu_time: CPU seconds of the worker process over the point (all its threads).
        worker: ``host:pid`` of the process that ran it.
    """

    id: str
    status: str
    message: str
    wall_time: float
    steps: int = 0
    device: str = ""
    cpu_time: float = math.nan
    worker: str = ""

    @property
    def done(self) -> bool:
        return self.status == "done"


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split()) or type(error).__name__
    return f"{type(error).__name__}: {text}"


def run_point(task: PointTask, device: str | None = None) -> PointResult:
    """Run one point into its store; never raises for a failure of the run (it is in the result)."""
    from warpflow.scene import Scene
    from warpflow.simulation import Simulation
    from warpflow.store import ZarrWriter

    t0, c0 = time.perf_counter(), time.process_time()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    where = device or ""
    try:
        scene = Scene.from_toml(task.scene_toml)
        if device is not None and device != scene.numerics.device:
            scene = scene.replace(numerics={"device": device})
        where = scene.numerics.device
        sim = Simulation(scene)
        Path(task.store).parent.mkdir(parents=True, exist_ok=True)
        writer = ZarrWriter(task.store, overwrite=True)  # replaces only a warpflow store (an earlier, unfinished try)
        sim.attach(writer)
        try:
            result = sim.run(steps=task.steps, raise_on_failure=False)
        finally:
            writer.close()
    except Exception as error:  # noqa: BLE001 - every failure of a point is recorded, not raised
        last = traceback.extract_tb(error.__traceback__)[-1:] if error.__traceback__ else []
        at = f" (at {Path(last[0].filename).name}:{last[0].lineno})" if last else ""
        return PointResult(task.id, "failed", _one_line(error) + at, time.perf_counter() - t0, 0, str(where),
                           time.process_time() - c0, worker)
    status = "done" if result.success else "failed"
    return PointResult(task.id, status, " ".join(result.message.split()), time.perf_counter() - t0, int(result.steps), str(where),
                       time.process_time() - c0, worker)


def run_points(points: Sequence[PointTask], device: str | None = None, ensemble: bool | None = None,
               progress: bool = False) -> list[PointResult]:
    """Run a worker's batch of points; one result per point, in order.

    Args:
        points: the batch.
        device: overrides each scene's ``numerics.device`` (None: the scene's).
        ensemble: run the points that agree as batched ensembles (True), or one
            after another (False); None (default): ensembles on CUDA, one after
            another on the CPU (where an ensemble is no faster).
        progress: an ensemble reports its simulated time, rate and the wall
            time left every 10 wall seconds (on the worker's stderr, or the
            ``warpflow.progress`` logger where logging is configured); a
            single point reports only when it ends (the sweep's line).
    """
    points = list(points)
    device = pinned_device(device)
    scenes = [_scene_of(task, device) for task in points]
    if ensemble is None:
        ensemble = any(s is not None and s.numerics.device.startswith("cuda") for s in scenes)
    if not ensemble or len(points) < 2:
        return [run_point(task, device) for task in points]
    results: list[PointResult | None] = [None] * len(points)
    for group in _groups(points, scenes):
        if len(group) == 1:
            results[group[0]] = run_point(points[group[0]], device)
        else:
            for index, result in zip(group, _run_ensemble([points[k] for k in group], [scenes[k] for k in group], progress)):
                results[index] = result
    return results


def pinned_device(device: str | None, gpu_count: int | None = None, worker_name=None) -> str | None:
    """The device of this worker: ``"cuda"`` (every GPU of the host) becomes ``cuda:K``, K = the dask
    worker's name modulo the GPU count, so that the workers of a LocalCluster with one worker per GPU
    (the default for ``--device cuda``) each run on their own card; any other device is kept.

    Args:
        device: the sweep's device.
        gpu_count, worker_name: for tests; default: the CUDA device count and the name of the dask
            worker this runs in (none outside a worker: the device is kept).
    """
    if device != "cuda":
        return device
    if worker_name is None:
        try:
            from distributed import get_worker

            worker_name = get_worker().name
        except (ImportError, ValueError):
            return device
    try:
        index = int(worker_name)
    except (TypeError, ValueError):
        return device  # a worker of an external cluster named otherwise: the scene's default card
    if gpu_count is None:
        import warp as wp

        from warpflow.log import init_warp

        init_warp()
        gpu_count = wp.get_cuda_device_count()
    return f"cuda:{index % gpu_count}" if gpu_count > 1 else device


def _scene_of(task: PointTask, device: str | None):
    """The task's scene on ``device``, or None when it does not parse (run_point reports why)."""
    from warpflow.scene import Scene

    try:
        scene = Scene.from_toml(task.scene_toml)
    except Exception:  # noqa: BLE001 - run_point records the failure
        return None
    if device is not None and device != scene.numerics.device:
        try:
            scene = scene.replace(numerics={"device": device})
        except Exception:  # noqa: BLE001
            return None
    return scene


def _groups(points: Sequence[PointTask], scenes) -> list[list[int]]:
    """Indices of the points, grouped so that each group may share one ensemble (first fit, in order)."""
    from warpflow.ensemble.agreement import check_agreement

    groups: list[list[int]] = []
    for k, (task, scene) in enumerate(zip(points, scenes)):
        if scene is None:
            groups.append([k])
            continue
        for group in groups:
            lead = group[0]
            if scenes[lead] is None or points[lead].steps != task.steps:
                continue
            try:
                check_agreement([scenes[lead], scene])
            except Exception:  # noqa: BLE001 - disagreeing scenes go to another group
                continue
            group.append(k)
            break
        else:
            groups.append([k])
    return groups


def _run_ensemble(tasks: Sequence[PointTask], scenes, progress: bool = False) -> list[PointResult]:
    """Agreeing points as one :class:`~warpflow.ensemble.Ensemble`; each point gets the ensemble's wall and CPU
    time divided by the batch size.  An ensemble that cannot be built or run falls back to single runs."""
    from warpflow.ensemble import Ensemble
    from warpflow.store import ZarrWriter

    t0, c0 = time.perf_counter(), time.process_time()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    writers = []
    try:
        ens = Ensemble(scenes)
        for task in tasks:
            Path(task.store).parent.mkdir(parents=True, exist_ok=True)
            writers.append(ZarrWriter(task.store, overwrite=True))
        ens.attach_all(writers)
        try:
            runs = ens.run(steps=tasks[0].steps, raise_on_failure=False, progress=progress)
        finally:
            ens.close()
    except Exception:  # noqa: BLE001 - e.g. a store path that is not a warpflow store: each point alone says why
        for w in writers:
            try:
                w.close()
            except Exception:  # noqa: BLE001
                pass
        return [run_point(task, scene.numerics.device) for task, scene in zip(tasks, scenes)]
    share = len(tasks)
    wall, cpu = (time.perf_counter() - t0) / share, (time.process_time() - c0) / share
    out = []
    for task, scene, result in zip(tasks, scenes, runs):
        status = "done" if result.success else "failed"
        message = " ".join(result.message.split()) + f" (in an ensemble of {share})"
        out.append(PointResult(task.id, status, message, wall, int(result.steps), scene.numerics.device, cpu, worker))
    return out

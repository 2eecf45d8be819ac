"""Batched ensembles: B independent scenes advanced in one set of device arrays, one launch per substep.

One chunk of an ensemble (the order of :mod:`warpflow.simulation`'s run loop,
per scene where a single run has one of a thing)::

    rebuild the Verlet lists of the scenes that flagged a rebuild (their grids, one candidate launch)
    repeat K times (one captured graph): dem_substep over every scene's particles; swap
    read the flags of every scene: a scene that is unstable, overflows its history or has
        a stale list stops there with its single run's message (it is frozen: the
        kernel leaves its particles alone) and the others go on
    collision events: split by scene, in each scene's own indices
    every fluid.update_interval substeps: one layer averaging of all scenes, one batched fluid solve of all,
        one upload of every U and C (warpflow.ensemble.fluid)
    every writer's interval: each scene's writers get that scene's RunView

Each scene's results are bit-identical to its single run on the same device
(``Simulation(scene)``): final state, contact history, force sums, collision
events, fluid profiles and the store a :class:`~warpflow.store.ZarrWriter`
writes (array by array; its checkpoints are in the single-run format,
:mod:`warpflow.ensemble.checkpoints`).  What may differ between scenes and
what must agree: :mod:`warpflow.ensemble.agreement`.
"""

from __future__ import annotations

import math
import time
from typing import Sequence

import numpy as np
import warp as wp

from warpflow import diagnosis
from warpflow.coupling import fluid_struct
from warpflow.ensemble.agreement import check_agreement
from warpflow.ensemble.fluid import EnsembleFluid
from warpflow.ensemble.layout import EnsembleModel
from warpflow.ensemble.neighbours import EnsembleNeighbours
from warpflow.ensemble.records import EnsembleRecords
from warpflow.ensemble.scene_run import SceneRun
from warpflow.interrupts import TORN_MESSAGE, Interrupts, between_chunks
from warpflow.kernels.layout import FLAG_REBUILD, FLAG_SLOTS, FLAG_SLOTS_PARTICLE, FLAG_STALE, FLAG_STALE_PARTICLE, FLAG_UNSTABLE, FLAG_UNSTABLE_PARTICLE
from warpflow.model import Model
from warpflow.records import RunStatus, SimulationError
from warpflow.simulation import RunResult
from warpflow.stepper import Stepper
from warpflow.writers import ProgressBar

__all__ = ["Ensemble", "SceneRun", "EnsembleError"]

_STATE_FIELDS = ("positions", "velocities", "spins", "history", "contact_count", "impulse")


class EnsembleError(SimulationError):
    """Scenes of an ensemble stopped early; ``result`` is the list of every scene's :class:`RunResult`."""


class _Clock:
    """What a :class:`~warpflow.writers.ProgressBar` reads: the ensemble's clock."""

    def __init__(self, ensemble: "Ensemble"):
        self._ensemble = ensemble

    step = property(lambda self: self._ensemble.step)
    target_step = property(lambda self: self._ensemble.target_step)
    dt = property(lambda self: self._ensemble.model.dt)
    time = property(lambda self: self._ensemble.step * self._ensemble.model.dt)


class Ensemble:
    """B independent scenes in one set of device arrays, advanced with one launch per substep.

    Args:
        scenes: the validated scenes; they must agree on the device, the
            precision, every compile-time option and the substep schedule
            (:mod:`warpflow.ensemble.agreement`, checked here: the error names
            the field and both values).
        device: overrides every scene's ``numerics.device``.
        check_stability: the in-kernel instability check (as :class:`~warpflow.simulation.Simulation`).

    Attributes:
        runs: one :class:`SceneRun` per scene (``ensemble[k]`` is ``runs[k]``).
        results: the :class:`~warpflow.simulation.RunResult` of each scene of the last :meth:`run`.
        step: substeps done by the ensemble.
        model: the :class:`~warpflow.ensemble.layout.EnsembleModel` (global index space).
    """

    def __init__(self, scenes: Sequence, device: str | None = None, check_stability: bool = True):
        scenes = list(scenes)
        check_agreement(scenes, device)
        self.scenes = scenes
        models = [Model(scene, device) for scene in scenes]
        self.model = m = EnsembleModel(models)
        self._buffers = (m.state(), m.state())
        self.state = self._buffers[0]
        self.step = 0
        self.target_step = 0
        self.neighbours = EnsembleNeighbours(m)
        self.records = EnsembleRecords(m)
        wet = scenes[0].fluid is not None
        #: the scenes' fluid couplers, their U and C in two device arrays, one averaging launch (None when dry)
        self.fluid = EnsembleFluid(m) if wet else None
        couplers = self.fluid.couplers if wet else [None] * len(models)
        self.runs = [SceneRun(self, s, mm, couplers[s]) for s, mm in enumerate(models)]
        self._fluid_structs = [c.struct if c is not None else fluid_struct(mm) for c, mm in zip(couplers, models)]
        self.scenes_struct = self._scenes_struct()
        self.stepper = Stepper(m, self.neighbours, self.records, self._fluid_structs[0], check_stability, scenes=self.scenes_struct)
        self._replay = m.state() if scenes[0].output.collisions else None
        self._rebuild_due = np.ones(len(scenes), dtype=bool)
        #: during the outputs of a chunk's end: host copies of whole device arrays, read once for every scene's
        #: writers (SceneRun._host); None otherwise
        self._output_cache: dict | None = None
        self._events_pending = 0  # events the last chunk emitted
        self._interrupts = Interrupts()  # of the last run() call: torn when a second Ctrl-C stopped a chunk midway
        self.results: list[RunResult] = []
        self.counters = {"event_regrowths": 0}
        self.timings = {"dem": 0.0, "rebuild": 0.0, "fluid": 0.0, "output": 0.0}

    def _scenes_struct(self):
        m = self.model
        types = m.types
        dev = m.device
        struct = types["Scenes"]()
        self._scene_arrays = {
            "block_scene": wp.array(m.block_scene, dtype=wp.int32, device=dev),
            "block_first": wp.array(m.block_first, dtype=wp.int32, device=dev),
            "block_last": wp.array(m.block_last, dtype=wp.int32, device=dev),
            "constants": wp.array(m.scene_constants, dtype=types["Constants"], device=dev),
            "fluids": wp.array(self._fluid_structs, dtype=types["Fluid"], device=dev),
            "records": wp.array(self.records.scene_structs, dtype=types["Records"], device=dev),
            "active": wp.array(np.ones(len(self.scenes), dtype=np.int32), dtype=wp.int32, device=dev),
        }
        for name, array in self._scene_arrays.items():
            setattr(struct, name, array)
        return struct

    def _refresh_records(self) -> None:
        """The records' arrays changed (event buffer regrown): new per-scene structs, graphs recaptured."""
        m = self.model
        self._scene_arrays["records"] = wp.array(self.records.scene_structs, dtype=m.types["Records"], device=m.device)
        self.scenes_struct.records = self._scene_arrays["records"]
        self.stepper.invalidate()

    # ------------------------------------------------------------------ access
    def __len__(self) -> int:
        return len(self.runs)

    def __getitem__(self, index: int) -> SceneRun:
        return self.runs[index]

    @property
    def time(self) -> float:
        return self.step * self.model.dt

    # ------------------------------------------------------------------ writers
    def attach(self, index: int, writer) -> None:
        """Attach a writer (``warpflow.writers.Writer``) to scene ``index``: it gets that scene's RunView."""
        run = self.runs[index]
        writer.open(run.view)
        run.writers.append(writer)
        run._end_interval()
        if self.step == 0 and hasattr(writer, "checkpoint_due"):
            self._checkpoint([run], final=True)  # as a single run: a store killed before its first checkpoint restarts here

    def attach_all(self, writers: Sequence) -> None:
        """One writer per scene, in order."""
        writers = list(writers)
        if len(writers) != len(self.runs):
            raise ValueError(f"attach_all: {len(writers)} writers for {len(self.runs)} scenes")
        for index, writer in enumerate(writers):
            self.attach(index, writer)

    def close(self) -> None:
        """Close every writer of every scene."""
        for run in self.runs:
            for w in run.writers:
                w.close()

    def _stop_if_interrupted(self) -> None:
        """At a chunk's end: raise a held Ctrl-C or SIGTERM after a checkpoint of every running scene."""
        if self._interrupts.pending:
            self._checkpoint(self._active(), final=True)
            self._interrupts.check()

    def _checkpoint(self, runs: list[SceneRun], final: bool) -> None:
        """Each of ``runs``' writers that keeps checkpoints and wants one now (or at the end) gets its scene's,
        in the single-run format (:mod:`warpflow.ensemble.checkpoints`)."""
        keepers = {run.index: [w for w in run.writers if hasattr(w, "checkpoint_due") and (final or w.checkpoint_due(run.view))]
                   for run in runs}
        due = [run for run in runs if keepers[run.index]]
        if not due:
            return
        from warpflow.ensemble.checkpoints import capture_scenes

        for index, (arrays, attrs) in capture_scenes(self, due).items():
            for w in keepers[index]:
                w.write_checkpoint(self.runs[index].view, arrays, attrs)

    # ------------------------------------------------------------------ pieces of a chunk
    def _active(self) -> list[SceneRun]:
        return [run for run in self.runs if run.active]

    def _rebuild(self) -> None:
        due = [s for s in range(len(self.runs)) if self._rebuild_due[s] and self.runs[s].active]
        if not due:
            return
        t0 = time.perf_counter()
        if self.neighbours.rebuild(self.state.positions, due):
            self.stepper.invalidate()
        self._rebuild_due[due] = False
        self.timings["rebuild"] += time.perf_counter() - t0

    def _chunk_length(self) -> int:
        """As :meth:`Simulation._chunk_length <warpflow.simulation.Simulation._chunk_length>`, over the writers of every running scene."""
        intervals = [w.every_steps for run in self._active() for w in run.writers if w.every_steps]
        if self.scenes[0].fluid is not None:
            intervals.append(self.scenes[0].fluid.update_interval)
        limit = self.scenes[0].numerics.chunk_steps
        g = 0
        for v in intervals:
            g = math.gcd(g, int(v))
        if g == 0:
            return limit
        best = max(k for k in range(1, min(limit, g) + 1) if g % k == 0)
        to_boundary = g - self.step % g
        return min(best, to_boundary) if to_boundary % best else best

    def _copy_state(self, dst, src) -> None:
        for name in _STATE_FIELDS:
            wp.copy(getattr(dst, name), getattr(src, name))

    def _run_chunk(self, count: int) -> np.ndarray:
        """``count`` substeps of every running scene; returns the (B, FLAG_COUNT) flags."""
        parity = 0 if self.state is self._buffers[0] else 1
        # as a single run: a copy of the chunk's first state only where the events may overflow (the last
        # chunk's filled an eighth of the buffer, which grows ahead of need, _take_events)
        backed_up = self._replay is not None and self.records.at_risk(self._events_pending)
        if backed_up:
            self._copy_state(self._replay, self.state)
            images = wp.clone(self.records.images)
        while True:
            self.records.begin_chunk(self.step)
            self.stepper.run(self._buffers, parity, count)
            flags, pending = self.records.read_chunk()  # (B, FLAG_COUNT) flags; one wait on CUDA with events
            self._events_pending = pending
            if pending <= self.records.event_capacity or not backed_up:
                break
            self.records.grow_events(pending)
            self._refresh_records()
            self.records.reset_flags()
            self.counters["event_regrowths"] += 1
            self._copy_state(self.state, self._replay)
            wp.copy(self.records.images, images)
        if count % 2 == 1:
            self.state = self._buffers[1 - parity]
        return flags

    def _take_events(self) -> list[SceneRun]:
        """As :meth:`Simulation._take_events <warpflow.simulation.Simulation._take_events>`: the chunk's events to
        each running scene, the buffer grown ahead of need; an overflow without the chunk's copy (a burst of
        more than 8x the last chunk's events) stops every running scene (returned)."""
        m, pending = self.model, self._events_pending
        if pending > self.records.event_capacity:
            stopped = self._active()
            message = self.records.overflow_message(self.step, pending, self.scenes[0].numerics.chunk_steps, "events of the ensemble")
            for run in stopped:
                run._fail(RunStatus.OVERFLOW, message)
            return stopped
        if pending:
            for run, events in zip(self.runs, self.records.take_scene_events(m.dt, m.layout, count=pending)):
                if run.active and len(events):
                    run._events.append(events)
        if self.records.grow_ahead(pending):
            self._refresh_records()
            self.counters["event_regrowths"] += 1
        return []

    def _local_flags(self, s: int, flags: np.ndarray) -> np.ndarray:
        """Scene s's flags with the particle slots in its own indices (what its single run would report)."""
        local = flags.copy()
        offset = int(self.model.layout.mobile_offset[s])
        for slot in (FLAG_SLOTS_PARTICLE, FLAG_UNSTABLE_PARTICLE, FLAG_STALE_PARTICLE):
            if local[slot] != np.iinfo(np.int32).max:
                local[slot] -= offset
        return local

    def _freeze(self, runs: list[SceneRun]) -> None:
        if not runs:
            return
        active = self._scene_arrays["active"].numpy().copy()
        for run in runs:
            active[run.index] = 0
        self._scene_arrays["active"].assign(active)
        # the kernel no longer writes a frozen scene: both buffers must hold its last state (the other
        # buffer's entries of the running scenes are written before they are read, so all of it may be copied)
        other = self._buffers[1] if self.state is self._buffers[0] else self._buffers[0]
        self._copy_state(other, self.state)

    def _fluid_updates(self, runs: list[SceneRun], per_scene: bool = False) -> list[SceneRun]:
        """Solve the fluid of ``runs`` together; returns those whose solve failed (they are stopped).

        :meth:`EnsembleFluid.update <warpflow.ensemble.fluid.EnsembleFluid.update>`:
        one read of the ensemble's positions and velocities to the host, one
        layer-averaging launch for all scenes, one batched solve of every
        profile (:func:`~warpflow.fluid.batched.solve_fluid_batch`, each
        bit-identical to the scene's own ``solve_fluid``), one upload of
        every U and C, then each scene's profile and counters exactly as
        :meth:`FluidCoupler.update <warpflow.coupling.FluidCoupler.update>`
        sets them.  The shared host time is split evenly between the scenes'
        timings.  ``per_scene=True``: the previous path (one averaging launch
        and two uploads per scene; the same results), for comparison.
        """
        if not runs:
            return []
        t0 = time.perf_counter()
        update = self.fluid.update_per_scene if per_scene else self.fluid.update
        outcomes = update(runs, self.state)
        failed = []
        for run, outcome in zip(runs, outcomes):
            if isinstance(outcome, diagnosis.RECOVERABLE):
                run._fail(*diagnosis.from_exception(run, outcome))
                failed.append(run)
                continue
            if isinstance(outcome, Exception):
                raise outcome
            run.counters["fluid_solves"] += 1
            run.counters["fluid_iterations"] += outcome.iterations
        dt = time.perf_counter() - t0
        for run in runs:
            run.fluid_time += dt / len(runs)
        self.timings["fluid"] += dt
        return failed

    # ------------------------------------------------------------------ run
    def run(self, duration: float | None = None, steps: int | None = None, progress: bool = False,
            raise_on_failure: bool = True) -> list[RunResult]:
        """Advance every scene by ``duration`` seconds or ``steps`` substeps.

        A scene that fails (instability, history overflow, stale list, fluid
        solve) stops at that chunk with the message its single run would give
        (its :class:`SceneRun` is frozen; its writers keep what they wrote);
        the others go on.

        Args:
            duration: simulated seconds (rounded to whole substeps of the shared dt).
            steps: substeps (instead of duration).
            progress: show the progress of simulated time.
            raise_on_failure: raise :class:`EnsembleError` (after the others
                finished) when a scene stopped early.

        Returns:
            One :class:`~warpflow.simulation.RunResult` per scene (also :attr:`results`).
        """
        m = self.model
        if self._interrupts.torn:
            raise RuntimeError(f"this Ensemble {TORN_MESSAGE}")
        if (duration is None) == (steps is None):
            raise ValueError("run() takes exactly one of duration [s] or steps")
        if steps is None:
            if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration >= 0):
                raise ValueError(f"duration = {duration!r}: must be a finite number of seconds >= 0")
            steps = int(round(duration / m.dt))
        if not isinstance(steps, (int, np.integer)) or isinstance(steps, bool) or steps < 0:
            raise ValueError(f"steps = {steps!r}: must be an integer >= 0")
        t_start = time.perf_counter()
        timings0 = dict(self.timings)
        regrowths0, events0 = self.neighbours.regrowths, self.counters["event_regrowths"]
        first = {run.index: run.step for run in self.runs}
        rebuilds0 = self.neighbours.rebuilds.copy()
        fluid0 = {run.index: dict(run.counters) for run in self.runs}
        active_at_start = {run.index for run in self._active()}
        self.target_step = target = self.step + steps
        for run in self._active():
            run.target_step = target
        bar = None
        if progress:
            bar = ProgressBar()
            bar.open(_Clock(self))
        wet = self.scenes[0].fluid is not None
        try:
            with between_chunks() as self._interrupts:
                if wet and self.step == 0:
                    self._freeze(self._fluid_updates([r for r in self._active() if not r.fluid.solved]))
                for run in self._active():
                    run._initial_outputs()
                while self.step < target and self._active():
                    k = min(self._chunk_length(), target - self.step)
                    if m.mobile_count == 0:
                        self.step += k
                    else:
                        self._rebuild()
                        t0 = time.perf_counter()
                        flags = self._run_chunk(k)
                        self.step += k
                        self.timings["dem"] += time.perf_counter() - t0
                        failed = []
                        for run in self._active():
                            f = flags[run.index]
                            run.step = self.step
                            if f[FLAG_UNSTABLE] or f[FLAG_SLOTS] or f[FLAG_STALE]:
                                run._fail(*diagnosis.diagnose(run, self._local_flags(run.index, f), k))
                                failed.append(run)
                        if self.scenes[0].output.collisions:
                            failed += self._take_events()
                        for run in self._active():
                            if flags[run.index][FLAG_REBUILD]:
                                self._rebuild_due[run.index] = True
                        self.records.reset_scene_flags(flags, [run.index for run in failed])
                        self._freeze(failed)
                    for run in self._active():
                        run.step = self.step
                    if wet and self.step % self.scenes[0].fluid.update_interval == 0:
                        self._freeze(self._fluid_updates(self._active()))
                    t0 = time.perf_counter()
                    self._output_cache = {}  # every scene's writers read the same arrays: each read once
                    try:
                        for run in self._active():
                            run._write_outputs()
                    finally:
                        self._output_cache = None
                    self._checkpoint(self._active(), final=False)
                    self.timings["output"] += time.perf_counter() - t0
                    if bar is not None:
                        bar.write(_Clock(self))
                    self._stop_if_interrupted()  # a Ctrl-C or SIGTERM of this chunk: raised now, with the chunk whole
                self._stop_if_interrupted()
        finally:
            if bar is not None:
                bar.close()
            for run in self.runs:
                for w in run.writers:
                    w.flush()
        self._checkpoint([run for run in self._active() if run.index in active_at_start], final=True)
        wall = time.perf_counter() - t_start
        results = []
        for run in self.runs:
            if run.index not in active_at_start:
                status, message = run.status, run.message
            elif run.active:
                status, message = RunStatus.FINISHED, f"ran {run.step - first[run.index]} substeps"
            else:
                status, message = run.status, run.message
            counters0 = fluid0[run.index]
            results.append(RunResult(
                status=status,
                message=message,
                steps=run.step - first[run.index],
                simulated_time=run.time,
                wall_time=wall,
                rebuilds=int(self.neighbours.rebuilds[run.index] - rebuilds0[run.index]),
                candidate_regrowths=self.neighbours.regrowths - regrowths0,
                fluid_solves=run.counters["fluid_solves"] - counters0["fluid_solves"],
                fluid_iterations=run.counters["fluid_iterations"] - counters0["fluid_iterations"],
                timings={k: self.timings[k] - timings0[k] for k in self.timings},
                outputs=tuple(getattr(w, "path", None) for w in run.writers),
                event_regrowths=self.counters["event_regrowths"] - events0,
            ))
        self.results = results
        stopped = [(run, r) for run, r in zip(self.runs, results) if r.status is not RunStatus.FINISHED and run.index in active_at_start]
        if stopped and raise_on_failure:
            names = "; ".join(f"scene {run.index} ({run.scene.name!r}): {r.message}" for run, r in stopped)
            raise EnsembleError(f"{len(stopped)} of {len(self.runs)} scenes stopped early: {names}", results)
        return results

"""The substep kernel variant of a scene and how chunks of it are launched.

:class:`Stepper` builds the fused kernel (:mod:`warpflow.kernels.substep`)
with only what the scene uses compiled in (the contact [choice]s, fluid, drag
law, hindrance, records, the flat wall of ``bed.placement = "flat"``), and runs ``count`` substeps as one
captured graph per (count, parity) — a CUDA graph on GPU, Warp's CPU graph on
CPU — or, on CPU from :data:`AUTO_THREADS_MIN_PARTICLES` particles, as
disjoint particle blocks shared by one thread per core (:class:`CpuTeam`;
bit-identical to one thread: the substep is a gather over double-buffered
state).
"""

from __future__ import annotations

import os
import threading

import warp as wp

from warpflow.kernels.substep import make_step_kernel

__all__ = ["Stepper", "CpuTeam", "AUTO_THREADS_MIN_PARTICLES", "team_size"]

#: numerics.cpu_threads = 0 uses every core from this many particles on
AUTO_THREADS_MIN_PARTICLES = 4096


def team_size(scene, model) -> int:
    """CPU threads for one substep: 1 on CUDA, with collision records, or below the auto threshold."""
    if model.device.is_cuda:
        return 1
    cores = os.cpu_count() or 1
    threads = scene.numerics.cpu_threads or (cores if model.mobile_count >= AUTO_THREADS_MIN_PARTICLES else 1)
    # Warp's CPU atomics are plain read-modify-writes (one thread runs a CPU kernel), so the
    # collision-event counter must not be shared by a team
    if scene.output.collisions:
        threads = 1
    return max(1, min(threads, cores))


class CpuTeam:
    """CPU threads that launch disjoint particle blocks of each substep in parallel.

    Warp calls CPU kernels through ctypes, which releases the GIL; a barrier
    separates the substeps.
    """

    def __init__(self, size: int):
        self.size = size
        self._start = threading.Barrier(size)
        self._step = threading.Barrier(size)
        self._job = None
        self._errors: list = []
        self._threads = [threading.Thread(target=self._worker, args=(t,), daemon=True) for t in range(1, size)]
        for thread in self._threads:
            thread.start()

    def _work(self, index: int) -> None:
        for step in self._job:
            try:
                step[index].launch()
            except Exception as error:  # noqa: BLE001 - reported by the main thread
                self._errors.append(error)
            self._step.wait()

    def _worker(self, index: int) -> None:
        while True:
            self._start.wait()
            if self._job is None:
                return
            self._work(index)

    def run(self, job) -> None:
        self._job = job
        self._start.wait()
        self._work(0)
        if self._errors:
            raise self._errors.pop()


class _NoLaunch:
    """Stands for an empty block range in a CPU team's step."""

    def launch(self) -> None:
        return None


_NO_LAUNCH = _NoLaunch()


class Stepper:
    """Runs chunks of substeps of one scene.

    Args:
        model: the :class:`~warpflow.model.Model` (its ``constants`` struct).
        neighbours: the :class:`~warpflow.neighbours.NeighbourList`.
        records: the :class:`~warpflow.records.Records`.
        fluid: the kernel's ``Fluid`` struct (U, C on the layer centres).
        check_stability: compile the in-kernel instability check.
        scenes: the kernel's ``Scenes`` struct of a batched ensemble
            (:mod:`warpflow.ensemble`), or None for one scene (an empty
            placeholder is passed, never read).
    """

    def __init__(self, model, neighbours, records, fluid, check_stability: bool = True, scenes=None):
        scene = model.scene
        fl = scene.fluid
        self.model = model
        self.neighbours = neighbours
        self.records = records
        self.fluid = fluid
        self.kernel = make_step_kernel(
            model.scalar,
            keep_slip_dashpot=scene.contact.slip_dashpot == "keep",
            interpolated_contact_timing=scene.numerics.contact_timing == "interpolated",
            clamp_tensile=scene.contact.tensile_normal == "clamp",
            with_fluid=fl is not None,
            drag_law=fl.drag_law if fl else "constant",
            hindrance=bool(fl and fl.hindrance_exponent > 0.0 and fl.drag_law != "none"),
            dry_above_surface=bool(fl and fl.above_surface == "dry"),
            record_forces=scene.output.forces,
            record_collisions=scene.output.collisions,
            check_stability=check_stability,
            slot_major=model.slot_major,
            flat_wall=scene.bed.placement == "flat",
            batched=scenes is not None,
            turbulent_fluctuations=bool(fl and fl.turbulent_fluctuations != "none" and fl.drag_law != "none"),
        )
        self.scenes = scenes if scenes is not None else model.types["Scenes"]()
        size = team_size(scene, model)
        self.team = CpuTeam(size) if size > 1 else None
        self._graphs: dict = {}
        self._chunk_steps = scene.numerics.chunk_steps

    def invalidate(self) -> None:
        """Drop the captured graphs (after any struct they captured changed)."""
        self._graphs.clear()

    def _launches(self, states, count: int, ranges, record: bool):
        m = self.model
        out = []
        for k in range(count):
            src, dst = states[k % 2], states[(k + 1) % 2]
            step = []
            for first_block, blocks in ranges:
                if blocks == 0:
                    step.append(_NO_LAUNCH)
                    continue
                step.append(wp.launch(
                    self.kernel,
                    dim=blocks,
                    inputs=[src.buffers, dst.buffers, self.neighbours.struct, m.constants, self.fluid, self.records.struct,
                            self.scenes, first_block, k, count - 1 - k, max(count, self._chunk_steps)],
                    device=m.device,
                    record_cmd=record,
                ))
            out.append(step)
        return out

    def _block_ranges(self, parts: int):
        per = self.model.particles_per_thread
        # an ensemble's blocks lie within one scene each: it counts them (warpflow.ensemble.layout)
        blocks = getattr(self.model, "block_count", None) or (self.model.mobile_count + per - 1) // per
        edges = [round(blocks * t / parts) for t in range(parts + 1)]
        return [(edges[t], edges[t + 1] - edges[t]) for t in range(parts)]

    def run(self, buffers, parity: int, count: int) -> None:
        """``count`` substeps from ``buffers[parity]``; the result is in ``buffers[(parity + count) % 2]``."""
        key = (count, parity)
        states = (buffers[parity], buffers[1 - parity])
        if self.team is not None:
            job = self._graphs.get(key)
            if job is None:
                job = self._launches(states, count, self._block_ranges(self.team.size), record=True)
                self._graphs[key] = job
            self.team.run(job)
            return
        graph = self._graphs.get(key)
        if graph is None:
            with wp.ScopedDevice(self.model.device):
                wp.capture_begin()
                try:
                    self._launches(states, count, self._block_ranges(1), record=False)
                finally:
                    graph = wp.capture_end()
            self._graphs[key] = graph
        wp.capture_launch(graph)

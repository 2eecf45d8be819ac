"""The substep kernel variant of a scene and how chunks of it are launched.

:class:`Stepper` builds the fused kernel (:mod:`warpflow.kernels.substep`)
with only what the scene uses compiled in (the contact [choice]s, fluid, drag
law, hindrance, records, the flat wall of ``bed.placement = "flat"``), and runs ``count`` substeps as one
captured graph per (count, parity) — a CUDA graph on GPU, Warp's CPU graph on
CPU — or, on CPU from :data:`AUTO_THREADS_MIN_PARTICLES` particles, on a
:class:`CpuTeam`: one thread per core, each running the whole chunk over its
own contiguous range of particles (of blocks, in an ensemble) in one launch,
kept in step by native spin waits (:mod:`warpflow.kernels.team`;
bit-identical to one thread: the substep is a gather over double-buffered
state, and the shared counters are native atomics).  The ranges are redrawn
between chunks so that the members take equal time (:meth:`CpuTeam.share`).
On CUDA a scene (or an ensemble) of at most :data:`BLOCK_CHUNK_MAX_PARTICLES`
mobile particles runs each chunk as one launch of resident thread blocks with a
grid barrier between the substeps (:mod:`warpflow.kernels.block`;
bit-identical to a launch per substep).
"""

from __future__ import annotations

import collections
import ctypes
import os
import threading
import time
import weakref

import numpy as np
import warp as wp

from warpflow.kernels.block import MAX_THREADS as BLOCK_MAX_THREADS
from warpflow.kernels.substep import make_step_kernel
from warpflow.kernels.team import DONE, LEFT, PARKED, RECALLED, STARTING, STRIDE, post_chunk, recall_members

__all__ = ["Stepper", "CpuTeam", "AUTO_THREADS_MIN_PARTICLES", "BLOCK_CHUNK_MAX_PARTICLES", "block_chunk_shape", "register_cap", "team_size"]

#: numerics.cpu_threads = 0 uses every core from this many particles on
AUTO_THREADS_MIN_PARTICLES = 4096
#: on CUDA a scene or an ensemble of at most this many mobile particles runs a chunk as one launch of
#: resident blocks, a grid barrier between its substeps (0: never; the result is the same bit for bit either
#: way).  Off until its speed is measured on a GPU (benchmarks/dem_throughput.py --block-chunk)
BLOCK_CHUNK_MAX_PARTICLES = 0
#: that launch's threads per block, and its most blocks (0: the device's SM count, so that all are resident;
#: 1: one block of up to 1024 threads, __syncthreads alone)
BLOCK_CHUNK_THREADS = 128
BLOCK_CHUNK_MAX_BLOCKS = 0
#: CUDA threads per block of a launch per substep (0: Warp's default, 256); fewer spread a small scene's
#: threads over more SMs (the same bits either way)
LAUNCH_BLOCK_DIM = 0
#: CUDA registers a thread of the launch-per-substep kernel may use: None (default) the rule of
#: :func:`register_cap`, 0 the compiler's choice always, N a cap of N always (the same bits either way)
CUDA_MAX_REGISTERS: int | None = None
#: the rule's cap, and the threads an SM holds of the uncapped float64 kernel (102 registers a thread: two blocks
#: of 256); measured on an H100 (benchmarks/RESULTS.md, tenth session): 80 gains 18-37 % from 8e4 to 4e6
#: particles, where the uncapped launch needs more than one wave, and loses 3-4 % below (1e3 to 6e4, and the
#: 64-scene ensemble of 45 469)
CUDA_REGISTER_CAP = 80
UNCAPPED_RESIDENT_THREADS = 512

#: a team's chunks are timed (wall per substep; not a chunk that compiled or captured its launches); every
#: PROBE_EVERY chunks one runs the other way (one thread instead of the team, or the team again), and the next
#: ones run the way whose median of the last PROBE_KEEP is faster by the factor SWITCH_MARGIN (a loaded machine
#: can make the team slower than one thread)
PROBE_EVERY = 64  # 0: never probe (the team runs every chunk)
PROBE_FIRST = 8  # the first probe after this many chunks
PROBE_KEEP = 8
SWITCH_MARGIN = 0.9

#: a team shares a scene's particles in contiguous ranges by a model of a particle's cost, in units of
#: one Verlet candidate's distance test (COST_PARTICLE + candidates + COST_CONTACT x contacts), each
#: member's range scaled by the time its share took (the median over the chunks since the last share)
COST_PARTICLE = 4.0
COST_CONTACT = 12.0
#: the shares are drawn by the model before the first chunk, redrawn after chunks 1, 2, 4 and 8, then every
#: BALANCE_EVERY chunks, unless the slowest member took less than BALANCED x the mean
BALANCE_EVERY = 16
BALANCED = 1.03


def block_chunk_shape(units: int, sm_count: int, threads: int | None = None, max_blocks: int | None = None):
    """(blocks, threads per block) of a chunk launch over ``units`` particle blocks (:mod:`warpflow.kernels.block`).

    At most ``max_blocks`` blocks (:data:`BLOCK_CHUNK_MAX_BLOCKS`; 0: the SM count, so that all are resident at
    once, which the grid barrier needs), each of ``threads`` (:data:`BLOCK_CHUNK_THREADS`) or, where fewer blocks
    than that would need, up to 1024, rounded up to a warp; at least one block.
    """
    threads = BLOCK_CHUNK_THREADS if threads is None else threads
    max_blocks = BLOCK_CHUNK_MAX_BLOCKS if max_blocks is None else max_blocks
    limit = max(1, max_blocks or sm_count)
    blocks = max(1, min(limit, -(-units // threads)))
    per_block = -(-units // blocks)
    return blocks, min(BLOCK_MAX_THREADS, 32 * (-(-per_block // 32)))


def register_cap(model, batched: bool = False) -> int:
    """Registers a thread of the CUDA launch per substep (0: the compiler's choice; :data:`CUDA_MAX_REGISTERS`).

    By default float64 scenes whose mobile particles outnumber the threads the SMs hold of the uncapped kernel
    (:data:`UNCAPPED_RESIDENT_THREADS` a SM) get :data:`CUDA_REGISTER_CAP`: more resident warps hide the loads'
    latency once the launch needs more than one wave; smaller launches run faster uncapped.  Ensembles (their
    batched kernel) stay uncapped by default: the cap slowed the 64-scene one, and none larger was measured.
    """
    if not model.device.is_cuda:
        return 0
    if CUDA_MAX_REGISTERS is not None:
        return CUDA_MAX_REGISTERS
    if model.scalar != wp.float64 or batched:
        return 0  # float32 and the batched kernel under a cap: not measured above one wave
    return CUDA_REGISTER_CAP if model.mobile_count > UNCAPPED_RESIDENT_THREADS * model.device.sm_count else 0


def team_size(scene, model) -> int:
    """CPU threads for one substep: 1 on CUDA or below the auto threshold, else numerics.cpu_threads (0: every core)."""
    if model.device.is_cuda:
        return 1
    cores = os.cpu_count() or 1
    threads = scene.numerics.cpu_threads or (cores if model.mobile_count >= AUTO_THREADS_MIN_PARTICLES else 1)
    return max(1, min(threads, cores))


def solo_is_faster(solo: bool, team_times, solo_times) -> bool:
    """Whether one thread should run a team's next chunks: the medians of the wall per substep, the way that
    runs now kept unless the other is faster by SWITCH_MARGIN."""
    team, one = float(np.median(team_times)), float(np.median(solo_times))
    return one < SWITCH_MARGIN * team if not solo else not team < SWITCH_MARGIN * one


def _os_function(name: str) -> int:
    """The address of an OS function for the team's barrier: ``sched_yield``/``usleep`` of the C library
    (``SwitchToThread`` of kernel32 for ``sched_yield`` on Windows); 0 where there is none."""
    try:
        if os.name == "nt":
            function = ctypes.windll.kernel32.SwitchToThread if name == "sched_yield" else None
        else:
            function = getattr(ctypes.CDLL(None), name)
        return int(ctypes.cast(function, ctypes.c_void_p).value or 0) if function is not None else 0
    except (OSError, AttributeError):
        return 0


class CpuTeam:
    """CPU threads that each run a chunk over their own share of the particles, in step with each other.

    Member 0 is the calling thread; members 1..size-1 are threads of their
    own.  Each launches its member's chunk kernel (``dim = 1``; Warp calls
    CPU kernels through ctypes, which releases the GIL), and the kernels meet
    at a native spin barrier after every substep, the last included, so that
    when the caller's launch returns the whole chunk is written.  The other
    members' kernels do not return: they park and take the next chunk that
    :meth:`run` posts (:mod:`warpflow.kernels.team`), so that no thread waits
    on the OS between chunks; a member's kernel returns only when it was kept
    waiting (its thread is then launched again) or recalled (:meth:`recall`,
    before the structs of its launch change).  A member that fails to launch
    lets the others through the barrier (its arrival line set far ahead), and
    the caller raises its error once no member runs, with the lines reset.

    Each member's share is ``[edges[m], edges[m + 1])`` (particles, or an
    ensemble's blocks), and ``busy[m]`` the ticks it spent on it in the last
    chunk; :meth:`share` moves the edges between chunks.

    Args:
        size: members (threads), >= 2.
        device: the CPU device (of the ``arrive`` lines).
        units: particles (or blocks) to share, evenly at first.
    """

    def __init__(self, size: int, device, units: int):
        self.size = size
        self.device = device
        self.arrive = wp.zeros(size * STRIDE, dtype=wp.int64, device=device)
        self.control = wp.zeros(size * STRIDE, dtype=wp.int64, device=device)  # the chunk, then each member's state
        self._control = self.control.numpy()  # the same memory (CPU)
        self._lines, self._states = self.arrive.numpy(), self._control[::STRIDE]
        self._claimed = wp.zeros(size, dtype=wp.int32, device=device)
        self._claimed_np = self._claimed.numpy()
        self.edges = wp.array([round(units * m / size) for m in range(size + 1)], dtype=wp.int32, device=device)
        self.boundary = wp.zeros(max(units, 1), dtype=wp.int32, device=device)  # one scene: its members' boundary particles
        self.busy = wp.zeros(size, dtype=wp.int64, device=device)
        self._busy_np = self.busy.numpy()
        self._samples = collections.deque(maxlen=BALANCE_EVERY)  # each member's busy ticks in the chunks since the last share
        self.yield_fn = _os_function("sched_yield")
        self.sleep_fn = _os_function("usleep")
        self._go = [threading.Lock() for _ in range(size - 1)]
        for go in self._go:
            go.acquire()
        self._job = None
        self._errors: list = []
        self._threads = [threading.Thread(target=self._worker, args=(m,), daemon=True, name=f"warpflow-team-{m}")
                         for m in range(1, size)]
        for thread in self._threads:
            thread.start()

    def post(self, count: int, parity: int, chunk_length: int):
        """The recorded launch that posts a chunk (``count`` substeps from buffer ``parity``) to the members."""
        return wp.launch(post_chunk, dim=1, inputs=[self.control, self.size, count, parity, chunk_length, self._claimed],
                         device=self.device, record_cmd=True)

    def _fail(self, member: int, error: BaseException) -> None:
        self._errors.append(error)
        self._lines[member * STRIDE] = np.iinfo(np.int64).max // 2  # the others pass every barrier
        if member:
            self._states[member] = LEFT

    def _worker(self, member: int) -> None:
        go = self._go[member - 1]
        while True:
            go.acquire()
            job = self._job
            if job is False:
                return
            try:
                job[member].launch()  # returns once it left or was recalled
            except BaseException as error:  # noqa: BLE001 - raised by the caller
                self._fail(member, error)

    def run(self, job, post) -> None:
        """One chunk: ``post`` (:meth:`post`) describes it, ``job[m]`` is member m's recorded launch.

        A Ctrl-C (or any exception) that lands in here after the chunk was posted first lets the chunk
        finish, every member's share once, then propagates: the state is whole, as after one thread.
        Whether it was posted is read from the team's control line itself (a count kept by the host
        apart from it could be one ahead after an interruption, and the next one would then leave a
        posted chunk unfinished: the members would wait for member 0 for ever).
        """
        self._job = job  # before the post: a member woken after an interruption must launch this job
        posted = self._chunks_posted()
        try:
            post.launch()
            self._wake(job)
            job[0].launch()
        except BaseException as error:  # noqa: BLE001 - raised below
            interrupted = error
            chunk = self._chunks_posted()
            if chunk != posted:
                self._wake(job, spare=True)
                if self._control[DONE] != chunk:
                    try:
                        job[0].launch()
                    except BaseException as again:  # noqa: BLE001
                        self._fail(0, again)
        else:
            interrupted = None
        if self._errors:  # a member could not launch: the chunk is not whole
            self._settle()
            self._lines[:] = 0
            error, self._errors = self._errors[0], []
            raise error
        if interrupted is not None:
            raise interrupted
        self._samples.append(self._busy_np.copy())

    def _chunks_posted(self) -> int:
        return int(self._control[0])

    def _wake(self, job, spare: bool = False) -> None:
        """Launch again, from their threads, the members whose kernels returned (``spare``: a second time
        after an interruption, in case the first was not made; a launch that finds its chunk ran returns)."""
        for m in range(1, self.size):
            if not self._claimed_np[m]:
                self._states[m] = STARTING
                try:
                    self._go[m - 1].release()
                except RuntimeError:
                    pass  # a spare release not yet taken: that one launches it

    def _settle(self) -> None:
        """Wait until every member is parked or has left."""
        while not np.isin(self._states[1:], (PARKED, LEFT)).all():
            time.sleep(1e-4)

    def recall(self) -> None:
        """Send the parked members back to their threads (before the structs of their launches change)."""
        wp.launch(recall_members, dim=1, inputs=[self.control, self.size], device=self.device)
        while (self._states[1:] == RECALLED).any():
            time.sleep(1e-5)

    def share(self, weight: np.ndarray, align: int = 8) -> None:
        """Contiguous shares of equal cost: ``weight`` per unit, scaled in each member's present share by the
        ticks it took (the median over the chunks since the last share, robust to another process's
        preemptions), the edges moved halfway there (no oscillation), on multiples of ``align``."""
        edges = self.edges.numpy()
        counts = np.diff(edges)
        cost = np.asarray(weight, dtype=np.float64)
        took = np.median(self._samples, axis=0) if self._samples else np.zeros(self.size)
        self._samples.clear()
        measured = bool((took > 0).all())
        if measured and took.max() < BALANCED * took.mean():
            return  # balanced enough: the edges stay (noise would only move them about)
        if measured:
            sums = np.add.reduceat(cost, edges[:-1]) if counts.all() else None
            if sums is not None and (sums > 0).all():
                cost = cost * np.repeat(took / sums, counts)
            else:
                measured = False
        total = np.cumsum(cost)
        cuts = np.searchsorted(total, total[-1] * np.arange(1, self.size) / self.size).astype(np.float64)
        if measured:
            cuts = 0.5 * (cuts + edges[1:-1])
        cuts = np.clip(np.round(cuts / align).astype(np.int64) * align, 0, edges[-1])
        edges[1:-1] = np.maximum.accumulate(cuts)

    def close(self) -> None:
        """End the threads (between chunks)."""
        if self._go and self._job is not False:
            self.recall()
            self._job = False
            for go in self._go:
                go.release()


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
        size = team_size(scene, model)
        n = model.mobile_count
        self.block_chunk = model.device.is_cuda and 0 < n <= BLOCK_CHUNK_MAX_PARTICLES
        #: the chunk launch's blocks and threads per block (a multiple of 32), or 0, 0
        self.chunk_blocks, self.block_threads = (
            block_chunk_shape(self._block_count(), model.device.sm_count) if self.block_chunk else (0, 0))
        # the grid barrier's counter (made here: never inside a graph's capture)
        self._arrive = wp.zeros(1, dtype=wp.uint32, device=model.device) if self.block_chunk else None
        self._kernel_options = dict(
            scalar=model.scalar,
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
            side_wall_friction=scene.contact.side_wall_friction > 0.0,
            batched=scenes is not None,
            turbulent_fluctuations=bool(fl and fl.turbulent_fluctuations != "none" and fl.drag_law != "none"),
            spanwise_fluctuations=bool(fl and fl.turbulent_fluctuations != "none" and fl.drag_law != "none"
                                       and fl.fluctuation_spanwise),
        )
        self.kernel = make_step_kernel(**self._kernel_options, team=size > 1, block_chunk=self.block_threads,
                                       cuda_max_registers=register_cap(model, batched=scenes is not None))
        self._solo_kernel = None  # a team's one-thread kernel, built at the first probe (the same bits)
        self._times = {True: collections.deque(maxlen=PROBE_KEEP), False: collections.deque(maxlen=PROBE_KEEP)}
        self._since_probe = 0
        self._probed = False
        self._previous_solo = False
        #: a team's chunks run on one thread now (it was measured faster; warpflow.stepper.PROBE_EVERY)
        self.solo = False
        #: how often the team and one thread took over from each other
        self.switches = 0
        self.scenes = scenes if scenes is not None else model.types["Scenes"]()
        self._graphs: dict = {}
        self._chunk_steps = scene.numerics.chunk_steps
        self._batched = scenes is not None
        # a team member's share: a range of an ensemble's blocks (even), or of one scene's particles (by cost)
        self.team = CpuTeam(size, model.device, self._block_count() if self._batched else model.mobile_count) if size > 1 else None
        if self.team is not None:
            # a stepper dropped mid-program ends its threads; at exit they are daemons (parked ones leave in ~1 ms)
            weakref.finalize(self, self.team.close).atexit = False
        self._chunks = 0  # chunks run by the team

    def invalidate(self) -> None:
        """Drop the captured graphs (after any struct they captured changed), and the team's parked launches."""
        if self.team is not None:
            self.team.recall()
        self._graphs.clear()

    def _launches(self, states, count: int, kernel=None) -> None:
        """The chunk's substeps, one launch each over every block (captured into a graph)."""
        m = self.model
        kernel = kernel or self.kernel
        blocks = self._block_count()
        if blocks == 0:
            return
        block_dim = LAUNCH_BLOCK_DIM if m.device.is_cuda and LAUNCH_BLOCK_DIM > 0 else None
        for k in range(count):
            src, dst = states[k % 2], states[(k + 1) % 2]
            wp.launch(
                kernel,
                dim=blocks,
                inputs=[src.buffers, dst.buffers, self.neighbours.struct, m.constants, self.fluid, self.records.struct,
                        self.scenes, 0, k, count - 1 - k, max(count, self._chunk_steps)],
                device=m.device,
                block_dim=block_dim,
            )

    def _block_launch(self, buffers, parity: int, count: int) -> None:
        """The chunk as one launch of resident blocks (:mod:`warpflow.kernels.block`)."""
        m, t = self.model, self.block_threads
        threads = t * self.chunk_blocks
        wp.launch(self.kernel, dim=threads, block_dim=t,
                  inputs=[buffers[0].buffers, buffers[1].buffers, self.neighbours.struct, m.constants, self.fluid, self.records.struct,
                          self.scenes, self._arrive, parity, count, max(count, self._chunk_steps), self._block_count(), threads],
                  device=m.device)

    def _team_launches(self, buffers) -> list:
        """One recorded launch per team member, for every chunk (``team.control`` says which)."""
        m, team = self.model, self.team
        return [
            wp.launch(
                self.kernel,
                dim=1,
                inputs=[buffers[0].buffers, buffers[1].buffers, self.neighbours.struct, m.constants, self.fluid, self.records.struct,
                        self.scenes, team.edges, team.boundary, team.control, team.arrive, member, team.size,
                        wp.uint64(team.yield_fn), wp.uint64(team.sleep_fn), team.busy],
                device=m.device,
                record_cmd=True,
            )
            for member in range(team.size)
        ]

    def _balance(self, state) -> None:
        """Redraw one scene's shares before chunks 1, 2, 3, 5, 9 and then every BALANCE_EVERY chunks."""
        self._chunks += 1
        if self._batched or (self._chunks not in (1, 2, 3, 5, 9) and self._chunks % BALANCE_EVERY != 1):
            return
        n = self.model.mobile_count
        self.team.share(self.neighbours.candidate_count.numpy()[:n] + COST_PARTICLE
                        + COST_CONTACT * state.contact_count.numpy()[:n].astype(np.float64))

    def _block_count(self) -> int:
        per = self.model.particles_per_thread
        # an ensemble's blocks lie within one scene each: it counts them (warpflow.ensemble.layout)
        return getattr(self.model, "block_count", None) or (self.model.mobile_count + per - 1) // per

    def run(self, buffers, parity: int, count: int) -> None:
        """``count`` substeps from ``buffers[parity]``; the result is in ``buffers[(parity + count) % 2]``."""
        if self.team is None:
            self._graph_run(buffers, parity, count, self.kernel, (count, parity))
            return
        self._since_probe += 1
        probe = PROBE_EVERY > 0 and self._since_probe >= (PROBE_EVERY if self._probed else PROBE_FIRST)
        solo = self.solo != probe  # a probe runs the other way
        if solo:
            if self._solo_kernel is None:
                self._solo_kernel = make_step_kernel(**self._kernel_options)
            if not self._previous_solo:
                self.team.recall()  # its parked members would spin beside the one thread
            t0 = time.perf_counter()
            fresh = self._graph_run(buffers, parity, count, self._solo_kernel, ("solo", count, parity))
        else:
            t0 = time.perf_counter()
            # after one thread's chunks the members start from their threads (slow): not a time of the team
            fresh = self._team_run(buffers, parity, count) or self._previous_solo
        self._previous_solo = solo
        if fresh:  # it compiled or captured: not a time of the way; a probe is made again at the next chunk
            self._since_probe -= probe
            return
        self._times[solo].append((time.perf_counter() - t0) / count)
        if probe:
            self._since_probe = 0
            self._probed = True
            faster_solo = solo_is_faster(self.solo, self._times[False], self._times[True])
            self.switches += faster_solo != self.solo
            self.solo = faster_solo

    def _team_run(self, buffers, parity: int, count: int) -> bool:
        """A chunk on the team; True when its launches were recorded first."""
        key = (count, parity)
        states = (buffers[parity], buffers[1 - parity])
        job, post = self._graphs.get("team"), self._graphs.get(key)
        fresh = job is None or post is None or self._chunks == 0
        if job is None:
            job = self._graphs["team"] = self._team_launches(buffers)
        if post is None:
            post = self._graphs[key] = self.team.post(count, parity, max(count, self._chunk_steps))
        self._balance(states[0])
        self.team.run(job, post)
        return fresh

    def _graph_run(self, buffers, parity: int, count: int, kernel, key) -> bool:
        """A chunk as one captured graph; True when it was captured first."""
        states = (buffers[parity], buffers[1 - parity])
        graph = self._graphs.get(key)
        fresh = graph is None
        if graph is None:
            with wp.ScopedDevice(self.model.device):
                wp.capture_begin()
                try:
                    if self.block_chunk:
                        self._block_launch(buffers, parity, count)
                    else:
                        self._launches(states, count, kernel)
                finally:
                    graph = wp.capture_end()
            self._graphs[key] = graph
        wp.capture_launch(graph)
        return fresh

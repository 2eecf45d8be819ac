"""The batched fluid solve with its grains on a Warp device: :class:`DeviceBatchProblem` (model.md eqs 9-10).

The host Newton solve of :mod:`warpflow.fluid.batched` evaluates the
residual of every scene several times an update; the drag of eq (10) on each
grain and its reaction on the layers are most of that work (numpy passes over
all grains).  Here the grains live on the device (:mod:`warpflow.kernels.fluid_grains`):
one launch an update sets them up (interpolation, hindrance, prefactor, a
stable sort of their layers), and each evaluation is one upload of U, a
launch of a thread per grain share, two launches that sum each layer's
shares in a fixed order, and one read of three per-layer arrays.  The
per-layer residual, the tridiagonal solves and the line search stay those of
:class:`~warpflow.fluid.batch_problem.BatchProblem`.

Numbers: every scene's sums run over its own grains in their order, so a
scene's result does not depend on the other scenes of the batch (an ensemble
scene is bit-identical to its single run on the same device, when both take
this path).  Against the host path the drag differs by round-off (the slip
speed is ``sqrt(w^2 + v^2)``, not ``hypot``; CUDA contracts multiply-adds),
~1e-15 relative, so a run's numbers change at that level, not its physics.

Which runs take it (:data:`GRAIN_PASS`): ``"device"``; ``"newton"`` (the CUDA
default) takes it with the Newton loop on the device too
(:mod:`~warpflow.fluid.device_newton`); on the CPU the host path is as fast
(a compiled CPU pass gained ~10 %, measured) and stays.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from warpflow.fluid.batch_problem import BatchProblem, _where_index, drag_law_constants, ranges
from warpflow.fluid.checks import check_particles
from warpflow.fluid.residual import FluidProblem
from warpflow.kernels import fluid_grains as kernels

__all__ = ["DeviceBatchProblem", "DeviceGrains", "GRAIN_PASS", "clear_pool", "grain_device", "newton_on_device",
           "scalar_problem"]

#: Where the fluid solve runs: None (default) the whole solve on the device of a CUDA run ("newton") and on the
#: host for a CPU run ("host"); "host" always on the host; "device" the grain pass on the run's device and the
#: Newton loop on the host; "newton" the grain pass and the Newton loop (:mod:`warpflow.fluid.device_newton`) on
#: the run's device.  "device" and "newton" take the CPU device too (the tests).
GRAIN_PASS: str | None = None
GRAIN_PASS_OPTIONS = (None, "host", "device", "newton")
#: What None means on a CUDA device.
CUDA_DEFAULT = "newton"


def _pass(device) -> str:
    if GRAIN_PASS not in GRAIN_PASS_OPTIONS:
        raise ValueError(f"warpflow.fluid.device_grains.GRAIN_PASS: None, 'host', 'device' or 'newton', "
                         f"got {GRAIN_PASS!r}")
    if GRAIN_PASS is None:
        return CUDA_DEFAULT if wp.get_device(device).is_cuda else "host"
    return GRAIN_PASS


def grain_device(device):
    """The Warp device of the fluid solve's grain pass for a run on ``device``, or None for the host path."""
    return None if _pass(device) == "host" else wp.get_device(device)


def newton_on_device(device) -> bool:
    """Whether a solve given the grain device ``device`` runs its Newton loop there too (``GRAIN_PASS``)."""
    return _pass(device) == "newton"


class _Buffers:
    """The device arrays (and recorded launches) of a batch of ``count`` scenes, ``grains`` grains and ``slots``
    slots: an ensemble's updates all have the same sizes, so each reuses the last one's (:data:`_POOL`)."""

    def __init__(self, device, grains: int, slots: int, count: int):
        size = max(grains, 1)
        pinned = device.is_cuda
        with wp.ScopedDevice(device):
            self.table = wp.zeros((count, kernels.SCENE_COLUMNS), dtype=wp.float64)
            self.ints = wp.zeros((2, count), dtype=wp.int32)
            self.grains = wp.zeros((3, size), dtype=wp.float64)
            self.scene = wp.zeros(size, dtype=wp.int32)
            self.extended_c = wp.zeros(slots, dtype=wp.float64)
            self.key_lo, self.key_hi = wp.empty(2 * size, dtype=wp.int32), wp.empty(2 * size, dtype=wp.int32)
            self.order_lo, self.order_hi = wp.empty(2 * size, dtype=wp.int32), wp.empty(2 * size, dtype=wp.int32)
            self.slot_lo, self.slot_hi = wp.empty(size, dtype=wp.int32), wp.empty(size, dtype=wp.int32)
            self.weight_lo, self.weight_hi = wp.empty(size, dtype=wp.float64), wp.empty(size, dtype=wp.float64)
            self.factor, self.pair = wp.empty(size, dtype=wp.float64), wp.empty(size, dtype=wp.int32)
            self.touching = wp.zeros(count + 1, dtype=wp.int32)  # per scene, then all
            self.bounds = wp.zeros((4, slots), dtype=wp.int32)
            self.velocity = wp.zeros(slots, dtype=wp.float64)
            self.terms = wp.zeros((5, size), dtype=wp.float64)
            self.partials = wp.zeros((5, slots * kernels.LANES), dtype=wp.float64)
            self.sums = wp.zeros((3, slots), dtype=wp.float64)
            # the host side of each evaluation's two copies (page-locked on CUDA: asynchronous, no staging copy)
            self.host_velocity = wp.zeros(slots, dtype=wp.float64, device="cpu", pinned=pinned)
            self.host_sums = wp.zeros((3, slots), dtype=wp.float64, device="cpu", pinned=pinned)
        self.launches: dict = {}


#: Free buffers by (device, grains, slots, scenes): taken by a DeviceGrains, given back by its release().  A run
#: uses one set at a time; the last set of each size stays here after the run (about 140 bytes a grain) until
#: :func:`clear_pool`.
_POOL: dict = {}
_POOL_DEPTH = 2


def clear_pool() -> None:
    """Free the pooled device buffers of the solves done so far (they are made again when needed), the Newton
    loop's state and graphs too (:func:`warpflow.fluid.device_newton.clear_pool`: its graphs hold grain buffers)."""
    from warpflow.fluid import device_newton

    _POOL.clear()
    device_newton.clear_pool()


class DeviceGrains:
    """The grains of a batch on a device, set up for :meth:`slot_sums` (one :func:`setup_grains` launch and sort).

    Args:
        device: the Warp device.
        problem: the :class:`DeviceBatchProblem` (its layers and faces built).
        particle_y, particle_u, particle_v: each scene's grains (float64 host arrays).

    Attributes:
        touching: (B,) each scene's grains that feel the fluid.
        slots: the extended slots (faces) of the batch.
    """

    def __init__(self, device, problem, particle_y, particle_u, particle_v):
        self.device = device
        params, count = problem.params, problem.count
        raw = np.array([y.size for y in particle_y], dtype=np.int64)
        n = int(raw.sum())
        self.slots = slots = int(problem.face["f"].size)
        self._grain_terms = kernels.grain_terms_kernel(problem.law)
        self._key = (device.alias, n, slots, count)
        free = _POOL.get(self._key)
        buffers = self.buffers = free.pop() if free else _Buffers(device, n, slots, count)
        extended = np.empty(slots)
        extended[problem.ext] = problem.layer["C"]
        extended[problem.face_off] = problem.layer["C"][problem.lay_off]
        table = np.zeros((count, kernels.SCENE_COLUMNS))  # a law's unused constants 0
        table[:, kernels.BED] = [p.bed_y for p in params]
        table[:, kernels.DY] = problem.scene["dy"]
        table[:, kernels.PREFACTOR] = [p.drag_prefactor for p in params]
        table[:, kernels.DENOMINATOR] = [p.periodic_length * p.layer_height * p.width for p in params]
        table[:, kernels.EXPONENT] = [p.hindrance_exponent for p in params]
        for column, values in zip((kernels.LAW_1, kernels.LAW_2, kernels.LAW_3),
                                  drag_law_constants(problem.law, params)):
            table[:, column] = values
        buffers.table.assign(table)
        buffers.touching.zero_()
        buffers.bounds.zero_()
        if n:
            grains = np.empty((3, n))
            grains[0], grains[1], grains[2] = (np.concatenate(a) for a in (particle_y, particle_u, particle_v))
            buffers.grains.assign(grains)
            buffers.scene.assign(np.repeat(np.arange(count, dtype=np.int32), raw))
            buffers.ints.assign(np.stack([problem.layer_count, problem.face_off]).astype(np.int32))
            buffers.extended_c.assign(extended)
            b = buffers
            wp.launch(kernels.setup_grains, dim=n, device=device, inputs=[
                b.grains, b.scene, b.table, b.ints[0], b.ints[1], b.extended_c,
                int(params[0].above_surface == "dry"), slots, b.key_lo, b.key_hi, b.order_lo, b.order_hi,
                b.slot_lo, b.slot_hi, b.weight_lo, b.weight_hi, b.factor, b.pair, b.touching])
            for keys, order, start, end in ((b.key_lo, b.order_lo, b.bounds[0], b.bounds[1]),
                                            (b.key_hi, b.order_hi, b.bounds[2], b.bounds[3])):
                wp.utils.radix_sort_pairs(keys, order, n)  # stable: each slot's grains in their order
                wp.launch(kernels.segment_bounds, dim=n, device=device, inputs=[keys, n, slots, start, end])
        self.count, self.grain_count = count, n
        counts = buffers.touching.numpy().astype(np.int64)
        self.touching = counts[:count]
        self.total = int(counts[count])  # the sorted places of the grains that feel the fluid come first
        self._terms_launches: dict = {}  # the grain shares' launch (this update's grains), recorded once each way

    def release(self) -> None:
        """Give the buffers back to the pool (the solve is done with them); the grains cannot be evaluated after."""
        if self.buffers is not None:
            free = _POOL.setdefault(self._key, [])
            if len(free) < _POOL_DEPTH:
                free.append(self.buffers)
            self.buffers = None

    def evaluation_launches(self, jacobian: bool, every_grain: bool = False) -> list:
        """The recorded launches of one evaluation of the slot sums (``buffers.sums``) at ``buffers.velocity``: the
        law's grain-share kernel (a thread per grain and share that feels the fluid; ``every_grain``: per grain and
        share, the same for every update of these buffers, as a graph needs), kernels.slot_partials (LANES threads
        per slot) and kernels.slot_sums (one)."""
        b, jacobian = self.buffers, bool(jacobian)
        terms = self._terms_launches.get((jacobian, every_grain))
        if terms is None:
            terms = self._terms_launches[jacobian, every_grain] = wp.launch(
                self._grain_terms, dim=2 * (self.grain_count if every_grain else self.total), device=self.device,
                record_cmd=True, inputs=[b.velocity, b.grains, b.slot_lo, b.slot_hi, b.weight_lo, b.weight_hi,
                                         b.factor, b.pair, b.scene, b.table, b.order_lo, b.order_hi, b.touching,
                                         self.count, int(jacobian), b.terms])
        sums = b.launches.get(jacobian)
        if sums is None:  # recorded once per buffers: the same arrays every evaluation of every update
            sums = b.launches[jacobian] = (
                wp.launch(kernels.slot_partials, dim=self.slots * kernels.LANES, device=self.device,
                          record_cmd=True, inputs=[b.terms, b.bounds[0], b.bounds[1], b.bounds[2], b.bounds[3],
                                                   int(jacobian), b.partials]),
                wp.launch(kernels.slot_sums, dim=self.slots, device=self.device, record_cmd=True,
                          inputs=[b.partials, b.sums]))
        return [launch for launch in (terms, *sums) if launch is not None]  # no grain share: no launch (dim 0)

    def slot_sums(self, extended_velocity: np.ndarray, jacobian: bool) -> np.ndarray:
        """(3, slots): per slot sum w F, sum w^2 dF/dU, sum w_lo w_hi dF/dU at the velocity (:meth:`evaluation_launches`).

        The array returned is reused by the next call."""
        b = self.buffers
        b.host_velocity.numpy()[:] = extended_velocity
        wp.copy(b.velocity, b.host_velocity)
        for launch in self.evaluation_launches(jacobian):
            launch.launch()
        wp.copy(b.host_sums, b.sums)
        wp.synchronize_device(self.device)
        return b.host_sums.numpy()


class DeviceBatchProblem(BatchProblem):
    """A :class:`~warpflow.fluid.batch_problem.BatchProblem` whose grains are on a device (:class:`DeviceGrains`).

    Its sub-problems (:meth:`take`) share the grains; an evaluation of one
    computes every scene's slots (the others at U = 0) and keeps its own.
    """

    @classmethod
    def build(cls, params, particle_y, particle_u, particle_v, concentration, source, device=None,
              drag_only: bool = False):
        """As ``BatchProblem.build`` (validated float64 arrays, shared ``drag_law`` and ``above_surface``); the
        grains on ``device``.  Returns ``(problem, {})``: C in [0, 1) (validated) keeps every hindrance finite.
        ``drag_only``: without the faces' stress coefficients (a problem only for :meth:`drag`)."""
        self, S, L, F = cls._build_layers(params, concentration, source, coefficients=not drag_only)
        self.root_ext = self.ext
        self.grains = DeviceGrains(wp.get_device(device), self, particle_y, particle_u, particle_v)
        S["N"] = self.grains.touching
        self._set_particles(S)
        return self, {}

    def release(self) -> None:
        """Give the grains' device buffers back to their pool (the solve is done)."""
        self.grains.release()

    def _set_particles(self, S) -> None:
        self.particle_count = S["N"]
        self.dry_layers = _where_index((S["N"] == 0)[self.lay_scene])

    def take(self, scenes) -> "DeviceBatchProblem":
        scenes = np.asarray(scenes, dtype=np.int64)
        if scenes.size == self.count:
            return self
        M = self.layer_count[scenes]
        lay, face = ranges(self.lay_off[scenes], M), ranges(self.face_off[scenes], M + 1)
        new = DeviceBatchProblem.__new__(DeviceBatchProblem)
        new.params = [self.params[s] for s in scenes]
        new.law, new.grains, new.root_ext = self.law, self.grains, self.root_ext
        S = {k: v[scenes] for k, v in self.scene.items()}
        new._set_layout(S, {k: v[lay] for k, v in self.layer.items()}, {k: v[face] for k, v in self.face.items()},
                        None, self.layers[lay])
        new._set_particles(S)
        return new

    def drag(self, velocity: np.ndarray, with_jacobian: bool):
        """BatchProblem.drag from the device's slot sums: D_j and the bands (diagonal, off-diagonal per layer)."""
        size = velocity.size
        if not self.particle_count.any():  # no grain feels the fluid
            zero = np.zeros(size)
            return zero, (zero, zero)
        slots = self.root_ext[self.layers]
        extended = np.zeros(self.grains.slots)
        extended[slots] = velocity
        sums = self.grains.slot_sums(extended, with_jacobian)
        reaction = -sums[0][slots]
        dry = self.dry_layers
        if dry is not None:
            reaction[dry] = 0.0
        if not with_jacobian:
            return reaction, None
        diagonal, off = -sums[1][slots], -sums[2][slots]
        if dry is not None:
            diagonal[dry] = 0.0
            off[dry] = 0.0
        return reaction, (diagonal, off)



def scalar_problem(params, particle_y, particle_u, particle_v, concentration, source, device) -> FluidProblem:
    """The scalar :class:`~warpflow.fluid.residual.FluidProblem` of ``solve_fluid`` with its drag from a
    one-scene :class:`DeviceBatchProblem`: its arrays are that problem's bit for bit, so a single run's solve
    gives the numbers of the same scene in a batched solve on the device, without the batch's bookkeeping."""
    y, u, v = check_particles(particle_y, particle_u, particle_v)
    empty = np.zeros(0)
    problem = FluidProblem(params, empty, empty, empty, concentration, source)  # checks C and the source
    batch, _ = DeviceBatchProblem.build([params], [y], [u], [v], [problem.concentration], [problem.source], device,
                                        drag_only=True)
    last = params.layer_count - 1

    def drag(velocity, with_jacobian):
        reaction, bands = batch.drag(velocity, with_jacobian)
        if bands is None:
            return reaction, None
        return reaction, (bands[0], bands[1][:last], bands[1][:last])

    problem.drag = drag
    problem.release = batch.release
    return problem

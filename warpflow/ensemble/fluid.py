"""The fluid side of an ensemble: every scene's fluid update in a few launches and copies for all.

One update of the running scenes (:meth:`EnsembleFluid.update`)::

    one read of the ensemble's positions and velocities to the host
    each scene's fixed-point velocity scale from its own grains' largest speed (one numpy pass over all)
    one layer-averaging launch over every scene's grains, one copy of all moments to the host
        (BatchedLayerAverager: each particle into its own scene's layers, with its scene's scales)
    per scene with turbulent fluctuations: its draw (its own random stream, as in its single run)
    one wait; every scene's LayerAverages from one set of numpy operations (views of its layers)
    one batched solve of every profile (solve_fluid_batch; its grains on a CUDA device: device_grains)
    one upload of every scene's U and C (the scenes' arrays are views of two arrays of all layers)
    per scene its FluidProfile, counters and timings (FluidCoupler.finish)

Each piece is bit-identical to the scene's own :meth:`FluidCoupler.update
<warpflow.coupling.FluidCoupler.update>`: the int64 fixed-point sums do not
depend on the order of the additions, the scale of each scene is chosen from
its own grains as the single run chooses it, and the rest is elementwise.
:meth:`EnsembleFluid.update_per_scene` is the previous path (one averaging
launch and two uploads per scene around the same batched solve), kept as
the reference of the tests and benchmarks/fluid_batch.py.
"""

from __future__ import annotations

import math
import time as clock

import numpy as np
import warp as wp

from warpflow.coupling import FluidCoupler, PendingUpdate
from warpflow.fluid.batched import solve_fluid_batch
from warpflow.fluid.device_grains import grain_device
from warpflow.fluid.layers import BatchedLayerAverager, velocity_scale_of

__all__ = ["EnsembleFluid"]


class _Grains:
    """A scene's mobile grains in the current state (device views), what ``FluidCoupler.prepare`` reads."""

    __slots__ = ("positions", "velocities")

    def __init__(self, positions, velocities):
        self.positions, self.velocities = positions, velocities


class EnsembleFluid:
    """The fluid couplers of an ensemble's scenes, with their U and C in two device arrays and one averaging launch.

    Args:
        model: the :class:`~warpflow.ensemble.layout.EnsembleModel` (every scene with a fluid).

    Attributes:
        couplers: one :class:`~warpflow.coupling.FluidCoupler` per scene; its
            ``device_velocity`` and ``device_concentration`` are views of
            :attr:`velocity` and :attr:`concentration` (so the kernel's
            ``Fluid`` structs, built once, stay valid: nothing is reallocated).
        velocity, concentration: U and C of every scene's layers, scene by scene (device).
        layer_offset: (B,) the first layer of scene s in them.
        averager: the :class:`~warpflow.fluid.layers.BatchedLayerAverager` of all scenes' grains.
    """

    def __init__(self, model):
        self.model = model
        lay = model.layout
        counts = np.array([m.layer_count for m in model.models], dtype=np.int64)
        self.layer_counts = counts
        self.layer_offset = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        total = int(counts.sum())
        with wp.ScopedDevice(model.device):
            self.velocity = wp.zeros(total, dtype=model.scalar)
            self.concentration = wp.zeros(total, dtype=model.scalar)
        self._parts = [slice(int(a), int(a + m)) for a, m in zip(self.layer_offset, counts)]
        self.couplers = [FluidCoupler(m, int(lay.mobile_offset[s]), arrays=(self.velocity[p], self.concentration[p]))
                         for s, (m, p) in enumerate(zip(model.models, self._parts))]
        self.averager = BatchedLayerAverager([c.averager for c in self.couplers], lay.mobile_counts)
        self._mobile = [lay.mobile_slice(s) for s in range(lay.scene_count)]

    # ------------------------------------------------------------------ pieces
    def _speeds(self, velocities: np.ndarray, scenes: list[int]) -> list:
        """Each of ``scenes``' largest grain speed (as FluidCoupler.prepare takes it: its grains' velocities in the
        model's precision, ``sqrt(max(u^2 + v^2))``, 0 without grains); the others None."""
        n = self.model.mobile_count
        out = [None] * len(self._mobile)
        if n == 0:
            for s in scenes:
                out[s] = 0.0
            return out
        squares = np.einsum("ij,ij->i", velocities[:n], velocities[:n])
        counts = self.model.layout.mobile_counts
        filled = [s for s in scenes if counts[s] > 0]
        if filled:
            # reduceat over the starts of the scenes that have grains: each segment runs to the next such start,
            # i.e. exactly over the scene's own grains (the scenes between have none)
            nonempty = np.flatnonzero(counts > 0)
            starts = self.model.layout.mobile_offset[nonempty]
            largest = np.sqrt(np.maximum.reduceat(squares, starts))
            where = {int(s): k for k, s in enumerate(nonempty)}
            for s in filled:
                out[s] = float(largest[where[s]])
        for s in scenes:
            if counts[s] == 0:
                out[s] = 0.0
        return out

    def update(self, runs, state) -> list:
        """The fluid update of ``runs`` (running :class:`~warpflow.ensemble.scene_run.SceneRun` of the ensemble):
        one :class:`~warpflow.coupling.FluidProfile` per run, or the exception of a solve that failed (that
        scene's U and C on the device are left as they were, as its single run leaves them)."""
        m = self.model
        t0 = clock.perf_counter()
        positions, velocities = state.positions.numpy(), state.velocities.numpy()
        n = m.mobile_count
        y_all = positions[:n, 1].astype(np.float64)
        u_all, v_all = velocities[:n, 0].astype(np.float64), velocities[:n, 1].astype(np.float64)
        index = [run.index for run in runs]
        speeds = self._speeds(velocities, index)
        if any(not math.isfinite(speeds[s]) for s in index):
            raise ValueError("positions or velocities: contain non-finite values")  # as the scene's LayerAverager
        scales = [None if speed is None else velocity_scale_of(speed) for speed in speeds]
        t1 = clock.perf_counter()
        self.averager.launch(state.positions, state.velocities, scales)
        t2 = clock.perf_counter()
        pending = []
        for run, s in zip(runs, index):  # the turbulent fluctuations' draws, per scene (while the device averages)
            part = self._mobile[s]
            y = y_all[part]
            u, v = run.fluid.grain_velocities(run.time, y, u_all[part], v_all[part])
            pending.append(PendingUpdate(run.time, y, u, v, scales[s]))
        t3 = clock.perf_counter()
        layers = self.averager.collect()
        problems = []
        for update, s in zip(pending, index):
            update.layers = layers[s]
            problems.append(self.couplers[s].problem(update, synchronize=False))
        t4 = clock.perf_counter()
        solutions = solve_fluid_batch(problems, return_exceptions=True, device=grain_device(m.device))
        t5 = clock.perf_counter()
        done = [k for k, solution in enumerate(solutions) if not isinstance(solution, Exception)]
        self._upload([index[k] for k in done], [solutions[k].velocity for k in done],
                     [pending[k].layers.concentration for k in done])
        t6 = clock.perf_counter()
        share = 1.0 / len(runs)
        out = list(solutions)
        for k in done:
            update = pending[k]
            update.transfer = ((t1 - t0) + (t3 - t2) + (t6 - t5)) * share
            update.layers_time = ((t2 - t1) + (t4 - t3)) * share
            out[k] = self.couplers[index[k]].finish(update, solutions[k], (t5 - t4) * share, upload=False)
        return out

    def _upload(self, scenes: list[int], velocities: list, concentrations: list) -> None:
        """U and C of ``scenes`` to the device: one copy of each array (all scenes: the concatenation; some: the
        device arrays read back, those scenes' layers replaced, written back)."""
        if not scenes:
            return
        scalar = self.model.np_scalar
        if scenes == list(range(len(self.couplers))):
            self.velocity.assign(np.concatenate(velocities).astype(scalar))
            self.concentration.assign(np.concatenate(concentrations).astype(scalar))
            return
        u, c = self.velocity.numpy().copy(), self.concentration.numpy().copy()
        for s, velocity, concentration in zip(scenes, velocities, concentrations):
            u[self._parts[s]] = np.asarray(velocity).astype(scalar)
            c[self._parts[s]] = np.asarray(concentration).astype(scalar)
        self.velocity.assign(u)
        self.concentration.assign(c)

    def update_per_scene(self, runs, state) -> list:
        """The previous path, for comparison: per scene ``FluidCoupler.prepare`` (its own averaging launch), one
        wait, per scene ``problem``, one batched solve, per scene ``finish`` (its own two uploads)."""
        t0 = clock.perf_counter()
        host = (state.positions.numpy(), state.velocities.numpy())
        share = (clock.perf_counter() - t0) / len(runs)
        pending = []
        for run in runs:
            part = self._mobile[run.index]
            grains = _Grains(state.positions[part], state.velocities[part])  # device views, own indices
            update = run.fluid.prepare(grains, run.time, host=(host[0][part], host[1][part]))
            update.transfer += share
            pending.append(update)
        wp.synchronize_device(self.model.device)
        problems = [run.fluid.problem(update, synchronize=False) for run, update in zip(runs, pending)]
        t1 = clock.perf_counter()
        solutions = solve_fluid_batch(problems, return_exceptions=True, device=grain_device(self.model.device))
        newton = (clock.perf_counter() - t1) / len(runs)
        return [solution if isinstance(solution, Exception) else run.fluid.finish(update, solution, newton)
                for run, update, solution in zip(runs, pending, solutions)]


"""The global index space of an ensemble and its device-side model.

Global particle indices: every scene's mobile particles first, scene by scene
(scene s at ``mobile_offset[s] .. mobile_offset[s] + N_s - 1``), then every
scene's bed, scene by scene (scene s at ``bed_offset[s] ..``, all
``>= mobile_count``, the total mobile count).  Within one scene the relative
order of indices is its single run's (mobile before bed, each in the same
order), so sorted candidate rows, the pair ordering (lower index first), the
test ``j >= mobile_count`` for a bed partner and the order in which a
particle's forces are summed are exactly the single run's.

:class:`EnsembleModel` stands where the single-scene code takes a
:class:`~warpflow.model.Model` (the records, the stepper): the global counts,
the shared precision, device and slot layout, and the launch-wide constants
(scene 0's, with the global mobile count; the kernel reads each block's
scene's constants from the ``Scenes`` struct), and the block table of the
substep (blocks of particles that never straddle two scenes).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from warpflow.kernels.layout import WALL_PARTNER
from warpflow.model import Model, State

__all__ = ["IndexLayout", "EnsembleModel"]

#: the fields of the kernel's Constants struct copied from a scene's model
_CONSTANT_FIELDS = (
    "length", "radius", "normal_stiffness", "tangential_stiffness", "normal_damping", "tangential_damping", "cohesion",
    "tan_friction", "inverse_mass", "inverse_inertia", "weight", "dry_weight", "dt", "soft_displacement_sq",
    "stale_displacement_sq", "max_overlap", "bed_top", "layer_height", "surface", "drag_prefactor", "drag_coefficient",
    "viscosity", "hindrance_exponent", "side_wall_friction", "particles_per_thread", "mobile_count", "slots",
)


class IndexLayout:
    """Where each scene's particles sit in the global index space.

    Args:
        mobile_counts, bed_counts: per scene.

    Attributes:
        mobile_offset, bed_offset: (B,) first global index of scene s's mobile / bed particles.
        mobile_count, bed_count, total_count: global counts.
        scene_of: (mobile_count,) int32, the scene of each mobile particle.
        point_offset: (B,) first point of scene s in the scene-major grid layout
            (scene 0's mobile and bed, then scene 1's, ...).
        global_of: (total_count,) int32, the global index of each point of that layout.
    """

    def __init__(self, mobile_counts, bed_counts):
        self.mobile_counts = np.asarray(mobile_counts, dtype=np.int64)
        self.bed_counts = np.asarray(bed_counts, dtype=np.int64)
        self.scene_count = len(self.mobile_counts)
        self.mobile_count = int(self.mobile_counts.sum())
        self.bed_count = int(self.bed_counts.sum())
        self.total_count = self.mobile_count + self.bed_count
        if self.total_count >= WALL_PARTNER:
            raise ValueError(f"Ensemble: {self.total_count} particles in all; at most {WALL_PARTNER - 1} fit one index space")
        self.mobile_offset = np.concatenate([[0], np.cumsum(self.mobile_counts)[:-1]]).astype(np.int64)
        self.bed_offset = self.mobile_count + np.concatenate([[0], np.cumsum(self.bed_counts)[:-1]]).astype(np.int64)
        self.scene_of = np.repeat(np.arange(self.scene_count, dtype=np.int32), self.mobile_counts)
        sizes = self.mobile_counts + self.bed_counts
        self.point_offset = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        self.global_of = np.concatenate(
            [np.concatenate([self.mobile_range(s), self.bed_range(s)]) for s in range(self.scene_count)]
        ).astype(np.int32) if self.total_count else np.zeros(0, dtype=np.int32)

    def mobile_range(self, s: int) -> np.ndarray:
        return np.arange(self.mobile_offset[s], self.mobile_offset[s] + self.mobile_counts[s])

    def bed_range(self, s: int) -> np.ndarray:
        return np.arange(self.bed_offset[s], self.bed_offset[s] + self.bed_counts[s])

    def mobile_slice(self, s: int) -> slice:
        a = int(self.mobile_offset[s])
        return slice(a, a + int(self.mobile_counts[s]))

    def bed_slice(self, s: int) -> slice:
        a = int(self.bed_offset[s])
        return slice(a, a + int(self.bed_counts[s]))

    def to_local(self, s: int, index: np.ndarray) -> np.ndarray:
        """Global indices of scene s's particles (or WALL_PARTNER) -> the scene's own indices (mobile, then bed)."""
        return self.to_local_of(s, index)

    def to_local_of(self, scenes, index: np.ndarray) -> np.ndarray:
        """:meth:`to_local` elementwise, each index in its own scene ``scenes[k]`` (or all in one scene)."""
        index, scenes = np.asarray(index, dtype=np.int64), np.asarray(scenes, dtype=np.int64)
        local = np.where(index < self.mobile_count, index - self.mobile_offset[scenes],
                         index - self.bed_offset[scenes] + self.mobile_counts[scenes])
        return np.where(index == WALL_PARTNER, WALL_PARTNER, local)

    def to_global(self, s: int, index: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_local`."""
        index = np.asarray(index, dtype=np.int64)
        n = self.mobile_counts[s]
        wall = index == WALL_PARTNER
        glob = np.where(index < n, index + self.mobile_offset[s], index - n + self.bed_offset[s])
        return np.where(wall, WALL_PARTNER, glob)

    def blocks(self, per_thread: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(scene, first, last) of each block of at most ``per_thread`` mobile particles, no block straddling two scenes.

        A thread of the substep takes one block: on CPU (128 per thread) a scene
        of N particles has ceil(N / 128) blocks, its single run's blocks shifted;
        on CUDA (1 per thread) a block is a particle.
        """
        scene, first, last = [], [], []
        for s in range(self.scene_count):
            a, n = int(self.mobile_offset[s]), int(self.mobile_counts[s])
            starts = np.arange(a, a + n, per_thread)
            scene.append(np.full(len(starts), s))
            first.append(starts)
            last.append(np.minimum(starts + per_thread, a + n))
        as32 = lambda parts: np.concatenate(parts).astype(np.int32) if parts else np.zeros(0, np.int32)  # noqa: E731
        return as32(scene), as32(first), as32(last)


class EnsembleModel:
    """The ensemble's device-side model: what the records and the stepper read from a model.

    Args:
        models: one :class:`~warpflow.model.Model` per scene (same device, precision, slots).

    Attributes:
        models, layout: the scenes' models and the :class:`IndexLayout`.
        scene: scene 0 (its compile-time options and schedule are everyone's).
        constants: the launch-wide Constants (scene 0's with the global mobile count).
        scene_constants: one Constants per scene, each with the global mobile count.
    """

    def __init__(self, models: list[Model]):
        self.models = models
        first = models[0]
        self.scene = first.scene
        self.device = first.device
        self.scalar, self.np_scalar = first.scalar, first.np_scalar
        self.vec2, self.vec3 = first.vec2, first.vec3
        self.types = first.types
        self.slot_type = first.slot_type
        self.slot_major = first.slot_major
        self.particles_per_thread = first.particles_per_thread
        self.slot_capacity = first.slot_capacity
        self.dt = first.dt
        self.layout = lay = IndexLayout([m.mobile_count for m in models], [m.bed_count for m in models])
        self.mobile_count = lay.mobile_count
        self.bed_count = lay.bed_count
        self.total_count = lay.total_count
        self.scene_constants = [self._global_constants(m) for m in models]
        self.constants = self._global_constants(first)
        #: the substep's blocks, each within one scene: (scene, first, last) per block (``Scenes`` struct)
        self.block_scene, self.block_first, self.block_last = lay.blocks(self.particles_per_thread)
        self.block_count = len(self.block_scene)

    def _global_constants(self, model: Model):
        k = self.types["Constants"]()
        for name in _CONSTANT_FIELDS:
            setattr(k, name, getattr(model.constants, name))
        k.mobile_count = self.mobile_count
        return k

    # ------------------------------------------------------------------ slot layout
    def rows(self, flat: np.ndarray, width: int) -> np.ndarray:
        """A flat slot array (history or candidates) as (N, width) rows over all mobile particles."""
        if self.slot_major:
            return flat.reshape(width, self.mobile_count).T
        return flat.reshape(self.mobile_count, width)

    def flat(self, rows: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`rows`."""
        return np.ascontiguousarray(rows.T if self.slot_major else rows).reshape(-1)

    # ------------------------------------------------------------------ states
    def state(self) -> State:
        """A new global state holding every scene's initial conditions."""
        lay = self.layout
        n, total = self.mobile_count, self.total_count
        pos = np.zeros((total, 2))
        vel = np.zeros((total, 2))
        spin = np.zeros(total)
        for s, m in enumerate(self.models):
            scene = m.scene
            mob, bed = lay.mobile_slice(s), lay.bed_slice(s)
            if m.mobile_count:
                pos[mob] = m.mobile_positions0
                vel[mob] = scene.particle_velocities()
                spin[mob] = scene.particle_angular_velocities()
            pos[bed] = m.bed_positions
        slots = self.slot_capacity
        with wp.ScopedDevice(self.device):
            state = State(
                positions=wp.array(pos.astype(self.np_scalar), dtype=self.vec2),
                velocities=wp.array(vel.astype(self.np_scalar), dtype=self.vec2),
                spins=wp.array(spin.astype(self.np_scalar), dtype=self.scalar),
                history=wp.zeros(n * slots, dtype=self.slot_type),
                contact_count=wp.zeros(n, dtype=wp.int32),
                impulse=wp.zeros(n * slots if self.scene.output.collisions else 1, dtype=self.scalar),
            )
        b = self.types["Buffers"]()
        for name in ("positions", "velocities", "spins", "history", "contact_count", "impulse"):
            setattr(b, name, getattr(state, name))
        state.buffers = b
        return state

"""The device records of an ensemble: flags per scene, force records and collision events for all.

Force records and sums are per particle (global rows; a scene's rows are its
slice).  Collision events go to one buffer, tagged with global indices, and
are split by scene and mapped back to each scene's own indices on the host.
Each scene has its own row of flags, so that a scene's rebuilds and failures
are its own; the kernel takes a particle's scene's ``Records`` struct (the
shared arrays, the scene's flag row) from the ``Scenes`` struct.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from warpflow.kernels.layout import FLAG_COUNT, FLAG_INDEX_SLOTS, FLAG_REBUILD, NO_PARTICLE
from warpflow.records import COLLISION_DTYPE, Records

__all__ = ["EnsembleRecords"]


class EnsembleRecords(Records):
    """:class:`~warpflow.records.Records` over the global index space, with one row of flags per scene.

    Args:
        model: the :class:`~warpflow.ensemble.layout.EnsembleModel`.

    Attributes:
        scene_flags: (B, FLAG_COUNT) int32 on the device; row s is scene s's flags.
        scene_structs: the kernel's ``Records`` struct of each scene (shared arrays, its flag row).
    """

    def __init__(self, model, event_capacity: int | None = None):
        self.scene_count = model.layout.scene_count
        with wp.ScopedDevice(model.device):
            self.scene_flags = wp.zeros((self.scene_count, FLAG_COUNT), dtype=wp.int32)
        super().__init__(model, event_capacity)

    def _struct(self):
        struct = super()._struct()
        self.scene_structs = []
        for s in range(self.scene_count):
            r = self.model.types["Records"]()
            for name in ("forces", "force_sums", "contact_stress_sums", "chunk_first_step", "event_count", "event_ints", "event_values", "images"):
                setattr(r, name, getattr(self, name))
            r.flags = self.scene_flags[s]
            self.scene_structs.append(r)
        return struct

    def reset_flags(self) -> None:
        super().reset_flags()
        init = np.zeros((self.scene_count, FLAG_COUNT), dtype=np.int32)
        init[:, list(FLAG_INDEX_SLOTS)] = NO_PARTICLE
        self.scene_flags.assign(init)

    def _flag_array(self):
        return self.scene_flags

    def reset_scene_flags(self, flags: np.ndarray, scenes) -> np.ndarray:
        """Clear the rebuild flag of every scene and all flags of ``scenes`` (failed: frozen); returns the new flags
        (no copy to the device where there is nothing to clear, the common chunk)."""
        if not len(scenes) and not flags[:, FLAG_REBUILD].any():
            return flags
        flags = flags.copy()
        flags[:, FLAG_REBUILD] = 0
        for s in scenes:
            flags[s] = 0
            flags[s, list(FLAG_INDEX_SLOTS)] = NO_PARTICLE
        self.scene_flags.assign(flags.astype(np.int32))
        return flags

    def take_scene_events(self, dt: float, layout, count: int | None = None) -> list[np.ndarray]:
        """The events of the last chunk, one array per scene in the scene's own indices, sorted by (step, i, j)
        (``count``: the event count, already read)."""
        events = self.take_events(dt, count=count)
        if len(events) == 0:
            return [np.zeros(0, dtype=COLLISION_DTYPE) for _ in range(layout.scene_count)]
        scene = layout.scene_of[events["i"]]
        events["i"] = layout.to_local_of(scene, events["i"])
        events["j"] = layout.to_local_of(scene, events["j"])
        # a stable partition by scene: the global order restricted to a scene is its local order, still sorted
        order = np.argsort(scene, kind="stable")
        ends = np.cumsum(np.bincount(scene, minlength=layout.scene_count))
        return np.split(events[order], ends[:-1])

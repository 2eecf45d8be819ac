"""What a run reports: its status, the collision-event record, the force-record rows.

The kernels' side of the contract is :mod:`warpflow.kernels.layout`; this
module gives it names for the host: :class:`RunStatus`, :data:`FORCE_SOURCES`
(the force rows, in order), :data:`COLLISION_DTYPE` (one collision event),
and the error a run ends with, :class:`SimulationError`.
"""

from __future__ import annotations

import enum

import numpy as np

from warpflow.kernels.layout import FORCE_ROW_COUNT, FORCE_ROW_NAMES

__all__ = ["RunStatus", "SimulationError", "FORCE_SOURCES", "COLLISION_DTYPE", "sort_events", "COLLISION_UNITS", "COLLISION_DESCRIPTIONS"]

#: the rows of the per-particle force record, index = row (contacts with
#: particles, contacts with the bed, drag eq (10), gravity eqs (5)-(6))
FORCE_SOURCES: tuple[str, ...] = tuple(FORCE_ROW_NAMES)
assert len(FORCE_SOURCES) == FORCE_ROW_COUNT

#: one collision event, as the simulation hands it to writers and the store keeps it
COLLISION_DTYPE = np.dtype(
    [
        ("step", np.int64),
        ("time", np.float64),
        ("i", np.int32),
        ("j", np.int32),
        ("kind", np.int8),
        ("height", np.float64),
        ("impulse", np.float64),
    ]
)
#: the sort keys of a chunk's events, most significant first: (step, i, j), then the rest in the dtype's order
_EVENT_SORT_KEYS = ("step", "i", "j") + tuple(f for f in COLLISION_DTYPE.names if f not in ("step", "i", "j"))
COLLISION_UNITS = {"step": "1", "time": "s", "i": "1", "j": "1", "kind": "1", "height": "m", "impulse": "N s"}
COLLISION_DESCRIPTIONS = {
    "step": "substep at which the contact was found broken",
    "time": "simulated time of the event, step dt",
    "i": "mobile particle index",
    "j": "partner index (mobile particle, or bed particle >= N for kind 1)",
    "kind": "0 particle-particle, 1 particle-bed",
    "height": "mean centre height of the pair (the particle's for the bed), frame of particles/position",
    "impulse": "normal impulse of the collision",
}


class RunStatus(enum.Enum):
    """How a run ended."""

    FINISHED = "finished"
    UNSTABLE = "unstable"
    OVERFLOW = "overflow"
    FLUID_FAILED = "fluid_failed"


class SimulationError(RuntimeError):
    """A run stopped early; ``result`` holds what was done up to the stop."""

    def __init__(self, message: str, result):
        super().__init__(message)
        self.result = result


def sort_events(events: np.ndarray) -> np.ndarray:
    """Events in a deterministic order whatever the thread order: by (step, i, j), ties (none expected: a pair's
    contact ends once a step) by the other fields in the dtype's order, as ``sort(order=["step", "i", "j"])``
    breaks them; one ``lexsort`` of the fields, ~3x faster than that structured sort."""
    return events[np.lexsort(tuple(events[f] for f in reversed(_EVENT_SORT_KEYS)))]


class Records:
    """The device records of a run: flags, force records and sums, collision events.

    What the scene does not record is a one-element placeholder (the kernel
    variant never touches it).  The collision-event buffer is fixed; an
    overflow is reported by :meth:`take_events` (the run loop grows the buffer
    and replays the chunk).

    Args:
        model: the :class:`~warpflow.model.Model`.
        event_capacity: events one chunk may emit (default max(4096, 8 N)).
    """

    def __init__(self, model, event_capacity: int | None = None):
        import warp as wp

        from warpflow.kernels.layout import FLAG_COUNT

        self.model = model
        scene = model.scene
        self.record_forces = bool(scene.output.forces)
        self.record_collisions = bool(scene.output.collisions)
        n = model.mobile_count
        with wp.ScopedDevice(model.device):
            self.flags = wp.zeros(FLAG_COUNT, dtype=wp.int32)
            shape = (n, FORCE_ROW_COUNT) if self.record_forces else (1, FORCE_ROW_COUNT)
            self.forces = wp.zeros(shape, dtype=model.vec2)
            self.force_sums = wp.zeros(shape, dtype=model.vec2)
            self.contact_stress_sums = wp.zeros(shape[0], dtype=model.vec3)
            self.chunk_first_step = wp.zeros(1, dtype=wp.int64)  # substep of a chunk's first substep
            self.event_count = wp.zeros(1, dtype=wp.int32)
            # periodic images crossed along x by each mobile particle (unwrapped x = x + images L)
            self.images = wp.zeros(max(n, 1), dtype=wp.int32)
        pinned = model.device.is_cuda
        # the chunk's first substep is staged in host memory (pinned on CUDA) and copied, with no allocation
        self._first_step_host = wp.zeros(1, dtype=wp.int64, device="cpu", pinned=pinned)
        self._first_step_staged = self._first_step_host.numpy()
        # on CUDA with collision events, a chunk's flags and event count come back in one wait (read_chunk)
        self.staged_reads = model.device.is_cuda and self.record_collisions
        self._flags_host = wp.zeros(self._flag_array().shape, dtype=wp.int32, device="cpu", pinned=pinned)
        self._count_host = wp.zeros(1, dtype=wp.int32, device="cpu", pinned=pinned)
        if event_capacity is None:
            event_capacity = max(4096, 8 * n) if self.record_collisions else 1
        self._allocate_events(event_capacity)
        self.reset_flags()

    def _allocate_events(self, capacity: int) -> None:
        import warp as wp

        with wp.ScopedDevice(self.model.device):
            self.event_ints = wp.zeros((capacity, 4), dtype=wp.int64)
            self.event_values = wp.zeros((capacity, 2), dtype=self.model.scalar)
        # the staged path's host rows of the events (pinned on CUDA): a chunk's rows come back behind one wait
        pinned = self.model.device.is_cuda
        self._ints_host = wp.zeros((capacity, 4), dtype=wp.int64, device="cpu", pinned=pinned)
        self._values_host = wp.zeros((capacity, 2), dtype=self.model.scalar, device="cpu", pinned=pinned)
        self.struct = self._struct()

    @property
    def event_capacity(self) -> int:
        return int(self.event_ints.shape[0])

    def _struct(self):
        r = self.model.types["Records"]()
        for name in ("flags", "forces", "force_sums", "contact_stress_sums", "chunk_first_step", "event_count", "event_ints", "event_values", "images"):
            setattr(r, name, getattr(self, name))
        return r

    def reset_flags(self) -> None:
        from warpflow.kernels.layout import FLAG_COUNT, FLAG_INDEX_SLOTS, NO_PARTICLE

        init = np.zeros(FLAG_COUNT, dtype=np.int32)
        init[list(FLAG_INDEX_SLOTS)] = NO_PARTICLE
        self.flags.assign(init)

    def clear_rebuild_flag(self, flags: np.ndarray) -> None:
        from warpflow.kernels.layout import FLAG_REBUILD

        flags = flags.copy()
        flags[FLAG_REBUILD] = 0
        self.flags.assign(flags.astype(np.int32))

    def begin_chunk(self, first_step: int) -> None:
        """Set the substep index of the chunk's first substep (collision events only)."""
        if self.record_collisions:
            import warp as wp

            self._first_step_staged[0] = first_step  # the last chunk's copy has run: its flags were read since
            wp.copy(self.chunk_first_step, self._first_step_host)

    def _flag_array(self):
        """The device flags a chunk reads back (a single run's; an ensemble's per-scene rows)."""
        return self.flags

    def read_chunk(self) -> tuple[np.ndarray, int]:
        """A chunk's flags (a host copy) and the events it emitted (:meth:`pending_events`).

        With :attr:`staged_reads` (CUDA, collision events recorded) both are copied into pinned host
        buffers and read after one wait, not two synchronous copies."""
        if not self.staged_reads:
            return self._flag_array().numpy().copy(), self.pending_events()
        import warp as wp

        wp.copy(self._flags_host, self._flag_array())
        wp.copy(self._count_host, self.event_count)
        wp.synchronize_device(self.model.device)
        return self._flags_host.numpy().copy(), int(self._count_host.numpy()[0])

    def pending_events(self) -> int:
        """Events the last chunk emitted (may exceed the capacity: overflow)."""
        return int(self.event_count.numpy()[0]) if self.record_collisions else 0

    def at_risk(self, last_pending: int) -> bool:
        """Whether the next chunk may overflow the event buffer (the last one's events filled an eighth of it):
        it then runs from a copy of its first state, so that an overflow can be replayed."""
        return last_pending * 8 > self.event_capacity

    def grow_ahead(self, pending: int) -> bool:
        """Grow the buffer to 4x a chunk's events once a chunk filled a quarter of it; True when it grew."""
        if pending * 4 <= self.event_capacity:
            return False
        self.grow_events(4 * pending)
        return True

    def overflow_message(self, step: int, pending: int, chunk_steps: int, events: str = "events") -> str:
        """What a run says when a chunk that ran without a copy overflowed the buffer."""
        return (f"collision-event buffer overflow in the chunk ending at step {step}: {pending} {events} > capacity "
                f"{self.event_capacity} after a burst of more than 8x the previous chunk's; the events of this chunk are "
                f"lost and the run stops; run again with a smaller numerics.chunk_steps (now {chunk_steps})")

    def grow_events(self, needed: int) -> None:
        """Reallocate the event buffer for at least ``needed`` events per chunk (drops what it held)."""
        self._allocate_events(max(needed + needed // 2, 2 * self.event_capacity))
        self.event_count.zero_()

    def take_events(self, dt: float, count: int | None = None) -> np.ndarray:
        """The events of the last chunk, sorted by (step, i, j), then cleared (``count``: already read)."""
        count = self.pending_events() if count is None else int(count)
        if count == 0:
            return np.zeros(0, dtype=COLLISION_DTYPE)
        if count > self.event_capacity:
            raise RuntimeError("take_events after an overflow: grow_events and replay the chunk first")
        if self.staged_reads:  # both arrays' rows into the pinned buffers, one wait
            import warp as wp

            wp.copy(self._ints_host[:count], self.event_ints[:count])
            wp.copy(self._values_host[:count], self.event_values[:count])
            wp.synchronize_device(self.model.device)
            ints, values = self._ints_host[:count].numpy(), self._values_host[:count].numpy().astype(np.float64)
        else:  # the chunk's rows only, not the whole buffer
            ints, values = self.event_ints[:count].numpy(), self.event_values[:count].numpy().astype(np.float64)
        self.event_count.zero_()
        events = np.zeros(count, dtype=COLLISION_DTYPE)
        events["step"], events["i"], events["j"], events["kind"] = ints[:, 0], ints[:, 1], ints[:, 2], ints[:, 3]
        events["time"] = events["step"].astype(np.float64) * dt
        events["height"], events["impulse"] = values[:, 0], values[:, 1]
        return sort_events(events)

    def take_force_sums(self) -> np.ndarray:
        """Force sums by source since the last take, (N, 4, 2) [N], then reset."""
        sums = self.force_sums.numpy().astype(np.float64)
        self.force_sums.zero_()
        return sums

    def take_contact_stress_sums(self) -> np.ndarray:
        """Love-Weber contact-stress sums since the last take, (N, 3) [N m], then reset."""
        sums = self.contact_stress_sums.numpy().astype(np.float64)
        self.contact_stress_sums.zero_()
        return sums

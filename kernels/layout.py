"""The host/kernel contract: flag slots, force-record rows, the wall's partner index, slot indexing, the minimum image.

The host (``warpflow.records``, ``warpflow.model``) and every kernel read
these; nothing else defines them.

Flags (int32, set only on events, read by the host once per chunk)::

    FLAG_REBUILD       a particle moved farther than skin/4 since the last build and, at its
                       speed, would pass skin/2 before the end of the next chunk
    FLAG_STALE         ... farther than skin/2 before the last step of a chunk (list invalid)
    FLAG_SLOTS         a particle has more contacts than history slots
    FLAG_UNSTABLE      non-finite state or an overlap beyond the allowed fraction of d
    FLAG_EVENTS        more collision events in a chunk than the event buffer holds
    FLAG_*_PARTICLE    the lowest such particle index
    FLAG_UNSTABLE_STEP the lowest step-in-chunk at which instability was seen
"""

import warp as wp

FLAG_REBUILD = 0
FLAG_STALE = 1
FLAG_SLOTS = 2
FLAG_UNSTABLE = 3
FLAG_SLOTS_PARTICLE = 4
FLAG_UNSTABLE_PARTICLE = 5
FLAG_STALE_PARTICLE = 6
FLAG_UNSTABLE_STEP = 7
FLAG_COUNT = 8
#: "no particle" in the FLAG_*_PARTICLE slots (atomic_min starts from it)
NO_PARTICLE = 2147483647
#: flag slots that hold a particle index or a step, reset to NO_PARTICLE
FLAG_INDEX_SLOTS = (FLAG_SLOTS_PARTICLE, FLAG_UNSTABLE_PARTICLE, FLAG_STALE_PARTICLE, FLAG_UNSTABLE_STEP)

#: the partner index of a contact with the flat wall (``bed.placement = "flat"``) in the contact
#: history and in collision events (kind 1, particle-bed): above every particle index, below NO_PARTICLE
WALL_PARTNER = 2147483646

# rows of the per-particle force record, in this order
FORCE_PARTICLES = 0
FORCE_BED = 1
FORCE_DRAG = 2
FORCE_GRAVITY = 3
FORCE_ROW_COUNT = 4
#: names of the rows above, index = row
FORCE_ROW_NAMES = ("particles", "bed", "drag", "gravity")

# columns of the collision-event records
EVENT_INT_COLUMNS = ("step", "i", "j", "kind")
EVENT_VALUE_COLUMNS = ("height", "impulse")


def make_slot_index(slot_major: bool):
    """Flat index of slot k of particle i among N particles with S slots each.

    Slot-major (k N + i) coalesces on CUDA; particle-major (i S + k) keeps a
    particle's slots in one cache line on CPU.
    """

    @wp.func
    def slot_at(i: int, k: int, count: int, slots: int):
        if wp.static(slot_major):
            return k * count + i
        return i * slots + k

    return slot_at


def make_minimum_image(scalar):
    """``minimum_image(offset, length)``: offset with x brought into [-L/2, L/2] (one period at most).

    Exactly antisymmetric (r - L = -(-r + L) in IEEE arithmetic), which keeps
    the pair forces of both particles bit-identical.
    """
    vec2 = wp.vec2d if scalar == wp.float64 else wp.vec2f

    @wp.func
    def minimum_image(offset: vec2, length: scalar):
        half_length = scalar(0.5) * length
        result = offset
        if offset[0] > half_length:
            result = vec2(offset[0] - length, offset[1])
        elif offset[0] < -half_length:
            result = vec2(offset[0] + length, offset[1])
        return result

    return minimum_image


def make_buffer_pick(buffers_type):
    """``pick(second, first, other)``: ``other`` when ``second`` else ``first``, for a chunk kernel that swaps its
    two state buffers each substep (:mod:`warpflow.kernels.team`, :mod:`warpflow.kernels.block`)."""

    @wp.func
    def pick(second: bool, first: buffers_type, other: buffers_type) -> buffers_type:
        if second:
            return other
        return first

    return pick

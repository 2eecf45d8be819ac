"""Layer averaging of the particles onto the fluid layers, eqs (13)-(14).

The fluid of :mod:`warpflow.fluid` lives on ``layer_count`` layers of height
``layer_height`` stacked on the bed top ``bed_y``; layer ``j`` spans
``[bed_y + j * layer_height, bed_y + (j + 1) * layer_height]``.  Each particle
is a disc of diameter ``d`` (the sphere's cross-section in the slab plane).
For every layer the disc overlaps, :func:`disc_area_below` gives the exact
area of the disc between the layer's two lines (circular segments, not centre
counting); parts of the disc below the bed top or above the surface fall in
no layer and are not counted.

Determinism: the per-layer sums are accumulated in int64 fixed point with
``wp.atomic_add``.  Integer addition is associative, so the sums do not depend
on the order in which threads arrive; repeated launches on one device give
bit-identical results.  Each contribution is rounded once to the nearest
integer, so a layer sum of ``n`` contributions is within ``n / 2`` units of
the exact sum of the float64 contributions.

Layout of the accumulator ``moments`` (shape ``(layer_count, 5)``, int64), per
layer ``j``, all areas in units of ``d**2``:

- ``[j, 0]``: ``round(area_scale * a)``, ``a`` the disc area in the layer [d^2]
- ``[j, 1]``: ``round(momentum_scale * a * u)``
- ``[j, 2]``: ``round(momentum_scale * a * v)``
- ``[j, 3]``: ``round(second_moment_scale * a * u**2)``
- ``[j, 4]``: ``round(second_moment_scale * a * v**2)``

The launcher (:class:`warpflow.fluid.LayerAverager`) passes
``area_scale = 2**40``, ``momentum_scale = 2**40 / u_scale`` and
``second_moment_scale = 2**40 / u_scale**2`` with ``u_scale`` a power of two no
smaller than the largest particle speed, so every contribution is at most
``pi / 4 * 2**40`` in magnitude (no int64 overflow below about 10**7 particles
in one layer) and the scalings by powers of two are exact.

Batched: :func:`batched_layer_kernel` builds the kernel that averages B
scenes in one launch (an ensemble's), each particle into its own scene's
rows of one accumulator, with its scene's bed, layers, diameter and scales;
the per-particle code (:func:`add_particle_moments`) is the single-scene
kernel's.

Laws (``wp.func``) first, then loops (``wp.kernel``); this module imports only
warp.
"""

import warp as wp

#: Number of int64 moments accumulated per layer (area, area*u, area*v,
#: area*u**2, area*v**2).
MOMENT_COUNT = 5


@wp.func
def disc_area_below(line_offset: wp.float64) -> wp.float64:
    """Area of a unit-diameter disc below a horizontal line.

    Args:
        line_offset: height of the line above the disc centre, in units of the
            diameter [d]; clamped to ``[-1/2, 1/2]``.

    Returns:
        The area of the disc below the line [d^2]: 0 for a line under the
        disc, ``pi / 4`` for a line over it.  With ``t`` the offset and
        ``r = 1/2``: ``r**2 * acos(-t / r) + t * sqrt((r - t) (r + t))``;
        accurate to a few ulps of d^2 for every offset (the two terms cancel
        near tangency, but each is accurate there).
    """
    half = wp.float64(0.5)
    t = wp.clamp(line_offset, -half, half)
    quarter = wp.float64(0.25)
    # (1/2 - t)(1/2 + t) rather than 1/4 - t^2: exact factors near tangency,
    # where the difference would lose half the digits of the chord.
    return quarter * wp.acos(wp.float64(-2.0) * t) + t * wp.sqrt((half - t) * (half + t))


@wp.func
def to_fixed_point(value: wp.float64) -> wp.int64:
    """Round a float64 to the nearest int64 (halves away from zero)."""
    return wp.int64(wp.round(value))


@wp.func
def add_particle_moments(
    centre_y: wp.float64,
    u: wp.float64,
    v: wp.float64,
    bed_y: wp.float64,
    layer_height: wp.float64,
    layer_count: int,
    diameter: wp.float64,
    area_scale: wp.float64,
    momentum_scale: wp.float64,
    second_moment_scale: wp.float64,
    moments: wp.array2d(dtype=wp.int64),
    first_row: int,
):
    """Add one particle's disc area and velocity moments to the layers it cuts: rows
    ``first_row + j`` of ``moments`` for its layers ``j`` (the arguments of :func:`accumulate_layer_moments`)."""
    if not wp.isfinite(centre_y):
        return  # the launcher's speed reduction reports non-finite input
    half = wp.float64(0.5)
    # Layer range touched by the disc, clamped in floating point first so that
    # far-away particles cannot overflow the integer conversion.
    last_layer = wp.float64(layer_count - 1)
    first_f = wp.floor((centre_y - half * diameter - bed_y) / layer_height)
    last_f = wp.floor((centre_y + half * diameter - bed_y) / layer_height)
    if last_f < wp.float64(0.0) or first_f > last_layer:
        return
    first = int(wp.clamp(first_f, wp.float64(0.0), last_layer))
    last = int(wp.clamp(last_f, wp.float64(0.0), last_layer))
    # Faces are computed as bed_y + k * dy in every layer, so that the area
    # above one layer's top line and below the next layer's bottom line are
    # the same float and the layer areas telescope.
    below = disc_area_below((bed_y + wp.float64(first) * layer_height - centre_y) / diameter)
    for j in range(first, last + 1):
        above = disc_area_below((bed_y + wp.float64(j + 1) * layer_height - centre_y) / diameter)
        area = above - below
        below = above
        row = first_row + j
        wp.atomic_add(moments, row, 0, to_fixed_point(area_scale * area))
        wp.atomic_add(moments, row, 1, to_fixed_point(momentum_scale * area * u))
        wp.atomic_add(moments, row, 2, to_fixed_point(momentum_scale * area * v))
        wp.atomic_add(moments, row, 3, to_fixed_point(second_moment_scale * area * u * u))
        wp.atomic_add(moments, row, 4, to_fixed_point(second_moment_scale * area * v * v))


@wp.kernel(enable_backward=False)
def accumulate_layer_moments(
    positions: wp.array(dtype=wp.vec2d),
    velocities: wp.array(dtype=wp.vec2d),
    particle_count: int,
    bed_y: wp.float64,
    layer_height: wp.float64,
    layer_count: int,
    diameter: wp.float64,
    area_scale: wp.float64,
    momentum_scale: wp.float64,
    second_moment_scale: wp.float64,
    moments: wp.array2d(dtype=wp.int64),
):
    """Add each particle's disc area and velocity moments to the layers it cuts.

    One thread per particle.  ``moments`` must be zeroed before the launch.

    Args:
        positions: particle centres (x, y) [m], shape (>= particle_count,).
        velocities: particle velocities (u, v) [m/s], same shape.
        particle_count: number of particles to average.
        bed_y: bed top y_b [m].
        layer_height: layer height dy = h / layer_count [m].
        layer_count: number of layers M.
        diameter: particle diameter d [m].
        area_scale: fixed-point units per d^2 of area.
        momentum_scale: fixed-point units per d^2 * (m/s) of area * velocity.
        second_moment_scale: fixed-point units per d^2 * (m/s)^2.
        moments: int64 accumulator, shape (layer_count, 5), see module doc.
    """
    tid = wp.tid()
    if tid >= particle_count:
        return
    centre = positions[tid]
    velocity = velocities[tid]
    add_particle_moments(centre[1], velocity[0], velocity[1], bed_y, layer_height, layer_count, diameter, area_scale,
                         momentum_scale, second_moment_scale, moments, 0)


_BATCHED = {}


def batched_layer_kernel(vec2):
    """The batched averaging kernel for particle arrays of ``vec2`` (``wp.vec2d`` or ``wp.vec2f``), built once per type."""
    if vec2 in _BATCHED:
        return _BATCHED[vec2]

    @wp.kernel(enable_backward=False, module="unique")
    def accumulate_layer_moments_batched(
        positions: wp.array(dtype=vec2),
        velocities: wp.array(dtype=vec2),
        particle_count: int,
        scene_of: wp.array(dtype=wp.int32),
        first_layer: wp.array(dtype=wp.int32),
        layer_count: wp.array(dtype=wp.int32),
        geometry: wp.array2d(dtype=wp.float64),
        scales: wp.array2d(dtype=wp.float64),
        area_scale: wp.float64,
        moments: wp.array2d(dtype=wp.int64),
    ):
        """:func:`accumulate_layer_moments` of B scenes in one launch, each particle into its scene's layers.

        One thread per particle of every scene (an ensemble's mobile particles,
        scene by scene).  Particle ``i`` belongs to scene ``s = scene_of[i]``,
        whose layers are rows ``first_layer[s] .. first_layer[s] + layer_count[s] - 1``
        of ``moments`` (zeroed before the launch).  The integer sums do not depend
        on the order of the threads, so each scene's rows are bit for bit what
        :func:`accumulate_layer_moments` gives over that scene's particles alone
        with the same scales.

        Args:
            positions, velocities: ``wp.vec2d`` or ``wp.vec2f`` (converted to float64, exactly) [m], [m/s].
            particle_count: particles of all scenes.
            scene_of: (particle_count,) the scene of each particle.
            first_layer, layer_count: (B,) each scene's first row in ``moments`` and its layer count M.
            geometry: (B, 3) each scene's bed top y_b [m], layer height dy [m] and diameter d [m].
            scales: (B, 2) each scene's momentum and second-moment scales; a scene with
                momentum scale 0 is skipped (not averaged in this launch).
            area_scale: fixed-point units per d^2 of area (the same for all).
            moments: int64 accumulator, (sum of layer counts, 5).
        """
        tid = wp.tid()
        if tid >= particle_count:
            return
        s = scene_of[tid]
        momentum_scale = scales[s, 0]
        if momentum_scale == wp.float64(0.0):
            return
        centre = positions[tid]
        velocity = velocities[tid]
        add_particle_moments(wp.float64(centre[1]), wp.float64(velocity[0]), wp.float64(velocity[1]), geometry[s, 0],
                             geometry[s, 1], layer_count[s], geometry[s, 2], area_scale, momentum_scale, scales[s, 1],
                             moments, first_layer[s])

    _BATCHED[vec2] = accumulate_layer_moments_batched
    return accumulate_layer_moments_batched


@wp.kernel(enable_backward=False)
def max_particle_speed(
    positions: wp.array(dtype=wp.vec2d),
    velocities: wp.array(dtype=wp.vec2d),
    particle_count: int,
    speed_max: wp.array(dtype=wp.float64),
):
    """Largest particle speed max |(u, v)| [m/s] into ``speed_max[0]``.

    A particle with a non-finite position or velocity counts as speed +inf,
    so that the launcher can report it.  ``speed_max`` must be zeroed before
    the launch; float max is order independent, so the result is
    deterministic.
    """
    tid = wp.tid()
    if tid >= particle_count:
        return
    velocity = velocities[tid]
    speed = wp.length(velocity)
    if not (wp.isfinite(speed) and wp.isfinite(positions[tid][1])):
        speed = wp.float64(wp.inf)
    wp.atomic_max(speed_max, 0, speed)

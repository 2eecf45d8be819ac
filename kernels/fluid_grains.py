"""The grains' part of the fluid residual on the device: the drag reaction D_j and its Jacobian bands (eqs 9-10).

The host Newton solve (:mod:`warpflow.fluid.batched`) evaluates the fluid's
residual many times an update; its per-grain part, the drag of eq (10) at
the interpolated U and its reaction deposited on the two layers of the
interpolation, is what these kernels compute for every grain of every scene
of a batch, so that only per-layer arrays cross to the host.

- :func:`setup_grains`, once an update: each grain's interpolation slots and
  weights (``warpflow.fluid.interpolation.interpolation_weights``), its
  hindrance and prefactor (eq 10), and its sort keys, the "extended" slots of
  its two layers (a scene's slot ``face_off`` is its bed wall, ``face_off + 1
  + j`` its layer j; grains that feel no fluid get the sentinel ``slots``).
- :func:`segment_bounds`: after a stable sort of the keys, each slot's range.
- every evaluation, :func:`grain_terms_kernel`'s (a thread per grain and layer share),
  :func:`slot_partials` (``LANES`` threads per slot) and :func:`slot_sums` (a
  thread per slot): the sum, in a fixed order over the grains' order, of
  ``w_lo F`` of the grains whose lower layer is the slot and ``w_hi F`` of
  those whose upper layer is it, and the same for the Jacobian (``w^2
  dF/dU``, and ``w_lo w_hi dF/dU`` of the grains spanning two layers).  No
  atomics: the sums do not depend on the launch, and a scene's sums do not
  depend on the other scenes of the batch.

The drag law is chosen when the grain-share kernel is built
(:func:`grain_terms_kernel`, one per law of :data:`warpflow.kernels.drag.DRAG_LAWS`):
``g = C_D |w|`` and ``s dg/ds`` as ``warpflow.fluid.batch_problem``'s, with the
law's per-scene constants (``warpflow.fluid.batch_problem.drag_law_constants``)
in the table's columns LAW_1 ... LAW_3.
"""

import warp as wp


@wp.func
def cell_weights(y: wp.float64, bed: wp.float64, dy: wp.float64, count: int, dry: int) -> wp.vec4d:
    """(j_lo, w_lo, j_hi, w_hi) of the interpolation to height y (j as float64; both weights 0 without fluid)."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    position = (y - bed) / dy - wp.float64(0.5)
    last = count - 1
    j_lo = int(wp.floor(wp.clamp(position, wp.float64(-1.0), wp.float64(last))))
    w_hi = wp.clamp(position - wp.float64(j_lo), zero, one)
    w_lo = one - w_hi
    j_hi = j_lo + 1
    if j_lo < 0:
        w_hi = wp.clamp(wp.float64(2.0) * (position + wp.float64(0.5)), zero, one)
        w_lo = one - w_hi
    if j_lo >= last:
        j_lo = last
        j_hi = last
        w_lo = one
        w_hi = zero
    no_fluid = y < bed or not wp.isfinite(y)
    if dry != 0 and y > bed + wp.float64(count) * dy:
        no_fluid = True
    if no_fluid:
        w_lo = zero
        w_hi = zero
    return wp.vec4d(wp.float64(j_lo), w_lo, wp.float64(j_hi), w_hi)


#: columns of the per-scene table of :func:`setup_grains` and :func:`slot_sums` (float64)
BED, DY, PREFACTOR, DENOMINATOR, EXPONENT, LAW_1, LAW_2, LAW_3 = 0, 1, 2, 3, 4, 5, 6, 7
SCENE_COLUMNS = 8


@wp.kernel
def setup_grains(grains: wp.array2d(dtype=wp.float64), grain_scene: wp.array(dtype=wp.int32),
                 table: wp.array2d(dtype=wp.float64), layer_count: wp.array(dtype=wp.int32),
                 face_off: wp.array(dtype=wp.int32), extended_c: wp.array(dtype=wp.float64), dry: int, slots: int,
                 key_lo: wp.array(dtype=wp.int32), key_hi: wp.array(dtype=wp.int32),
                 order_lo: wp.array(dtype=wp.int32), order_hi: wp.array(dtype=wp.int32),
                 slot_lo: wp.array(dtype=wp.int32), slot_hi: wp.array(dtype=wp.int32),
                 weight_lo: wp.array(dtype=wp.float64), weight_hi: wp.array(dtype=wp.float64),
                 factor: wp.array(dtype=wp.float64), pair: wp.array(dtype=wp.int32),
                 touching: wp.array(dtype=wp.int32)):
    """One grain's interpolation, hindrance and prefactor, and its sort keys (once an update); grains = (y, u, v);
    touching[s] counts scene s's grains that feel the fluid, touching[B] all of them."""
    i = wp.tid()
    s = grain_scene[i]
    y = grains[0, i]
    bed = table[s, BED]
    dy = table[s, DY]
    count = layer_count[s]
    base = face_off[s] + 1
    w = cell_weights(y, bed, dy, count, dry)
    j_lo = int(w[0])
    j_hi = int(w[2])
    order_lo[i] = i
    order_hi[i] = i
    slot_lo[i] = base + j_lo
    slot_hi[i] = base + j_hi
    weight_lo[i] = w[1]
    weight_hi[i] = w[3]
    pair[i] = 0
    if j_lo >= 0 and j_hi == j_lo + 1:
        pair[i] = 1
    if w[1] + w[3] > wp.float64(0.0):
        c = cell_weights(wp.max(y, bed), bed, dy, count, 0)  # C: the wall value C_0 below y_0
        particle_c = c[1] * extended_c[base + int(c[0])] + c[3] * extended_c[base + int(c[2])]
        hindrance = wp.float64(1.0)
        exponent = table[s, EXPONENT]
        if exponent != wp.float64(0.0):
            hindrance = wp.pow(wp.float64(1.0) - particle_c, -exponent)
        factor[i] = table[s, PREFACTOR] * hindrance / table[s, DENOMINATOR]
        key_lo[i] = base + j_lo
        key_hi[i] = base + j_hi
        wp.atomic_add(touching, s, 1)
        wp.atomic_add(touching, table.shape[0], 1)
    else:
        factor[i] = wp.float64(0.0)
        key_lo[i] = slots
        key_hi[i] = slots


@wp.kernel
def segment_bounds(keys: wp.array(dtype=wp.int32), count: int, slots: int,
                   start: wp.array(dtype=wp.int32), end: wp.array(dtype=wp.int32)):
    """start[k], end[k]: the range of the sorted keys equal to slot k (left 0, 0 for a slot without grains)."""
    i = wp.tid()
    key = keys[i]
    if key >= slots:
        return
    if i == 0 or keys[i - 1] != key:
        start[key] = i
    if i == count - 1 or keys[i + 1] != key:
        end[key] = i + 1


def make_speed_product(drag_law: str):
    """``speed_product(s, c1, c2, c3)``: (C_D(s) s, s d(C_D s)/ds) of ``drag_law`` at slip speed s (eq 10); c1..c3
    the law's scene constants (constant: C_D; dallavalle: 4.8 sqrt(nu/d); dallavalle_linear: 24.4 nu/d;
    schiller_naumann: d/nu, 24 nu/d, 24 nu/d 0.15 0.687)."""

    @wp.func
    def speed_product(speed: wp.float64, c1: wp.float64, c2: wp.float64, c3: wp.float64) -> wp.vec2d:
        if wp.static(drag_law == "constant"):
            g = c1 * speed
            return wp.vec2d(g, g)
        elif wp.static(drag_law == "dallavalle"):
            root = wp.sqrt(speed)
            base = wp.float64(0.63) * root + c1
            return wp.vec2d(base * base, wp.float64(0.63) * root * base)
        elif wp.static(drag_law == "dallavalle_linear"):
            return wp.vec2d(wp.float64(0.44) * speed + c1, wp.float64(0.44) * speed)
        elif wp.static(drag_law == "schiller_naumann"):
            reynolds = speed * c1
            power = wp.pow(reynolds, wp.float64(0.687))
            g_laminar = c2 * (wp.float64(1.0) + wp.float64(0.15) * power)
            g_turbulent = wp.float64(0.44) * speed
            if reynolds < wp.float64(1000.0) and g_laminar > g_turbulent:
                return wp.vec2d(g_laminar, c3 * power)
            return wp.vec2d(g_turbulent, g_turbulent)
        else:  # "none"
            return wp.vec2d(wp.float64(0.0), wp.float64(0.0))

    return speed_product


_GRAIN_TERMS: dict = {}


def grain_terms_kernel(drag_law: str):
    """The grain-share kernel of ``drag_law`` (built once a law): a thread per place n of the two sorted orders.

    terms[0..2, n] = w_lo F, w_lo^2 dF/dU, w_lo w_hi dF/dU (0 unless it spans two layers) of grain order_lo[n]
    (n < touching); terms[3..4, m] = w_hi F, w_hi^2 dF/dU of grain order_hi[m], m = n - touching; F = a C_D H |w|
    w_x / (L dy W) at the extended velocity (eq 10).  touching = touching_counts[scene_count]: the count that
    setup_grains made on the device, so that a launch of a thread per grain and share (2 N, a fixed size) can be
    recorded in a graph; the places n >= 2 touching do nothing."""
    kernel = _GRAIN_TERMS.get(drag_law)
    if kernel is not None:
        return kernel
    speed_product = make_speed_product(drag_law)

    @wp.kernel(enable_backward=False, module="unique")
    def grain_terms(velocity: wp.array(dtype=wp.float64), grains: wp.array2d(dtype=wp.float64),
                    slot_lo: wp.array(dtype=wp.int32), slot_hi: wp.array(dtype=wp.int32),
                    weight_lo: wp.array(dtype=wp.float64), weight_hi: wp.array(dtype=wp.float64),
                    factor: wp.array(dtype=wp.float64), pair: wp.array(dtype=wp.int32),
                    grain_scene: wp.array(dtype=wp.int32), table: wp.array2d(dtype=wp.float64),
                    order_lo: wp.array(dtype=wp.int32), order_hi: wp.array(dtype=wp.int32),
                    touching_counts: wp.array(dtype=wp.int32), scene_count: int, jacobian: int,
                    terms: wp.array2d(dtype=wp.float64)):
        n = wp.tid()
        touching = touching_counts[scene_count]
        if n >= 2 * touching:
            return
        lower = n < touching
        m = n  # the place in its order
        row = 0  # the first row of its shares
        if not lower:
            m = n - touching
            row = 3
        g = order_lo[m]
        if not lower:
            g = order_hi[m]
        wl = weight_lo[g]
        wh = weight_hi[g]
        v = grains[2, g]
        relative = wl * velocity[slot_lo[g]] + wh * velocity[slot_hi[g]] - grains[1, g]
        speed = wp.sqrt(relative * relative + v * v)
        s = grain_scene[g]
        gs = speed_product(speed, table[s, LAW_1], table[s, LAW_2], table[s, LAW_3])
        w = wl
        if not lower:
            w = wh
        force = factor[g] * gs[0] * relative
        terms[row, m] = w * force
        if jacobian != 0:
            cos2 = wp.float64(0.0)
            if speed > wp.float64(0.0):
                cos2 = (relative / speed) * (relative / speed)
            slope = factor[g] * (gs[0] + gs[1] * cos2)
            terms[row + 1, m] = w * w * slope
            if lower:
                off = wp.float64(0.0)
                if pair[g] != 0:
                    off = wl * wh * slope
                terms[2, m] = off

    _GRAIN_TERMS[drag_law] = grain_terms
    return grain_terms


#: partial sums a slot's shares are split into (lane l takes the shares l, l + LANES, ...): LANES short chains of
#: dependent loads instead of one long one; the partials are then added in lane order (deterministic)
LANES = 8


@wp.func
def lane_sums(terms: wp.array2d(dtype=wp.float64), row: int, rows: int, start: int, end: int,
              lane: int) -> wp.vec3d:
    """The sums of rows ``row`` ... ``row + rows - 1`` (at most 3; the others 0) of ``terms`` over the places
    start + lane, start + lane + LANES, ... below ``end``, in that order, in one pass."""
    first = wp.float64(0.0)
    second = wp.float64(0.0)
    third = wp.float64(0.0)
    n = start + lane
    while n < end:
        first += terms[row, n]
        if rows > 1:
            second += terms[row + 1, n]
        if rows > 2:
            third += terms[row + 2, n]
        n += LANES
    return wp.vec3d(first, second, third)


@wp.kernel
def slot_partials(terms: wp.array2d(dtype=wp.float64), start_lo: wp.array(dtype=wp.int32),
                  end_lo: wp.array(dtype=wp.int32), start_hi: wp.array(dtype=wp.int32),
                  end_hi: wp.array(dtype=wp.int32), jacobian: int, partials: wp.array2d(dtype=wp.float64)):
    """Thread (slot k, lane l): the lane's sums of the slot's lower-layer (rows 0-2 of ``terms``) and upper-layer
    (rows 3-4) shares into partials[row, k LANES + l]; without the Jacobian its rows (1, 2, 4) are 0."""
    t = wp.tid()
    k = t // LANES
    lane = t - k * LANES
    lower_rows = 1
    upper_rows = 1
    if jacobian != 0:
        lower_rows = 3
        upper_rows = 2
    lower = lane_sums(terms, 0, lower_rows, start_lo[k], end_lo[k], lane)
    upper = lane_sums(terms, 3, upper_rows, start_hi[k], end_hi[k], lane)
    partials[0, t] = lower[0]
    partials[1, t] = lower[1]
    partials[2, t] = lower[2]
    partials[3, t] = upper[0]
    partials[4, t] = upper[1]


@wp.kernel
def slot_sums(partials: wp.array2d(dtype=wp.float64), sums: wp.array2d(dtype=wp.float64)):
    """Per slot, of :func:`slot_partials` in lane order: sums[0] = sum w F (the lower-layer shares, then the upper),
    sums[1] = sum w^2 dF/dU, sums[2] = sum w_lo w_hi dF/dU (grains spanning two layers, at their lower slot)."""
    k = wp.tid()
    force_lo = wp.float64(0.0)
    slope_lo = wp.float64(0.0)
    off = wp.float64(0.0)
    force_hi = wp.float64(0.0)
    slope_hi = wp.float64(0.0)
    for lane in range(LANES):
        t = k * LANES + lane
        force_lo += partials[0, t]
        slope_lo += partials[1, t]
        off += partials[2, t]
        force_hi += partials[3, t]
        slope_hi += partials[4, t]
    sums[0, k] = force_lo + force_hi
    sums[1, k] = slope_lo + slope_hi
    sums[2, k] = off

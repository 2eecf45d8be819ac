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
- every evaluation, :func:`grain_terms` (a thread per grain and layer share),
  :func:`slot_partials` (``LANES`` threads per slot) and :func:`slot_sums` (a
  thread per slot): the sum, in a fixed order over the grains' order, of
  ``w_lo F`` of the grains whose lower layer is the slot and ``w_hi F`` of
  those whose upper layer is it, and the same for the Jacobian (``w^2
  dF/dU``, and ``w_lo w_hi dF/dU`` of the grains spanning two layers).  No
  atomics: the sums do not depend on the launch, and a scene's sums do not
  depend on the other scenes of the batch.

Drag laws (codes of ``DRAG_LAW_CODES`` in :mod:`warpflow.fluid.device_grains`):
0 none, 1 constant, 2 dallavalle, 3 dallavalle_linear, 4 schiller_naumann;
``g = C_D |w|`` and ``s dg/ds`` as ``warpflow.fluid.batch_problem``'s.
"""

import warp as wp


@wp.func
def speed_product(law: int, speed: wp.float64, c1: wp.float64, c2: wp.float64, c3: wp.float64) -> wp.vec2d:
    """(C_D(s) s, s d(C_D s)/ds) of the drag law at slip speed s (eq 10); c1..c3 the law's scene constants."""
    zero = wp.float64(0.0)
    if law == 1:  # constant: c1 = C_D
        g = c1 * speed
        return wp.vec2d(g, g)
    if law == 2:  # dallavalle: c1 = 4.8 sqrt(nu/d)
        root = wp.sqrt(speed)
        base = wp.float64(0.63) * root + c1
        return wp.vec2d(base * base, wp.float64(0.63) * root * base)
    if law == 3:  # dallavalle_linear: c1 = 24.4 nu/d
        return wp.vec2d(wp.float64(0.44) * speed + c1, wp.float64(0.44) * speed)
    if law == 4:  # schiller_naumann: c1 = d/nu, c2 = 24 nu/d, c3 = c2 0.15 0.687
        reynolds = speed * c1
        power = wp.pow(reynolds, wp.float64(0.687))
        g_laminar = c2 * (wp.float64(1.0) + wp.float64(0.15) * power)
        g_turbulent = wp.float64(0.44) * speed
        if reynolds < wp.float64(1000.0) and g_laminar > g_turbulent:
            return wp.vec2d(g_laminar, c3 * power)
        return wp.vec2d(g_turbulent, g_turbulent)
    return wp.vec2d(zero, zero)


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
    """One grain's interpolation, hindrance and prefactor, and its sort keys (once an update); grains = (y, u, v)."""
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


@wp.func
def grain_drag(g: int, velocity: wp.array(dtype=wp.float64), grains: wp.array2d(dtype=wp.float64),
               slot_lo: wp.array(dtype=wp.int32), slot_hi: wp.array(dtype=wp.int32),
               weight_lo: wp.array(dtype=wp.float64), weight_hi: wp.array(dtype=wp.float64),
               factor: wp.array(dtype=wp.float64), grain_scene: wp.array(dtype=wp.int32), law: int,
               table: wp.array2d(dtype=wp.float64)) -> wp.vec2d:
    """(F, dF/dU) of grain g at the extended velocity (eq 10; F = a C_D H |w| w_x / (L dy W))."""
    wl = weight_lo[g]
    wh = weight_hi[g]
    v = grains[2, g]
    relative = wl * velocity[slot_lo[g]] + wh * velocity[slot_hi[g]] - grains[1, g]
    speed = wp.sqrt(relative * relative + v * v)
    s = grain_scene[g]
    gs = speed_product(law, speed, table[s, LAW_1], table[s, LAW_2], table[s, LAW_3])
    cos2 = wp.float64(0.0)
    if speed > wp.float64(0.0):
        cos2 = (relative / speed) * (relative / speed)
    return wp.vec2d(factor[g] * gs[0] * relative, factor[g] * (gs[0] + gs[1] * cos2))


@wp.kernel
def grain_terms(velocity: wp.array(dtype=wp.float64), grains: wp.array2d(dtype=wp.float64),
                slot_lo: wp.array(dtype=wp.int32), slot_hi: wp.array(dtype=wp.int32),
                weight_lo: wp.array(dtype=wp.float64), weight_hi: wp.array(dtype=wp.float64),
                factor: wp.array(dtype=wp.float64), pair: wp.array(dtype=wp.int32),
                grain_scene: wp.array(dtype=wp.int32), law: int, table: wp.array2d(dtype=wp.float64),
                order_lo: wp.array(dtype=wp.int32), order_hi: wp.array(dtype=wp.int32), touching: int,
                jacobian: int, terms: wp.array2d(dtype=wp.float64)):
    """Each grain's shares at its places in the two sorted orders (a thread per place): terms[0..2, n] = w_lo F,
    w_lo^2 dF/dU, w_lo w_hi dF/dU (0 unless it spans two layers) of grain order_lo[n]; terms[3..4, n] = w_hi F,
    w_hi^2 dF/dU of grain order_hi[n - touching] (n >= touching)."""
    n = wp.tid()
    if n < touching:
        g = order_lo[n]
        f = grain_drag(g, velocity, grains, slot_lo, slot_hi, weight_lo, weight_hi, factor, grain_scene, law, table)
        wl = weight_lo[g]
        terms[0, n] = wl * f[0]
        if jacobian != 0:
            terms[1, n] = wl * wl * f[1]
            off = wp.float64(0.0)
            if pair[g] != 0:
                off = wl * weight_hi[g] * f[1]
            terms[2, n] = off
    else:
        m = n - touching
        g = order_hi[m]
        f = grain_drag(g, velocity, grains, slot_lo, slot_hi, weight_lo, weight_hi, factor, grain_scene, law, table)
        wh = weight_hi[g]
        terms[3, m] = wh * f[0]
        if jacobian != 0:
            terms[4, m] = wh * wh * f[1]


#: partial sums a slot's shares are split into (lane l takes the shares l, l + LANES, ...): LANES short chains of
#: dependent loads instead of one long one; the partials are then added in lane order (deterministic)
LANES = 8


@wp.kernel
def slot_partials(terms: wp.array2d(dtype=wp.float64), start_lo: wp.array(dtype=wp.int32),
                  end_lo: wp.array(dtype=wp.int32), start_hi: wp.array(dtype=wp.int32),
                  end_hi: wp.array(dtype=wp.int32), jacobian: int, partials: wp.array2d(dtype=wp.float64)):
    """Thread (slot k, lane l): the sums over the shares start + l, start + l + LANES, ... of the slot's lower-layer
    and upper-layer ranges of :func:`grain_terms` (partials[0..4, k LANES + l], the rows of ``terms``)."""
    t = wp.tid()
    k = t // LANES
    lane = t - k * LANES
    force_lo = wp.float64(0.0)
    slope_lo = wp.float64(0.0)
    off = wp.float64(0.0)
    n = start_lo[k] + lane
    while n < end_lo[k]:
        force_lo += terms[0, n]
        if jacobian != 0:
            slope_lo += terms[1, n]
            off += terms[2, n]
        n += LANES
    force_hi = wp.float64(0.0)
    slope_hi = wp.float64(0.0)
    n = start_hi[k] + lane
    while n < end_hi[k]:
        force_hi += terms[3, n]
        if jacobian != 0:
            slope_hi += terms[4, n]
        n += LANES
    partials[0, t] = force_lo
    partials[1, t] = slope_lo
    partials[2, t] = off
    partials[3, t] = force_hi
    partials[4, t] = slope_hi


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

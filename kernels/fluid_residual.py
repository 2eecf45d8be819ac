"""The fluid residual of one scene on the device, a thread's serial pass over its layers (eqs 9, 11 of model.md).

The per-layer algebra of ``warpflow.fluid.residual.FluidProblem.residual`` in
the same association: the stress of eq (11) at the faces (+ the viscous
stress), the drag reaction and its bands from the grains' slot sums
(:mod:`warpflow.kernels.fluid_grains`), the side-wall sink
(``warpflow.fluid.walls``), R_j and the tridiagonal Jacobian; LAPACK
``dgtsv``'s elimination for the Newton step; the stress-only initial profile
of ``warpflow.fluid.solver``.  The Newton loop that uses them is
:mod:`warpflow.kernels.fluid_newton`.

Warp caches a module constant in a function's symbol table where it is first
named; a constant named first inside both arms of a nested ``if`` is merged
inside that block and undefined after it on the other paths, so the
functions here name the constants they use after such blocks up front.
"""

import warp as wp

# rows of the per-layer work array: the iterate (U, R, Jacobian diagonal and upper band, drag reaction), the Newton
# step, the last evaluation ("trial"), the line search's best point, gtsv's factors, the final side-wall sink
(U, R, DIAG, OFF, REACTION, DELTA, T_R, T_DIAG, T_OFF, T_REACTION, B_R, B_DIAG, B_OFF, B_REACTION,
 G_D, G_DL, G_DU, G_DU2, SINK) = range(19)
LAYER_ROWS = 19
# rows of the per-layer inputs
DRIVING, SOURCE, WALL_FACTOR, WARM = 0, 1, 2, 3
LAYER_INPUTS = 4
# rows of the per-face inputs; the per-face output is tau_f
K_FACE, V_FACE, EPS2 = 0, 1, 2
FACE_INPUTS = 3
# columns of the per-scene integer inputs
LAY_OFF, FACE_OFF, COUNT, MAX_IT, WALL, VISCOUS, HAS_WARM, DRY, ROUND_LIMIT = range(9)
SCENE_INTS = 9
# columns of the per-scene float inputs
DY, DY2, HOST_SCALE, DEPTH, TOLERANCE, LAM_SLOPE, SMOOTH_FACTOR, SMOOTH_SLOPE, WIDTH_OVER_NU, DENSITY = range(10)
SCENE_FLOATS = 10
# warpflow.fluid.walls: YADE's constant, the Reynolds number its f is frozen below, Newton iterations for 1/sqrt(f)
YADE_CONSTANT = wp.constant(wp.float64(0.32))
YADE_MIN_REYNOLDS = wp.constant(wp.float64(5.0))
YADE_ITERATIONS = 7


@wp.func
def signum(x: wp.float64) -> wp.float64:
    """np.sign: -1, 0 or 1 (wp.sign(0) is 1)."""
    if x > wp.float64(0.0):
        return wp.float64(1.0)
    if x < wp.float64(0.0):
        return wp.float64(-1.0)
    return x


@wp.func
def wall_terms(u: wp.float64, law: int, s: int, scene_f: wp.array2d(dtype=wp.float64)):
    """tau_w(U) of one side wall and d tau_w / dU (warpflow.fluid.walls.wall_shear_stress): law 1 laminar, 2 smooth
    (the larger of laminar and Dean), 3 yade_natural_log, else none."""
    zero = wp.float64(0.0)
    lam_slope = scene_f[s, LAM_SLOPE]
    if law == 1:
        return lam_slope * u, lam_slope
    if law == 2:
        laminar = lam_slope * u
        speed = wp.abs(u)
        turbulent = scene_f[s, SMOOTH_FACTOR] * wp.pow(speed, wp.float64(1.75)) * signum(u)
        if wp.abs(turbulent) > wp.abs(laminar):
            return turbulent, scene_f[s, SMOOTH_SLOPE] * wp.pow(speed, wp.float64(0.75))
        return laminar, lam_slope
    if law == 3:
        speed = wp.abs(u)
        reynolds = speed * scene_f[s, WIDTH_OVER_NU]
        clipped = wp.max(reynolds, YADE_MIN_REYNOLDS)
        target = wp.float64(2.0) * wp.log(clipped) + YADE_CONSTANT
        x = target + wp.float64(0.0)  # a new variable (the loop redefines it)
        for _ in range(YADE_ITERATIONS):
            x = x - (x + wp.float64(2.0) * wp.log(x) - target) / (wp.float64(1.0) + wp.float64(2.0) / x)
        friction = wp.float64(1.0) / (x * x)
        scaled = wp.float64(0.125) * scene_f[s, DENSITY] * friction * speed
        slope = wp.float64(2.0) * scaled
        if reynolds >= YADE_MIN_REYNOLDS:
            slope = scaled * (wp.float64(2.0) * x / (x + wp.float64(2.0)))
        return scaled * u, slope
    return zero, zero


@wp.func
def face_stress(f: int, m: int, below: wp.float64, above: wp.float64, dy: wp.float64, k: wp.float64,
                v: wp.float64, eps2: wp.float64, viscous: int):
    """tau_f and d tau_f / dS at face f (eq 11, + V S with the viscous stress); ``below``/``above`` the velocities of
    the layers f - 1 and f (S = U_0 / (dy/2) at the bed face, 0 at the surface)."""
    rate = wp.float64(0.0)
    if f == 0:
        rate = wp.float64(2.0) * above / dy
    elif f < m:
        rate = (above - below) / dy
    root = wp.sqrt(rate * rate + eps2)
    stress = k * rate * root
    slope = k * (wp.float64(2.0) * rate * rate + eps2) / root
    if viscous != 0:
        stress = stress + v * rate
        slope = slope + v
    return stress, slope


@wp.func
def velocity_at(velocity: wp.array(dtype=wp.float64), slot: int, j: int, m: int) -> wp.float64:
    """U of layer j (0 outside 0 <= j < m)."""
    if j < 0 or j >= m:
        return wp.float64(0.0)
    return velocity[slot + j]


@wp.func
def evaluate(s: int, scene_i: wp.array2d(dtype=wp.int32), scene_f: wp.array2d(dtype=wp.float64),
             velocity: wp.array(dtype=wp.float64), sums: wp.array2d(dtype=wp.float64),
             layer_in: wp.array2d(dtype=wp.float64), face_in: wp.array2d(dtype=wp.float64),
             work: wp.array2d(dtype=wp.float64), faces_out: wp.array(dtype=wp.float64), store_faces: int):
    """The residual R_j and the bands at ``velocity`` into the trial rows (FluidProblem.residual), the drag reaction
    into T_REACTION; returns max|R| (NaN if any R is NaN).  ``store_faces``: tau_f into ``faces_out`` and the sink
    into SINK too (the end of a solve)."""
    lay = scene_i[s, LAY_OFF]
    face = scene_i[s, FACE_OFF]
    m = scene_i[s, COUNT]
    slot = face + 1
    law = scene_i[s, WALL]
    viscous = scene_i[s, VISCOUS]
    dry = scene_i[s, DRY]
    dy = scene_f[s, DY]
    dy2 = scene_f[s, DY2]
    zero = wp.float64(0.0)
    named = SINK + T_R + T_DIAG + T_OFF + T_REACTION + DRIVING + SOURCE + WALL_FACTOR  # noqa (see newton_round)
    stress_lo, slope_lo = face_stress(0, m, zero, velocity_at(velocity, slot, 0, m), dy, face_in[K_FACE, face],
                                      face_in[V_FACE, face], face_in[EPS2, face], viscous)
    if store_faces != 0:
        faces_out[face] = stress_lo
    norm = wp.float64(0.0)
    for j in range(m):
        uj = velocity[slot + j]
        f = face + j + 1
        stress_hi, slope_hi = face_stress(j + 1, m, uj, velocity_at(velocity, slot, j + 1, m), dy,
                                          face_in[K_FACE, f], face_in[V_FACE, f], face_in[EPS2, f], viscous)
        reaction = wp.float64(0.0)
        drag_diag = wp.float64(0.0)
        drag_off = wp.float64(0.0)
        if dry == 0:
            reaction = zero - sums[0, slot + j]
            drag_diag = zero - sums[1, slot + j]
            drag_off = zero - sums[2, slot + j]
        i = lay + j
        residual = (stress_hi - stress_lo) / dy + layer_in[DRIVING, i] + reaction + layer_in[SOURCE, i]
        below = slope_lo / dy2
        if j == 0:
            below = below * wp.float64(2.0)
        above = slope_hi / dy2
        diag = -above - below + drag_diag
        if law != 0:
            tau, dtau = wall_terms(uj, law, s, scene_f)
            factor = layer_in[WALL_FACTOR, i]
            residual = residual - factor * tau
            diag = diag - factor * dtau
            if store_faces != 0:
                work[SINK, i] = factor * tau
        elif store_faces != 0:
            work[SINK, i] = zero
        work[T_R, i] = residual
        work[T_DIAG, i] = diag
        work[T_OFF, i] = zero
        if j < m - 1:
            work[T_OFF, i] = above + drag_off
        work[T_REACTION, i] = reaction
        size = wp.abs(residual)
        if size > norm or wp.isnan(size):
            if not wp.isnan(norm):
                norm = size
        if store_faces != 0:
            faces_out[f] = stress_hi
        stress_lo = stress_hi
        slope_lo = slope_hi
    return norm


@wp.func
def tridiagonal_solve(work: wp.array2d(dtype=wp.float64), lay: int, m: int) -> int:
    """DELTA = J^{-1} (-R), J symmetric tridiagonal (DIAG, OFF) by LAPACK dgtsv's elimination with partial pivoting;
    returns dgtsv's INFO (0, or k when the k-th pivot, from 1, is exactly zero)."""
    zero = wp.float64(0.0)
    if m == 1:  # solve_banded's 1 x 1 case: a division, no singularity test
        work[DELTA, lay] = -work[R, lay] / work[DIAG, lay]
        return 0
    for j in range(m):
        i = lay + j
        work[G_D, i] = work[DIAG, i]
        work[G_DL, i] = work[OFF, i]
        work[G_DU, i] = work[OFF, i]
        work[G_DU2, i] = zero
        work[DELTA, i] = -work[R, i]
    for j in range(m - 1):
        i = lay + j
        d = work[G_D, i]
        dl = work[G_DL, i]
        if wp.abs(d) >= wp.abs(dl):  # no row interchange
            if d == zero:
                return j + 1
            fact = dl / d
            work[G_D, i + 1] = work[G_D, i + 1] - fact * work[G_DU, i]
            work[DELTA, i + 1] = work[DELTA, i + 1] - fact * work[DELTA, i]
            work[G_DU2, i] = zero
        else:  # interchange rows j and j + 1
            fact = d / dl
            work[G_D, i] = dl
            temp = work[G_D, i + 1]
            work[G_D, i + 1] = work[G_DU, i] - fact * temp
            if j < m - 2:
                work[G_DU2, i] = work[G_DU, i + 1]
                work[G_DU, i + 1] = -fact * work[G_DU2, i]
            work[G_DU, i] = temp
            temp = work[DELTA, i]
            work[DELTA, i] = work[DELTA, i + 1]
            work[DELTA, i + 1] = temp - fact * work[DELTA, i + 1]
    last = lay + m - 1
    if work[G_D, last] == zero:
        return m
    work[DELTA, last] = work[DELTA, last] / work[G_D, last]
    if m > 1:
        work[DELTA, last - 1] = (work[DELTA, last - 1] - work[G_DU, last - 1] * work[DELTA, last]) / work[G_D, last - 1]
    j = m - 3
    while j >= 0:
        i = lay + j
        work[DELTA, i] = (work[DELTA, i] - work[G_DU, i] * work[DELTA, i + 1]
                          - work[G_DU2, i] * work[DELTA, i + 2]) / work[G_D, i]
        j -= 1
    return 0


@wp.func
def initial_profile(s: int, scene_i: wp.array2d(dtype=wp.int32), scene_f: wp.array2d(dtype=wp.float64),
                    layer_in: wp.array2d(dtype=wp.float64), face_in: wp.array2d(dtype=wp.float64),
                    work: wp.array2d(dtype=wp.float64), velocity: wp.array(dtype=wp.float64)):
    """The stress-only guess (solver._initial_profile) into ``velocity``: tau from the driving terms integrated from
    the surface, S from eq (11) (with the viscous stress, the root of K S|S| + V S = tau), U integrated up."""
    lay = scene_i[s, LAY_OFF]
    face = scene_i[s, FACE_OFF]
    m = scene_i[s, COUNT]
    slot = face + 1
    dy = scene_f[s, DY]
    zero = wp.float64(0.0)
    running = wp.float64(0.0)
    j = m - 1
    while j >= 0:  # the running sum from the surface, kept in G_D
        running = running + (layer_in[DRIVING, lay + j] + layer_in[SOURCE, lay + j])
        work[G_D, lay + j] = running
        j -= 1
    total = wp.float64(0.0)
    first = wp.float64(0.0)
    for f in range(m):
        stress = work[G_D, lay + f] * dy
        k = face_in[K_FACE, face + f]
        rate = wp.float64(0.0)
        if scene_i[s, VISCOUS] != 0:
            v = face_in[V_FACE, face + f]
            denominator = v + wp.sqrt(v * v + wp.float64(4.0) * k * wp.abs(stress))
            if denominator > zero:
                rate = wp.float64(2.0) * stress / denominator
        elif k > zero:
            rate = signum(stress) * wp.sqrt(wp.abs(stress) / k)
        if f == 0:
            first = wp.float64(0.5) * dy * rate
            velocity[slot] = first
        else:
            total = total + rate
            velocity[slot + f] = first + total * dy



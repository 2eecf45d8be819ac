"""The fluid's Newton solve on the device, a thread per scene: eqs (9), (11), (12) of model.md with the drag of eq (10).

The host solve (``warpflow.fluid.solver.solve_fluid``) as a state machine
that advances one evaluation of the residual a *round*: each round the
grains' shares of the drag (:mod:`warpflow.kernels.fluid_grains`) are summed
per layer at the velocity in ``velocity`` (the "extended" slots: a scene's
slot ``face_off`` is its bed wall, ``face_off + 1 + j`` its layer j), then
:func:`newton_round` assembles each scene's residual and tridiagonal Jacobian
from them, takes the step of the host loop the evaluation was for (the drag
at rest, the stress-only initial profile, the warm start, the full Newton
step, a bisection of the line search) and writes the velocity of its next
evaluation.  A scene whose solve has ended (converged or failed) leaves
``velocity`` alone and is not counted in ``active``.

The per-layer algebra (:mod:`warpflow.kernels.fluid_residual`) is that of
``warpflow.fluid.residual.FluidProblem`` (the same association), the
side-wall laws those of ``warpflow.fluid.walls``, the tridiagonal solve
LAPACK's ``gtsv`` (partial pivoting, the ``solve_banded((1, 1))`` of the
host); the line search here is the
host's (Armijo 1e-4 on max|R| or the energy slope, else bisection to the
curvature window, 2**-100 and 200 bisections at most).  Reductions (max|R|,
R.delta) run over a scene's layers in order, so a scene's numbers do not
depend on the other scenes of the launch.
"""

import warp as wp

from .fluid_residual import (
    ROUND_LIMIT,
    B_DIAG, B_OFF, B_R, B_REACTION, COUNT, DELTA, DEPTH, DIAG, DY, FACE_OFF, HAS_WARM, HOST_SCALE, LAY_OFF, MAX_IT,
    OFF, R, REACTION, SINK, TOLERANCE, T_DIAG, T_OFF, T_R, T_REACTION, U, WARM, evaluate, initial_profile,
    tridiagonal_solve)

# columns of the per-scene integer state
STATE, STEPS, HAS_BEST, STATUS, BISECTIONS, INFO, ROUNDS = range(7)
STATE_INTS = 7
# columns of the per-scene float state
NORM, TARGET, RESIDUAL_SCALE, SLOPE0, SHORT, LONG, STEP, B_NORM, SMALLEST = range(9)
STATE_FLOATS = 9

# the evaluation a scene waits for (CHOSEN: within a round, the initial point chosen)
REST, PROFILE, WARM_START, FIRST, BISECT, DONE, CHOSEN = 0, 1, 2, 3, 4, 5, 6
# how its solve ended (STATUS)
(RUNNING, CONVERGED, NO_DRIVING, ITERATION_LIMIT, SINGULAR, NONFINITE_SYSTEM, NONFINITE_STEP, LINE_SEARCH,
 NONFINITE_INITIAL, NONFINITE_WARM, ROUNDS_EXCEEDED) = range(11)

ARMIJO = wp.constant(wp.float64(1.0e-4))
CURVATURE = wp.constant(wp.float64(0.9))
MIN_STEP = wp.constant(wp.float64(2.0**-100))
BISECTION_LIMIT = 200


@wp.func
def copy_point(work: wp.array2d(dtype=wp.float64), lay: int, m: int, r: int, diag: int, off: int, reaction: int,
               to_r: int, to_diag: int, to_off: int, to_reaction: int):
    """Rows (R, diagonal, band, reaction) of a point to another point's rows, over a scene's layers."""
    for j in range(m):
        i = lay + j
        work[to_r, i] = work[r, i]
        work[to_diag, i] = work[diag, i]
        work[to_off, i] = work[off, i]
        work[to_reaction, i] = work[reaction, i]


@wp.func
def slope_along(work: wp.array2d(dtype=wp.float64), lay: int, m: int, r: int) -> wp.float64:
    """-R.delta over a scene's layers (phi'(step) / dy of the line search), in layer order."""
    total = wp.float64(0.0)
    for j in range(m):
        total += work[r, lay + j] * work[DELTA, lay + j]
    return -total


@wp.func
def set_trial(work: wp.array2d(dtype=wp.float64), velocity: wp.array(dtype=wp.float64), lay: int, slot: int,
              m: int, step: wp.float64):
    """The velocity of the next evaluation, U + step delta."""
    for j in range(m):
        velocity[slot + j] = work[U, lay + j] + step * work[DELTA, lay + j]


@wp.func
def finish(s: int, status: int, scene_i: wp.array2d(dtype=wp.int32), state_i: wp.array2d(dtype=wp.int32),
           work: wp.array2d(dtype=wp.float64), velocity: wp.array(dtype=wp.float64)) -> int:
    """End a scene's solve at its iterate: U into ``velocity`` (the evaluation of the solution's tau_f and sink
    follows in :func:`finish_faces`), the status; returns DONE."""
    lay = scene_i[s, LAY_OFF]
    slot = scene_i[s, FACE_OFF] + 1
    for j in range(scene_i[s, COUNT]):
        velocity[slot + j] = work[U, lay + j]
    state_i[s, STATUS] = status
    return DONE


@wp.func
def newton_step(s: int, scene_i: wp.array2d(dtype=wp.int32), state_i: wp.array2d(dtype=wp.int32),
                state_f: wp.array2d(dtype=wp.float64), work: wp.array2d(dtype=wp.float64),
                velocity: wp.array(dtype=wp.float64)) -> int:
    """At an accepted iterate: the convergence test, the iteration limit, the Newton step and its first trial
    (step 1); returns the next state."""
    lay = scene_i[s, LAY_OFF]
    m = scene_i[s, COUNT]
    if state_f[s, NORM] <= state_f[s, TARGET]:
        return finish(s, CONVERGED, scene_i, state_i, work, velocity)
    if state_i[s, STEPS] >= scene_i[s, MAX_IT]:
        return finish(s, ITERATION_LIMIT, scene_i, state_i, work, velocity)
    finite = int(1)
    for j in range(m):
        i = lay + j
        if not (wp.isfinite(work[R, i]) and wp.isfinite(work[DIAG, i]) and wp.isfinite(work[OFF, i])):
            finite = int(0)
    if finite == 0:  # solve_banded's check_finite
        return finish(s, NONFINITE_SYSTEM, scene_i, state_i, work, velocity)
    info = tridiagonal_solve(work, lay, m)
    if info != 0:
        state_i[s, INFO] = info
        return finish(s, SINGULAR, scene_i, state_i, work, velocity)
    for j in range(m):
        if not wp.isfinite(work[DELTA, lay + j]):
            finite = int(0)
    if finite == 0:
        return finish(s, NONFINITE_STEP, scene_i, state_i, work, velocity)
    slope0 = slope_along(work, lay, m, R)
    if not (slope0 < wp.float64(0.0)):
        return finish(s, LINE_SEARCH, scene_i, state_i, work, velocity)
    state_f[s, SLOPE0] = slope0
    set_trial(work, velocity, lay, scene_i[s, FACE_OFF] + 1, m, wp.float64(1.0))
    return FIRST


@wp.func
def accept(s: int, step: wp.float64, norm: wp.float64, r: int, diag: int, off: int, reaction: int,
           scene_i: wp.array2d(dtype=wp.int32), state_i: wp.array2d(dtype=wp.int32),
           state_f: wp.array2d(dtype=wp.float64), history: wp.array2d(dtype=wp.float64),
           steps: wp.array2d(dtype=wp.float64), work: wp.array2d(dtype=wp.float64),
           velocity: wp.array(dtype=wp.float64)) -> int:
    """Take the line search's point at ``step`` (its rows r, diag, off, reaction), record it, go on (newton_step)."""
    lay = scene_i[s, LAY_OFF]
    m = scene_i[s, COUNT]
    for j in range(m):
        work[U, lay + j] = work[U, lay + j] + step * work[DELTA, lay + j]
    copy_point(work, lay, m, r, diag, off, reaction, R, DIAG, OFF, REACTION)
    state_f[s, NORM] = norm
    state_f[s, SMALLEST] = wp.min(state_f[s, SMALLEST], step)
    k = state_i[s, STEPS]
    steps[s, k] = step
    history[s, k + 1] = norm
    state_i[s, STEPS] = k + 1
    return newton_step(s, scene_i, state_i, state_f, work, velocity)


@wp.func
def bisect(s: int, scene_i: wp.array2d(dtype=wp.int32), state_i: wp.array2d(dtype=wp.int32),
           state_f: wp.array2d(dtype=wp.float64), history: wp.array2d(dtype=wp.float64),
           steps: wp.array2d(dtype=wp.float64), work: wp.array2d(dtype=wp.float64),
           velocity: wp.array(dtype=wp.float64)) -> int:
    """The next bisection of the line search, or its end: the longest step found in the window's lower part, or
    the line-search failure."""
    short = state_f[s, SHORT]
    long_ = state_f[s, LONG]
    step = wp.float64(0.5) * (short + long_)
    if (state_i[s, BISECTIONS] >= BISECTION_LIMIT or step < MIN_STEP
            or long_ - short <= wp.float64(1.0e-15) * long_):
        if state_i[s, HAS_BEST] == 0:
            return finish(s, LINE_SEARCH, scene_i, state_i, work, velocity)
        return accept(s, short, state_f[s, B_NORM], B_R, B_DIAG, B_OFF, B_REACTION, scene_i, state_i, state_f,
                      history, steps, work, velocity)
    state_i[s, BISECTIONS] = state_i[s, BISECTIONS] + 1
    state_f[s, STEP] = step
    set_trial(work, velocity, scene_i[s, LAY_OFF], scene_i[s, FACE_OFF] + 1, scene_i[s, COUNT], step)
    return BISECT


@wp.kernel
def newton_round(scene_i: wp.array2d(dtype=wp.int32), scene_f: wp.array2d(dtype=wp.float64),
                 state_i: wp.array2d(dtype=wp.int32), state_f: wp.array2d(dtype=wp.float64),
                 velocity: wp.array(dtype=wp.float64), sums: wp.array2d(dtype=wp.float64),
                 layer_in: wp.array2d(dtype=wp.float64), face_in: wp.array2d(dtype=wp.float64),
                 work: wp.array2d(dtype=wp.float64), history: wp.array2d(dtype=wp.float64),
                 steps: wp.array2d(dtype=wp.float64), faces_out: wp.array(dtype=wp.float64),
                 active: wp.array(dtype=wp.int32)):
    """Thread s: scene s's use of the evaluation at ``velocity`` (sums: the grains' slot sums there), the next
    velocity to evaluate; counts the scenes still solving in ``active``."""
    # Warp caches a module constant in the symbol table where it is first named; named first inside both arms of a
    # nested if, it is merged inside that block and undefined after it on the other paths: name them here first
    named = CHOSEN + NORM + STATUS + NONFINITE_INITIAL + DONE + STATE + SLOPE0 + SHORT + LONG + STEP + B_NORM  # noqa
    named = ROUNDS + ROUND_LIMIT + ROUNDS_EXCEEDED  # noqa
    s = wp.tid()
    waiting = state_i[s, STATE]  # the branches test this and set `state` (never the other way round)
    if waiting == DONE:
        return
    rounds = state_i[s, ROUNDS] + 1
    state_i[s, ROUNDS] = rounds
    if rounds > scene_i[s, ROUND_LIMIT]:  # a guard: the loop's bound (a graph's while node must end)
        state_i[s, STATE] = finish(s, ROUNDS_EXCEEDED, scene_i, state_i, work, velocity)
        return
    lay = scene_i[s, LAY_OFF]
    m = scene_i[s, COUNT]
    slot = scene_i[s, FACE_OFF] + 1
    norm = evaluate(s, scene_i, scene_f, velocity, sums, layer_in, face_in, work, faces_out, 0)
    zero = wp.float64(0.0)
    state = int(0) + waiting  # a new variable: `state = waiting` would alias it (assignments write in place)
    if waiting == REST:  # the drag at U = 0 sets the residual scale (solver._solve_problem)
        rest = wp.float64(0.0)
        for j in range(m):
            rest = wp.max(rest, wp.abs(work[T_REACTION, lay + j]))
        force_scale = wp.max(scene_f[s, HOST_SCALE], rest)
        scale = force_scale * scene_f[s, DEPTH] / scene_f[s, DY]
        state_f[s, RESIDUAL_SCALE] = scale
        state_f[s, TARGET] = scene_f[s, TOLERANCE] * scale
        state_f[s, SMALLEST] = wp.float64(1.0)
        if force_scale == zero:  # U = 0 exactly
            for j in range(m):
                work[U, lay + j] = zero
                work[REACTION, lay + j] = work[T_REACTION, lay + j]
            state = finish(s, NO_DRIVING, scene_i, state_i, work, velocity)
        else:
            initial_profile(s, scene_i, scene_f, layer_in, face_in, work, velocity)
            state = PROFILE
    elif waiting == PROFILE:
        for j in range(m):
            work[U, lay + j] = velocity[slot + j]
        copy_point(work, lay, m, T_R, T_DIAG, T_OFF, T_REACTION, R, DIAG, OFF, REACTION)
        state_f[s, NORM] = norm
        if scene_i[s, HAS_WARM] != 0:
            for j in range(m):
                velocity[slot + j] = layer_in[WARM, lay + j]
            state = WARM_START
        else:
            state = CHOSEN  # the check of the initial point below
    elif waiting == WARM_START:
        if not wp.isfinite(norm):
            state_i[s, STATUS] = NONFINITE_WARM
            state = DONE
        else:
            current = state_f[s, NORM]
            if norm <= current or not wp.isfinite(current):
                for j in range(m):
                    work[U, lay + j] = velocity[slot + j]
                copy_point(work, lay, m, T_R, T_DIAG, T_OFF, T_REACTION, R, DIAG, OFF, REACTION)
                state_f[s, NORM] = norm
            state = CHOSEN
    elif waiting == FIRST:
        slope = slope_along(work, lay, m, T_R)
        slope0 = state_f[s, SLOPE0]
        if (wp.isfinite(norm) and wp.isfinite(slope)
                and (norm <= (wp.float64(1.0) - ARMIJO) * state_f[s, NORM] or slope <= ARMIJO * slope0)):
            state = accept(s, wp.float64(1.0), norm, T_R, T_DIAG, T_OFF, T_REACTION, scene_i, state_i, state_f,
                           history, steps, work, velocity)
        else:
            state_f[s, SHORT] = zero
            state_f[s, LONG] = wp.float64(1.0)
            state_i[s, HAS_BEST] = 0
            state_i[s, BISECTIONS] = 0
            state = bisect(s, scene_i, state_i, state_f, history, steps, work, velocity)
    elif waiting == BISECT:
        slope = slope_along(work, lay, m, T_R)
        slope0 = state_f[s, SLOPE0]
        step = state_f[s, STEP]
        if not (wp.isfinite(norm) and wp.isfinite(slope)) or slope > ARMIJO * slope0:
            state_f[s, LONG] = step
            state = bisect(s, scene_i, state_i, state_f, history, steps, work, velocity)
        elif slope < CURVATURE * slope0:
            state_f[s, SHORT] = step
            state_f[s, B_NORM] = norm
            state_i[s, HAS_BEST] = 1
            copy_point(work, lay, m, T_R, T_DIAG, T_OFF, T_REACTION, B_R, B_DIAG, B_OFF, B_REACTION)
            state = bisect(s, scene_i, state_i, state_f, history, steps, work, velocity)
        else:
            state = accept(s, step, norm, T_R, T_DIAG, T_OFF, T_REACTION, scene_i, state_i, state_f, history,
                           steps, work, velocity)
    if state == CHOSEN:  # the initial point chosen: finite, or the solve cannot start
        if not wp.isfinite(state_f[s, NORM]):
            state_i[s, STATUS] = NONFINITE_INITIAL
            state = DONE
        else:
            history[s, 0] = state_f[s, NORM]
            state = newton_step(s, scene_i, state_i, state_f, work, velocity)
    state_i[s, STATE] = state
    if state != DONE:
        wp.atomic_add(active, 0, 1)


@wp.kernel
def finish_faces(scene_i: wp.array2d(dtype=wp.int32), scene_f: wp.array2d(dtype=wp.float64),
                 velocity: wp.array(dtype=wp.float64), sums: wp.array2d(dtype=wp.float64),
                 layer_in: wp.array2d(dtype=wp.float64), face_in: wp.array2d(dtype=wp.float64),
                 work: wp.array2d(dtype=wp.float64), faces_out: wp.array(dtype=wp.float64)):
    """Thread s: tau_f at the faces and the side-wall sink at the solution in ``velocity`` (FluidSolution's)."""
    s = wp.tid()
    evaluate(s, scene_i, scene_f, velocity, sums, layer_in, face_in, work, faces_out, 1)


@wp.kernel
def start_loop(active: wp.array(dtype=wp.int32)):
    """The loop's condition before its first round (a graph's while node tests it first)."""
    active[0] = 1


@wp.kernel
def gather_results(scene_i: wp.array2d(dtype=wp.int32), state_i: wp.array2d(dtype=wp.int32),
                   state_f: wp.array2d(dtype=wp.float64), work: wp.array2d(dtype=wp.float64),
                   faces_out: wp.array(dtype=wp.float64), history: wp.array2d(dtype=wp.float64),
                   steps: wp.array2d(dtype=wp.float64), layers: int, faces: int,
                   out: wp.array(dtype=wp.float64)):
    """Thread s: scene s's results into one array (one copy to the host): U, the reaction and the sink of all
    layers, tau_f of all faces, then per scene its state floats, its state ints (as floats, exact), its residual
    history and step lengths."""
    s = wp.tid()
    lay = scene_i[s, LAY_OFF]
    face = scene_i[s, FACE_OFF]
    m = scene_i[s, COUNT]
    for j in range(m):
        out[lay + j] = work[U, lay + j]
        out[layers + lay + j] = work[REACTION, lay + j]
        out[2 * layers + lay + j] = work[SINK, lay + j]
    for f in range(m + 1):
        out[3 * layers + face + f] = faces_out[face + f]
    length = history.shape[1]
    row = STATE_FLOATS + STATE_INTS + 2 * length
    base = 3 * layers + faces + s * row
    for k in range(STATE_FLOATS):
        out[base + k] = state_f[s, k]
    for k in range(STATE_INTS):
        out[base + STATE_FLOATS + k] = wp.float64(state_i[s, k])
    for k in range(length):
        out[base + STATE_FLOATS + STATE_INTS + k] = history[s, k]
        out[base + STATE_FLOATS + STATE_INTS + length + k] = steps[s, k]

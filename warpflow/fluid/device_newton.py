"""The fluid solve on a Warp device, its Newton loop included: :func:`solve_on_device` (model.md eqs 9-12).

With the grain pass alone on the device (:mod:`~warpflow.fluid.device_grains`)
the host's Newton loop still costs a device round trip and numpy work per
evaluation and scene.  Here the loop runs on the device as well, a thread per
scene (:mod:`warpflow.kernels.fluid_newton`): each *round* is the grains'
slot sums at every scene's trial velocity and one :func:`newton_round`
launch that takes each scene's next step of ``solve_fluid``'s loop; the host
only reads the number of scenes still iterating.  What does not depend on U
(the layers' driving, K_f, V_f, the side-wall factors) is built on the host
once an update, as for the host solve
(:class:`~warpflow.fluid.batch_problem.BatchProblem`).

Numbers: the algebra, the line search and the messages are ``solve_fluid``'s;
the tridiagonal solve is LAPACK ``gtsv``'s elimination, the reductions run in
layer order, so a scene's numbers differ from the host solve's by round-off
(the tests: 1e-10 of the profile, the same Newton steps), and a scene alone
and in a batch are the same bits on one device.  Which runs take this path:
``GRAIN_PASS = "newton"`` (:func:`~warpflow.fluid.device_grains.newton_on_device`).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from warpflow.fluid.checks import check_profile, readonly
from warpflow.fluid.device_grains import DeviceBatchProblem
from warpflow.fluid.solver import (
    LINE_SEARCH_FAILURE,
    NO_DRIVING_MESSAGE,
    NON_FINITE_INITIAL,
    NON_FINITE_STEP,
    NON_FINITE_WARM_START,
    FluidConvergenceError,
    FluidSolution,
    converged_message,
    failure_message,
    iteration_limit_failure,
    singular_failure,
)
from warpflow.kernels import fluid_newton as kernels
from warpflow.kernels import fluid_residual as layout

__all__ = ["solve_on_device", "CHECK_EVERY", "round_limit"]

#: Rounds between two reads of the count of scenes still iterating (a scene that has finished makes no work).
CHECK_EVERY = 2

def round_limit(params) -> int:
    """The rounds a scene's solve can take at most: the drag at rest, the initial profile, the warm start, then per
    Newton step its full step and at most BISECTION_LIMIT bisections.  The kernel stops a scene past it (a guard:
    the loop of a graph's while node must end whatever happens)."""
    return 3 + params.max_iterations * (kernels.BISECTION_LIMIT + 1) + 1


def rounds_failure(params) -> str:
    """What failed when a scene ran past :func:`round_limit` (cannot happen unless the state machine is wrong)."""
    return (f"the device solve's loop ran past its bound of {round_limit(params)} rounds (an error of "
            f"warpflow.kernels.fluid_newton, not of the inputs: please report it; GRAIN_PASS = 'host' solves on "
            f"the host)")


#: The failure of each status code, of the scene's params (solver._solve_problem's words; solve_banded's errors).
_FAILURES = {
    kernels.ITERATION_LIMIT: iteration_limit_failure,
    kernels.SINGULAR: lambda params: singular_failure(np.linalg.LinAlgError("singular matrix")),
    kernels.NONFINITE_SYSTEM: lambda params: singular_failure(ValueError("array must not contain infs or NaNs")),
    kernels.NONFINITE_STEP: lambda params: NON_FINITE_STEP,
    kernels.LINE_SEARCH: lambda params: LINE_SEARCH_FAILURE,
    kernels.ROUNDS_EXCEEDED: rounds_failure,
}


class _Buffers:
    """The Newton state of a batch of ``count`` scenes, ``layers`` layers, ``faces`` faces and ``history`` entries
    (reused across updates of the same sizes: :data:`_POOL`), and on CUDA the graphs of its loop (one per set of
    grain buffers and drag law: the arrays a graph's launches were recorded with)."""

    def __init__(self, device, count: int, layers: int, faces: int, history: int):
        pinned = device.is_cuda
        self.out_size = 3 * layers + faces + count * (kernels.STATE_FLOATS + kernels.STATE_INTS + 2 * history)
        with wp.ScopedDevice(device):
            self.scene_i = wp.zeros((count, layout.SCENE_INTS), dtype=wp.int32)
            self.scene_f = wp.zeros((count, layout.SCENE_FLOATS), dtype=wp.float64)
            self.state_i = wp.zeros((count, kernels.STATE_INTS), dtype=wp.int32)
            self.state_f = wp.zeros((count, kernels.STATE_FLOATS), dtype=wp.float64)
            self.layer_in = wp.zeros((layout.LAYER_INPUTS, layers), dtype=wp.float64)
            self.face_in = wp.zeros((layout.FACE_INPUTS, faces), dtype=wp.float64)
            self.work = wp.zeros((layout.LAYER_ROWS, layers), dtype=wp.float64)
            self.history = wp.zeros((count, history), dtype=wp.float64)
            self.steps = wp.zeros((count, history), dtype=wp.float64)
            self.faces_out = wp.zeros(faces, dtype=wp.float64)
            self.active = wp.zeros(1, dtype=wp.int32)
            self.out = wp.zeros(self.out_size, dtype=wp.float64)
            self.host_active = wp.zeros(1, dtype=wp.int32, device="cpu", pinned=pinned)
            self.host_out = wp.zeros(self.out_size, dtype=wp.float64, device="cpu", pinned=pinned)
        self.graphs: dict = {}


_POOL: dict = {}


def clear_pool() -> None:
    """Free the pooled Newton state (and the graphs, with the grain buffers they hold) of the solves done so far."""
    _POOL.clear()


def _scene_tables(problem, initial):
    """The per-scene integer and float inputs of :mod:`warpflow.kernels.fluid_newton`."""
    params, count = problem.params, problem.count
    L = problem.layer
    ints = np.zeros((count, layout.SCENE_INTS), dtype=np.int32)
    ints[:, layout.LAY_OFF] = problem.lay_off
    ints[:, layout.FACE_OFF] = problem.face_off
    ints[:, layout.COUNT] = problem.layer_count
    ints[:, layout.MAX_IT] = [p.max_iterations for p in params]
    ints[:, layout.WALL] = problem.scene["wall"]
    ints[:, layout.VISCOUS] = problem.scene["viscous"]
    ints[:, layout.HAS_WARM] = [w is not None for w in initial]
    ints[:, layout.DRY] = problem.particle_count == 0
    ints[:, layout.ROUND_LIMIT] = [round_limit(p) for p in params]
    floats = np.zeros((count, layout.SCENE_FLOATS))
    first = problem.lay_off  # each scene's first layer: its per-scene values in the layers' arrays
    driving = np.array([p.driving_force for p in params])
    floats[:, layout.DY], floats[:, layout.DY2] = problem.scene["dy"], L["dy2"][first]
    floats[:, layout.HOST_SCALE] = np.maximum(np.abs(driving), np.maximum(problem.segment_max(np.abs(L["driving"])),
                                                                          problem.segment_max(np.abs(L["source"]))))
    floats[:, layout.DEPTH] = [p.depth for p in params]
    floats[:, layout.TOLERANCE] = [p.tolerance for p in params]
    for column, name in ((layout.LAM_SLOPE, "lam_slope"), (layout.SMOOTH_FACTOR, "smooth_factor"),
                         (layout.SMOOTH_SLOPE, "smooth_slope"), (layout.WIDTH_OVER_NU, "width_over_nu"),
                         (layout.DENSITY, "density")):
        floats[:, column] = L[name][first]  # walls.wall_shear_stress's constants (BatchProblem's)
    return ints, floats


def solve_on_device(items, device, raise_on_failure: bool = True) -> list:
    """Solve validated scenes that share ``drag_law`` and ``above_surface`` on ``device``, each as ``solve_fluid``.

    Args:
        items: per scene ``(params, y, u, v, concentration, source, initial_velocity)``, the arrays as the
            scalar checks return them (``source`` an array, ``initial_velocity`` None or a profile).
        device: the Warp device.
        raise_on_failure: as ``solve_fluid``.

    Returns:
        Per scene its :class:`~warpflow.fluid.solver.FluidSolution` or the exception ``solve_fluid`` raises.
    """
    device = wp.get_device(device)
    results: list = [None] * len(items)
    keep, warm = [], []
    for k, item in enumerate(items):
        try:
            start = None if item[6] is None else check_profile("initial_velocity", item[6], item[0].layer_count)
        except ValueError as error:  # before any compute (the host solve checks it after its first residual)
            results[k] = error
            continue
        keep.append(k)
        warm.append(None if start is None else start.copy())
    if not keep:
        return results
    columns = [[items[k][c] for k in keep] for c in range(6)]
    problem, _ = DeviceBatchProblem.build(*columns, device=device)
    try:
        solved = _solve(problem, warm, device, raise_on_failure)
    finally:
        problem.release()
    for k, result in zip(keep, solved):
        results[k] = result
    return results


def _solve(problem, warm, device, raise_on_failure):
    params, count = problem.params, problem.count
    layers, faces = problem.layer["C"].size, problem.face["f"].size
    history = max(p.max_iterations for p in params) + 1
    key = (device.alias, count, layers, faces, history)
    free = _POOL.pop(key, None)
    b = free if free is not None else _Buffers(device, count, layers, faces, history)
    try:
        return _run(problem, warm, device, b, raise_on_failure)
    finally:
        _POOL[key] = b


def _loop(problem, b, device, round_) -> None:
    """The rounds until every scene's solve has ended: on CUDA one graph with a while node (no host round trip a
    round), captured once per grain buffers and law; elsewhere a host loop that reads the count every
    :data:`CHECK_EVERY` rounds."""
    grains = problem.grains
    if device.is_cuda:
        key = (id(grains.buffers), problem.law)
        held = b.graphs.get(key)
        if held is None:
            launches = grains.evaluation_launches(True, every_grain=True)

            def body():
                for launch in launches:
                    launch.launch()
                b.active.zero_()
                round_.launch()

            with wp.ScopedCapture(device) as capture:
                wp.launch(kernels.start_loop, dim=1, inputs=[b.active], device=device)
                wp.capture_while(b.active, body)
            held = b.graphs[key] = (grains.buffers, capture.graph)  # the buffers kept alive with their graph
        wp.capture_launch(held[1])
        return
    launches = grains.evaluation_launches(True)
    rounds = 0
    while True:
        for launch in launches:
            launch.launch()
        b.active.zero_()
        round_.launch()
        rounds += 1
        if rounds % CHECK_EVERY == 0:
            wp.copy(b.host_active, b.active)
            wp.synchronize_device(device)
            if int(b.host_active.numpy()[0]) == 0:
                return


def _run(problem, warm, device, b, raise_on_failure):
    count, L, F = problem.count, problem.layer, problem.face
    layers, faces = L["C"].size, F["f"].size
    ints, floats = _scene_tables(problem, warm)
    b.scene_i.assign(ints)
    b.scene_f.assign(floats)
    b.state_i.zero_()  # every scene waits for the drag at rest (REST)
    b.state_f.zero_()
    b.work.zero_()
    layer_in = np.zeros((layout.LAYER_INPUTS, layers))
    layer_in[layout.DRIVING], layer_in[layout.SOURCE] = L["driving"], L["source"]
    layer_in[layout.WALL_FACTOR] = L["wall_factor"]
    for s, start in enumerate(warm):
        if start is not None:
            layer_in[layout.WARM, problem.scene_slices[s]] = start
    b.layer_in.assign(layer_in)
    b.face_in.assign(np.stack([F["K"], F["V"], F["eps2"]]))
    grains = problem.grains
    velocity, sums = grains.buffers.velocity, grains.buffers.sums
    velocity.zero_()
    round_ = wp.launch(kernels.newton_round, dim=count, device=device, record_cmd=True, inputs=[
        b.scene_i, b.scene_f, b.state_i, b.state_f, velocity, sums, b.layer_in, b.face_in, b.work, b.history,
        b.steps, b.faces_out, b.active])
    _loop(problem, b, device, round_)
    wp.launch(kernels.finish_faces, dim=count, device=device,
              inputs=[b.scene_i, b.scene_f, velocity, sums, b.layer_in, b.face_in, b.work, b.faces_out])
    wp.launch(kernels.gather_results, dim=count, device=device, inputs=[
        b.scene_i, b.state_i, b.state_f, b.work, b.faces_out, b.history, b.steps, layers, faces, b.out])
    wp.copy(b.host_out, b.out)
    wp.synchronize_device(device)
    return _results(problem, b.host_out.numpy(), layers, faces, b.history.shape[1], raise_on_failure)


def _results(problem, out, layers, faces, length, raise_on_failure) -> list:
    """Each scene's FluidSolution (solver._solve_problem's finish) or its exception, from gather_results' array."""
    params, count = problem.params, problem.count
    velocity, reaction, sink = out[:layers], out[layers:2 * layers], out[2 * layers:3 * layers]
    stress = out[3 * layers:3 * layers + faces]
    row = kernels.STATE_FLOATS + kernels.STATE_INTS + 2 * length
    table = out[3 * layers + faces:].reshape(count, row)
    state_f = table[:, :kernels.STATE_FLOATS]
    state_i = table[:, kernels.STATE_FLOATS:kernels.STATE_FLOATS + kernels.STATE_INTS].astype(np.int64)
    history = table[:, kernels.STATE_FLOATS + kernels.STATE_INTS:][:, :length]
    steps = table[:, kernels.STATE_FLOATS + kernels.STATE_INTS + length:]
    particle_stress = problem.integral_from_surface(-reaction)
    wall_stress = problem.integral_from_surface(sink)
    results = []
    for s, (p, lay) in enumerate(zip(params, problem.scene_slices)):
        status = int(state_i[s, kernels.STATUS])
        if status == kernels.NONFINITE_WARM:
            results.append(ValueError(NON_FINITE_WARM_START))
            continue
        if status == kernels.NONFINITE_INITIAL:
            results.append(FluidConvergenceError(NON_FINITE_INITIAL))
            continue
        taken = int(state_i[s, kernels.STEPS])
        norm, target = float(state_f[s, kernels.NORM]), float(state_f[s, kernels.TARGET])
        residual_scale = float(state_f[s, kernels.RESIDUAL_SCALE])
        if status == kernels.NO_DRIVING:
            trace, lengths, converged, message = [0.0], [], True, NO_DRIVING_MESSAGE
        else:
            trace, lengths = history[s, :taken + 1].tolist(), steps[s, :taken].tolist()
            converged = status == kernels.CONVERGED
            if converged:
                message = converged_message(taken, norm, target)
            else:
                message = failure_message(p, _FAILURES[status](p), taken, norm, residual_scale, target,
                                          float(state_f[s, kernels.SMALLEST]), trace)
                if raise_on_failure:
                    results.append(FluidConvergenceError(message))
                    continue
        face = problem.scene_faces(s)
        results.append(FluidSolution(
            velocity=readonly(velocity[lay].copy()),
            fluid_stress=readonly(stress[face].copy()),
            particle_stress=readonly(particle_stress[face]),
            drag_reaction=readonly(reaction[lay].copy()),
            iterations=taken,
            residual_history=tuple(trace),
            step_lengths=tuple(lengths),
            residual_scale=residual_scale,
            converged=converged,
            message=message,
            wall_stress=readonly(wall_stress[face]) if p.side_wall_friction != "none" else None,
        ))
    return results


"""One batched Newton solve of the fluid profiles of many scenes: :func:`solve_fluid_batch`.

Each scene's result is bit-identical to :func:`~warpflow.fluid.solver.solve_fluid`
on it alone (the same arrays, iteration counts, residual histories, step
lengths, messages and exceptions), but the work is done for all scenes at
once: one setup (:class:`~warpflow.fluid.batch_problem.BatchProblem`), one
residual and Jacobian evaluation per round for every scene that needs one,
one ``scipy.linalg.solve_banded((1, 1), ...)`` over the block-diagonal system
of the scenes taking a Newton step, and the convergence test, the line search
and the failures as a vectorised state machine over the scenes still
iterating.

Bit-identity: elementwise operations on concatenated arrays are those of the
scalar code (see :mod:`~warpflow.fluid.batch_problem`); the line search's
slopes are one ``np.dot`` per scene (BLAS' order); the tridiagonal solve of
blocks with zero coupling gives each block its own solve, pivoting included
(LAPACK ``gtsv`` eliminates across a block boundary with a multiplier 0/d = 0).
A block with a non-finite entry, a singular joint system, or a block whose
joint solution is not finite (a NaN or inf spreads across block boundaries)
is solved alone, as the scalar solve would.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from warpflow.fluid.batch_problem import BatchProblem, ranges
from warpflow.fluid.checks import check_concentration, check_particles, check_profile, readonly
from warpflow.fluid.device_grains import newton_on_device
from warpflow.fluid.device_newton import solve_on_device
from warpflow.fluid.params import FluidParams
from warpflow.fluid.solver import (
    _ARMIJO,
    _CURVATURE,
    _MIN_STEP,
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
    solve_fluid,
)

__all__ = ["solve_fluid_batch", "solve_blocks"]

#: The bisections of one line search (solver._line_search's loop).
_BISECTIONS = 200
_READY, _FIRST, _BISECT, _DONE = 0, 1, 2, 3


def solve_fluid_batch(problems, raise_on_failure: bool = True, return_exceptions: bool = False, device=None) -> list:
    """Solve the fluid profiles of many scenes together, each as :func:`~warpflow.fluid.solver.solve_fluid` alone.

    Args:
        problems: one tuple per scene, ``(params, particle_y, particle_u,
            particle_v, concentration, initial_velocity)`` with an optional
            seventh item ``source``: the arguments of ``solve_fluid``.  The
            scenes may differ in every field of their
            :class:`~warpflow.fluid.params.FluidParams`; those that share
            ``drag_law`` and ``above_surface`` are solved together.
        raise_on_failure: as ``solve_fluid``: a scene whose Newton solve fails
            gets a :class:`~warpflow.fluid.solver.FluidConvergenceError`;
            with ``False`` its last iterate with ``converged=False``.
        return_exceptions: put each scene's exception (the ``ValueError`` or
            ``FluidConvergenceError`` its ``solve_fluid`` raises) in its place
            in the list; otherwise (default) the first one is raised once
            every scene is solved.
        device: a Warp device for the grains' part of every residual
            (:class:`~warpflow.fluid.device_grains.DeviceBatchProblem`; a
            group of one scene: ``solve_fluid(..., device=device)``, the same
            numbers), or None (default) for numpy on the host.

    Returns:
        One :class:`~warpflow.fluid.solver.FluidSolution` (or exception) per scene, in order.
    """
    problems = list(problems)
    results: list = [None] * len(problems)
    groups: dict = {}
    for k, item in enumerate(_validated(problems)):
        if isinstance(item, Exception):
            results[k] = item
            continue
        groups.setdefault((item[0].drag_law, item[0].above_surface), []).append((k, item))
    for members in groups.values():
        _solve_group(members, results, raise_on_failure, device)
    if not return_exceptions:
        for result in results:
            if isinstance(result, Exception):
                raise result
    return results


def _validated(problems) -> list:
    """solve_fluid's argument checks (and FluidProblem's), in its order: per scene its arguments
    ``(params, y, u, v, C, source, initial)`` as the checks return them, or the ValueError they raise.

    The finiteness and range checks run once over all scenes; a scene they flag goes through the scalar
    checks themselves (which then raise its message)."""
    out, quick = [], []
    for problem in problems:
        if len(problem) == 6:
            params, y, u, v, concentration, initial = problem
            source = None
        else:
            params, y, u, v, concentration, initial, source = problem
        if not isinstance(params, FluidParams):
            out.append(ValueError(f"params: must be a FluidParams, got {type(params).__name__}"))
            continue
        try:
            arrays = [np.asarray(a, dtype=np.float64) for a in (y, u, v, concentration)]
        except (TypeError, ValueError):
            arrays = None
        shape = (params.layer_count,)
        simple = (arrays is not None and source is None and arrays[0].ndim == 1
                  and arrays[0].shape == arrays[1].shape == arrays[2].shape and arrays[3].shape == shape)
        out.append((params, y, u, v, concentration, source, initial))
        if simple:
            quick.append((len(out) - 1, arrays))
    fine = set()
    if quick:
        particles = np.concatenate([a for _, arrays in quick for a in arrays[:3]])
        layers = np.concatenate([arrays[3] for _, arrays in quick])
        if np.all(np.isfinite(particles)) and np.all(np.isfinite(layers)) and np.all((layers >= 0.0) & (layers < 1.0)):
            fine = {k for k, _ in quick}
    quick = dict(quick)
    for k, item in enumerate(out):
        if isinstance(item, Exception):
            continue
        params = item[0]
        if k in fine:
            y, u, v, concentration = quick[k]
            out[k] = (params, y, u, v, concentration, np.zeros(params.layer_count), item[6])
            continue
        try:
            y, u, v = check_particles(*item[1:4])
            concentration = check_concentration(item[4], params.layer_count)
            source = item[5]
            source = np.zeros(params.layer_count) if source is None else check_profile("source", source,
                                                                                       params.layer_count)
        except ValueError as error:
            out[k] = error
            continue
        out[k] = (params, y, u, v, concentration, source, item[6])
    return out


def _solve_group(members, results, raise_on_failure, device=None):
    positions = [k for k, _ in members]
    items = [item for _, item in members]
    if device is not None and newton_on_device(device):  # the Newton loop on the device too, a thread per scene
        for k, result in zip(positions, solve_on_device(items, device, raise_on_failure)):
            results[k] = result
        return
    if len(items) == 1:  # nothing to batch: the scalar solve itself (the same numbers)
        params, y, u, v, concentration, source, initial = items[0]
        try:
            results[positions[0]] = solve_fluid(params, y, u, v, concentration, initial, source, raise_on_failure,
                                                device)
        except (ValueError, FluidConvergenceError) as error:
            results[positions[0]] = error
        return
    columns = [list(column) for column in zip(*items)][:6]
    if device is None:
        problem, errors = BatchProblem.build(*columns)
    else:
        from warpflow.fluid.device_grains import DeviceBatchProblem

        problem, errors = DeviceBatchProblem.build(*columns, device=device)
    if errors:
        for s, error in errors.items():
            results[positions[s]] = error
        keep = [s for s in range(len(items)) if s not in errors]
        if not keep:
            return
        problem = problem.take(keep)
        positions, items = [positions[s] for s in keep], [items[s] for s in keep]
    try:
        newton = _BatchNewton(problem, [item[6] for item in items])
        newton.iterate()
        for k, result in zip(positions, newton.results(raise_on_failure)):
            results[k] = result
    finally:
        if device is not None:
            problem.release()  # the device buffers go back to their pool


def solve_blocks(bands: np.ndarray, rhs: np.ndarray, starts, sizes):
    """Solve the tridiagonal blocks ``[start, start + size)`` of a block-diagonal system, each as if alone.

    ``bands`` (3, n) in ``solve_banded((1, 1))`` layout with zero coupling
    between the blocks, ``rhs`` (n,).  One ``solve_banded`` over the blocks
    whose entries are all finite; a block with a non-finite entry or a
    non-finite joint solution, and every block when the joint system is
    singular, is solved alone.

    Returns:
        ``(x, errors)``: x over the blocks' columns, concatenated; errors maps
        a block's position to the exception its own ``solve_banded`` raised.
    """
    sizes = np.asarray(sizes, dtype=np.int64)
    columns = ranges(starts, sizes)
    a, b = bands[:, columns], rhs[columns]
    offsets = np.cumsum(sizes) - sizes
    finite = np.logical_and.reduceat(np.isfinite(a).all(axis=0) & np.isfinite(b), offsets)
    x = np.empty(columns.size)
    alone = list(np.flatnonzero(~finite))
    joint = np.flatnonzero(finite)
    if joint.size:
        inside = ranges(offsets[joint], sizes[joint])
        try:
            solution = scipy.linalg.solve_banded((1, 1), a[:, inside], b[inside])
        except (np.linalg.LinAlgError, ValueError):
            alone += list(joint)
        else:
            x[inside] = solution
            bad = ~np.logical_and.reduceat(np.isfinite(solution), np.cumsum(sizes[joint]) - sizes[joint])
            alone += list(joint[bad])
    errors = {}
    for k in sorted(alone):
        part = slice(int(offsets[k]), int(offsets[k] + sizes[k]))
        try:
            x[part] = scipy.linalg.solve_banded((1, 1), a[:, part], b[part])
        except (np.linalg.LinAlgError, ValueError) as error:
            errors[int(k)] = error
    return x, errors


class _BatchNewton:
    """solver.solve_fluid's Newton loop and line search for every scene of a :class:`BatchProblem`."""

    def __init__(self, problem: BatchProblem, initial):
        self.problem = problem
        params = problem.params
        count, size = problem.count, problem.lay_scene.size
        self.slices = problem.scene_slices
        self._cache: dict = {}
        L = problem.layer
        at_rest, _ = problem.drag(np.zeros(size), with_jacobian=False)
        drive, rest = problem.segment_max(np.abs(L["driving"])), problem.segment_max(np.abs(at_rest))
        source = problem.segment_max(np.abs(L["source"]))
        self.force_scale = [max(abs(p.driving_force), float(drive[s]), float(rest[s]), float(source[s]))
                            for s, p in enumerate(params)]
        self.residual_scale = [f * p.depth / p.layer_height for f, p in zip(self.force_scale, params)]
        self.target_list = [p.tolerance * r for p, r in zip(params, self.residual_scale)]
        self.target = np.array(self.target_list)
        self.max_iterations = np.array([p.max_iterations for p in params], dtype=np.int64)
        # the accepted point (U, R, J and the drag reaction D), the trial point, the line search's best point
        self.U, self.R, self.J, self.D = np.zeros(size), np.zeros(size), np.zeros((3, size)), at_rest.copy()
        self.delta = np.zeros(size)
        self.TU, self.TR, self.TJ, self.TD = np.zeros(size), np.zeros(size), np.zeros((3, size)), np.zeros(size)
        self.BU, self.BR, self.BJ, self.BD = np.zeros(size), np.zeros(size), np.zeros((3, size)), np.zeros(size)
        self.norm, self.best_norm, self.tnorm = np.zeros(count), np.zeros(count), np.zeros(count)
        self.slope0, self.step = np.zeros(count), np.zeros(count)
        self.short, self.long = np.zeros(count), np.ones(count)
        self.has_best = np.zeros(count, dtype=bool)
        self.bisections = np.zeros(count, dtype=np.int64)
        self.smallest = np.ones(count)
        self.iterations = np.zeros(count, dtype=np.int64)
        self.phase = np.full(count, _DONE)
        self.history = [[] for _ in range(count)]
        self.steps = [[] for _ in range(count)]
        self.failure = [""] * count
        self.error: list = [None] * count
        self.converged = np.zeros(count, dtype=bool)
        self._start(initial)

    # ------------------------------------------------------------------ helpers
    def _take(self, scenes: np.ndarray) -> BatchProblem:
        key = scenes.tobytes()
        if key not in self._cache:
            self._cache = {key: self.problem.take(scenes)}  # the pending set only shrinks or changes: keep one
        return self._cache[key]

    def _layers(self, scenes) -> np.ndarray:
        flag = np.zeros(self.problem.count, dtype=bool)
        flag[scenes] = True
        return flag[self.problem.lay_scene]

    def _fail(self, s: int, failure: str) -> None:
        self.failure[s] = failure
        self.phase[s] = _DONE

    def _accept(self, scenes, steps, source) -> None:
        """Scenes take the point of ``source`` ('trial' or 'best') after a step of the given lengths."""
        if not len(scenes):
            return
        mask = self._layers(scenes)
        U, R, J, D, norm = (self.TU, self.TR, self.TJ, self.TD, self.tnorm) if source == "trial" else (
            self.BU, self.BR, self.BJ, self.BD, self.best_norm)
        self.U[mask], self.R[mask], self.J[:, mask], self.D[mask] = U[mask], R[mask], J[:, mask], D[mask]
        self.norm[scenes] = norm[scenes]
        steps = np.asarray(steps, dtype=np.float64)
        self.smallest[scenes] = np.minimum(self.smallest[scenes], steps)  # min(smallest, step), per scene
        for s, step, value in zip(scenes.tolist(), steps.tolist(), self.norm[scenes].tolist()):
            self.steps[s].append(step)
            self.history[s].append(value)
        self.iterations[scenes] += 1
        self.phase[scenes] = _READY

    # ------------------------------------------------------------------ the solve
    def _start(self, initial) -> None:
        """solve_fluid up to the loop: U = 0 without a driving force, else the better of the two starts."""
        problem = self.problem
        for s, scale in enumerate(self.force_scale):
            if scale == 0.0:
                self.history[s] = [0.0]
                self.converged[s] = True
        live = np.flatnonzero(np.array(self.force_scale) != 0.0)
        if not live.size:
            return
        with np.errstate(over="ignore", invalid="ignore"):
            sub = self._take(live)
            U = sub.initial_profile()
            R, J = sub.residual(U)
            norm = sub.segment_max(np.abs(R))
            self.U[sub.layers], self.R[sub.layers], self.J[:, sub.layers] = U, R, J
            self.D[sub.layers] = sub.reaction
            self.norm[live] = norm
            warm_scenes, warm_values = [], []
            for s in live:
                if initial[s] is None:
                    continue
                try:
                    warm = check_profile("initial_velocity", initial[s], problem.params[s].layer_count).copy()
                except ValueError as error:
                    self.error[s] = error
                    continue
                warm_values.append(warm)
                warm_scenes.append(s)
            if warm_scenes:
                warm_scenes = np.array(warm_scenes, dtype=np.int64)
                sub = problem.take(warm_scenes)
                U = np.concatenate(warm_values)
                R, J = sub.residual(U)
                norm = sub.segment_max(np.abs(R))
                better = []
                for k, s in enumerate(warm_scenes):
                    warm_norm, start_norm = float(norm[k]), float(self.norm[s])
                    if not math.isfinite(warm_norm):
                        self.error[s] = ValueError(NON_FINITE_WARM_START)
                    elif warm_norm <= start_norm or not math.isfinite(start_norm):
                        better.append(k)
                if better:
                    mask = np.isin(sub.lay_scene, better)
                    layers = sub.layers[mask]
                    self.U[layers], self.R[layers], self.J[:, layers] = U[mask], R[mask], J[:, mask]
                    self.D[layers] = sub.reaction[mask]
                    self.norm[warm_scenes[better]] = norm[better]
        for s in live:
            if self.error[s] is not None:
                continue
            if not math.isfinite(float(self.norm[s])):
                self.error[s] = FluidConvergenceError(NON_FINITE_INITIAL)
                continue
            self.history[s] = [float(self.norm[s])]
            self.phase[s] = _READY

    def iterate(self) -> None:
        """Rounds of: Newton steps of the scenes at an accepted point, one evaluation of every pending trial."""
        with np.errstate(over="ignore", invalid="ignore"):
            while True:
                ready = np.flatnonzero(self.phase == _READY)
                if ready.size:
                    going = self.norm[ready] > self.target[ready]  # while norm > target
                    done = ready[~going]
                    self.converged[done] = True
                    self.phase[done] = _DONE
                    ready = ready[going]
                    for s in ready[self.iterations[ready] >= self.max_iterations[ready]]:
                        self._fail(s, iteration_limit_failure(self.problem.params[s]))
                    ready = ready[self.iterations[ready] < self.max_iterations[ready]]
                    if ready.size:
                        self._newton(ready)
                pending = np.flatnonzero((self.phase == _FIRST) | (self.phase == _BISECT))
                if not pending.size:
                    return
                self._evaluate(pending)

    def _newton(self, scenes: np.ndarray) -> None:
        """The Newton steps of ``scenes`` (one joint tridiagonal solve), then the full-step trial of each."""
        problem = self.problem
        sizes = problem.layer_count[scenes]
        x, errors = solve_blocks(self.J, -self.R, problem.lay_off[scenes], sizes)
        self.delta[ranges(problem.lay_off[scenes], sizes)] = x
        finite = np.logical_and.reduceat(np.isfinite(x), np.cumsum(sizes) - sizes)
        for k, s in enumerate(scenes):
            part = self.slices[s]
            if k in errors:
                self._fail(s, singular_failure(errors[k]))
            elif not finite[k]:
                self._fail(s, NON_FINITE_STEP)
            else:
                slope = -float(np.dot(self.R[part], self.delta[part]))
                if not (slope < 0.0):
                    self._fail(s, LINE_SEARCH_FAILURE)
                    continue
                self.slope0[s] = slope
                self.step[s] = 1.0
                self.phase[s] = _FIRST

    def _evaluate(self, pending: np.ndarray) -> None:
        """One residual evaluation at every pending trial point, then each line search's next move."""
        sub = self._take(pending)
        layers = sub.layers
        self.TU[layers] = self.U[layers] + self.step[pending][sub.lay_scene] * self.delta[layers]
        R, J = sub.residual(self.TU[layers])
        self.TR[layers], self.TJ[:, layers], self.TD[layers] = R, J, sub.reaction
        self.tnorm = np.zeros(self.problem.count)
        self.tnorm[pending] = sub.segment_max(np.abs(R))
        delta, slices = self.delta, self.slices
        slope = np.array([-float(np.dot(R[part], delta[slices[s]])) for part, s in zip(sub.scene_slices, pending)])
        norm, slope0, step = self.tnorm[pending], self.slope0[pending], self.step[pending]
        finite = np.isfinite(norm) & np.isfinite(slope)
        first = self.phase[pending] == _FIRST
        full = first & finite & ((norm <= (1.0 - _ARMIJO) * self.norm[pending]) | (slope <= _ARMIJO * slope0))
        bisect = ~first
        too_long = bisect & (~finite | (slope > _ARMIJO * slope0))
        shorter = bisect & ~too_long & (slope < _CURVATURE * slope0)
        good = bisect & ~too_long & ~shorter
        accept = full | good
        self._accept(pending[accept], step[accept], "trial")
        fresh = pending[first & ~full]
        self.short[fresh], self.long[fresh] = 0.0, 1.0
        self.has_best[fresh] = False
        self.bisections[fresh] = 0
        self.long[pending[too_long]] = step[too_long]
        kept = pending[shorter]
        if kept.size:
            mask = self._layers(kept)
            self.BU[mask], self.BR[mask], self.BJ[:, mask] = self.TU[mask], self.TR[mask], self.TJ[:, mask]
            self.BD[mask] = self.TD[mask]
            self.best_norm[kept] = self.tnorm[kept]
            self.short[kept] = step[shorter]
            self.has_best[kept] = True
        self._bisect(pending[(first & ~full) | too_long | shorter])

    def _bisect(self, scenes: np.ndarray) -> None:
        """The next bisection of each line search, or its end (the best point found, or a failure)."""
        if not scenes.size:
            return
        short, long_ = self.short[scenes], self.long[scenes]
        step = 0.5 * (short + long_)
        stop = (self.bisections[scenes] >= _BISECTIONS) | (step < _MIN_STEP) | (long_ - short <= 1e-15 * long_)
        going = scenes[~stop]
        self.bisections[going] += 1
        self.step[going] = step[~stop]
        self.phase[going] = _BISECT
        ended = scenes[stop]
        found = ended[self.has_best[ended]]
        self._accept(found, self.short[found], "best")
        for s in ended[~self.has_best[ended]]:
            self._fail(s, LINE_SEARCH_FAILURE)

    # ------------------------------------------------------------------ results
    def results(self, raise_on_failure: bool) -> list:
        """Each scene's FluidSolution, or the exception its solve_fluid raises."""
        problem = self.problem
        out: list = list(self.error)
        wanted = [s for s in range(problem.count) if self.error[s] is None
                  and (self.converged[s] or not raise_on_failure)]
        messages = {}
        for s in range(problem.count):
            if self.error[s] is not None:
                continue
            params, steps, history = problem.params[s], self.steps[s], self.history[s]
            norm = float(self.norm[s])
            if self.force_scale[s] == 0.0:
                messages[s] = NO_DRIVING_MESSAGE
            elif self.converged[s]:
                messages[s] = converged_message(len(steps), norm, self.target_list[s])
            else:
                message = failure_message(params, self.failure[s], len(steps), norm, self.residual_scale[s],
                                          self.target_list[s], float(self.smallest[s]), history)
                if raise_on_failure:
                    out[s] = FluidConvergenceError(message)
                messages[s] = message
        if not wanted:
            return out
        sub = problem.take(np.array(wanted, dtype=np.int64))
        U = self.U[sub.layers]
        stress, _ = sub.stress(U)
        reaction = self.D[sub.layers]  # the drag reaction of the evaluation at U (at rest: of U = 0)
        particle_stress = sub.integral_from_surface(-reaction)
        sink = sub.wall_sink(U)
        wall_stress = None
        if sink is not None:
            per_layer = np.zeros(U.size)
            per_layer[sink[0]] = sink[1]
            wall_stress = sub.integral_from_surface(per_layer)
        for k, s in enumerate(wanted):
            layers, faces = sub.scene_layers(k), sub.scene_faces(k)
            has_walls = problem.params[s].side_wall_friction != "none"
            out[s] = FluidSolution(
                velocity=readonly(U[layers].copy()),
                fluid_stress=readonly(stress[faces].copy()),
                particle_stress=readonly(particle_stress[faces].copy()),
                drag_reaction=readonly(reaction[layers].copy()),
                iterations=len(self.steps[s]),
                residual_history=tuple(float(r) for r in self.history[s]),
                step_lengths=tuple(self.steps[s]),
                residual_scale=float(self.residual_scale[s]),
                converged=bool(self.converged[s]),
                message=messages[s],
                wall_stress=readonly(wall_stress[faces].copy()) if has_walls else None,
            )
        return out

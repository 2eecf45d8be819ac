"""Newton's method for the fluid profile U_j, eqs (9), (11), (12) of model.md, and the stress split, eqs (15)-(16).

Newton steps with the exact tridiagonal Jacobian of
:mod:`warpflow.fluid.residual`, globalised by a line search on the strictly
convex energy whose gradient the residual is; :func:`total_stress`, the
integral of the driving term, is what tau_f + tau_p of a solution adds up to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from warpflow.fluid.checks import check_concentration, check_particles, check_profile, readonly
from warpflow.fluid.params import FluidParams
from warpflow.fluid.residual import FluidProblem

__all__ = ["FluidConvergenceError", "FluidSolution", "solve_fluid", "total_stress"]

#: Armijo sufficient-decrease constant of the Newton line search.
_ARMIJO = 1.0e-4
#: Curvature constant (the step must flatten the energy slope to this
#: fraction of its initial value, or to the minimum).
_CURVATURE = 0.9
#: Smallest step length the line search tries (2**-100: the first Newton
#: step from a profile with zero shear is ~eps/S times too long).
_MIN_STEP = 2.0**-100

#: The messages of the solve, shared with the batched solve (:mod:`warpflow.fluid.batched`).
NO_DRIVING_MESSAGE = "no driving force: U = 0 exactly"
NON_FINITE_WARM_START = "initial_velocity: gives a non-finite residual"
NON_FINITE_INITIAL = ("fluid Newton solve failed: the stress-only initial profile gives a "
                      "non-finite residual; pass initial_velocity")
LINE_SEARCH_FAILURE = (f"line search found no step length in [{_MIN_STEP:.3g}, 1] that lowers max|R| or "
                       f"the fluid energy (rounding level?)")
NON_FINITE_STEP = "non-finite Newton step"


def iteration_limit_failure(params: FluidParams) -> str:
    """What failed when Newton ran out of iterations."""
    return f"no convergence in max_iterations = {params.max_iterations} Newton steps"


def singular_failure(error: Exception) -> str:
    """What failed when ``solve_banded`` raised ``error``."""
    return f"singular Jacobian ({error})"


def converged_message(iterations: int, norm: float, target: float) -> str:
    """The message of a converged solve."""
    return f"converged in {iterations} Newton steps: max|R| = {norm:.3e} <= {target:.3e}"


def failure_message(params: FluidParams, failure: str, iterations: int, norm: float, residual_scale: float,
                    target: float, smallest_step: float, history) -> str:
    """The message of a failed solve (the :class:`FluidConvergenceError`'s)."""
    return (f"fluid Newton solve failed: {failure}; tried {iterations} iterations (max_iterations = "
            f"{params.max_iterations}), last max|R| = {norm:.3e} N/m^3, tolerance {params.tolerance:.1e} x "
            f"residual scale {residual_scale:.3e} = {target:.3e} N/m^3, line-search step damping down to "
            f"{_MIN_STEP:.3g} (smallest accepted step {smallest_step:.3g}); residual history "
            f"{[f'{r:.2e}' for r in history[-6:]]}")


class FluidConvergenceError(RuntimeError):
    """Newton's method for the fluid profile did not converge."""


@dataclass(frozen=True)
class FluidSolution:
    """Result of :func:`solve_fluid` (arrays are read-only).

    Attributes:
        velocity: U_j at the cell centres [m/s], shape (M,).
        fluid_stress: tau_f at faces 0..M (eq 11) [Pa], shape (M + 1,).
        particle_stress: tau_p at faces 0..M, the drag on the particles
            integrated from the surface down, tau_p(y) = int_y^h nu_g F_p dy
            (eq 16) [Pa], shape (M + 1,).
        drag_reaction: D_j, drag reaction on the fluid per volume [N/m^3].
        iterations: Newton steps taken.
        residual_history: max_j |R_j| before each step and at the end [N/m^3].
        step_lengths: line-search step length of each Newton step [-].
        residual_scale: the scale the tolerance is relative to [N/m^3].
        converged: whether max_j |R_j| <= tolerance * residual_scale.
        message: what happened, in words.
        wall_stress: the side-wall sink integrated from the surface down,
            int_y^h phi_f (2/W) tau_w dy [Pa] at faces 0..M, or ``None``
            without side-wall friction; then tau_f + tau_p + wall_stress is
            :func:`total_stress`.
    """

    velocity: np.ndarray
    fluid_stress: np.ndarray
    particle_stress: np.ndarray
    drag_reaction: np.ndarray
    iterations: int
    residual_history: tuple
    step_lengths: tuple
    residual_scale: float
    converged: bool
    message: str = field(default="")
    wall_stress: np.ndarray | None = field(default=None)


def _integral_from_surface(per_volume: np.ndarray, layer_height: float) -> np.ndarray:
    """int_y^{y_s} of a layer-wise constant force per volume at faces 0..M [Pa] (0 at the surface)."""
    return np.concatenate((np.cumsum(per_volume[::-1])[::-1] * layer_height, [0.0]))


def _initial_profile(problem: FluidProblem) -> np.ndarray:
    """Stress-only guess: tau from the driving terms alone, U integrated up."""
    dy = problem.layer_height
    forcing = problem.driving + problem.source
    stress = _integral_from_surface(forcing, dy)
    coefficient = problem.stress_coefficient
    if problem.viscous is not None:  # K S|S| + V S = tau: S = 2 tau / (V + sqrt(V^2 + 4 K |tau|))
        viscous = problem.viscous
        with np.errstate(divide="ignore", invalid="ignore"):
            denominator = viscous + np.sqrt(viscous**2 + 4.0 * coefficient * np.abs(stress))
            rates = np.where(denominator > 0.0, 2.0 * stress / np.where(denominator > 0.0, denominator, 1.0), 0.0)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            rates = np.where(coefficient > 0.0, np.sign(stress) * np.sqrt(np.abs(stress) / coefficient), 0.0)
    velocity = np.empty(problem.params.layer_count)
    velocity[0] = 0.5 * dy * rates[0]
    velocity[1:] = velocity[0] + np.cumsum(rates[1:-1]) * dy
    return velocity


def _line_search(problem: FluidProblem, velocity: np.ndarray, residual: np.ndarray, norm: float,
                 delta: np.ndarray):
    """Step length along the Newton step ``delta``.

    The discrete eq (9) is R = -grad E / dy of the energy [J/m^2 per unit
    width and period]

        E(U) = dy/2 Phi_0(S_0) + sum_{f=1}^{M-1} dy Phi_f(S_f)
               - sum_j dy (G_j + source_j) U_j + sum_p Psi_p(U_p),

    with Phi_f(S) = K_f ((S^2 + eps^2)^(3/2) - eps^3) / 3 (+ V_f S^2 / 2 with
    the viscous stress; its derivative is tau_f) and Psi_p the potential of
    the drag reaction (derivative F_x,p / (L W)), plus dy sum_j Omega_j(U_j)
    with the side walls (derivative the sink W_j), all convex since tau(S),
    F_x(U_p) and tau_w(U) are increasing.  E is
    strictly convex (eps > 0), so phi(step) = E(U + step delta) is convex
    with phi'(0) = -dy R.delta < 0 and phi'(step) = -dy R(U + step delta).delta
    increasing; only phi' is evaluated, which is free of the cancellation
    that evaluating E itself would suffer near convergence.

    Accepts step 1 when max|R| drops by (1 - 1e-4) (keeps Newton's quadratic
    convergence) or phi'(1) <= 1e-4 phi'(0) (Armijo on E); otherwise bisects
    for phi'(step) in [0.9 phi'(0), 1e-4 phi'(0)] (Armijo and curvature
    conditions); falls back to the longest step found with
    phi' < 0.9 phi'(0), which lowers E too.

    Returns:
        ``(step, U, R, bands, max|R|)`` of the accepted point, or ``None``.
    """

    def evaluate(step):
        trial = velocity + step * delta
        trial_residual, trial_bands = problem.residual(trial)
        trial_norm = float(np.max(np.abs(trial_residual)))
        slope = -float(np.dot(trial_residual, delta))  # phi'(step) / dy
        return trial, trial_residual, trial_bands, trial_norm, slope

    initial_slope = -float(np.dot(residual, delta))
    if not (initial_slope < 0.0):
        return None
    point = evaluate(1.0)
    finite = math.isfinite(point[3]) and math.isfinite(point[4])
    if finite and (point[3] <= (1.0 - _ARMIJO) * norm or point[4] <= _ARMIJO * initial_slope):
        return (1.0,) + point[:4]
    short, long_ = 0.0, 1.0  # phi' < 0.9 phi'(0) at short, phi' > 1e-4 phi'(0) (or not finite) at long
    best = None
    for _ in range(200):
        step = 0.5 * (short + long_)
        if step < _MIN_STEP or long_ - short <= 1e-15 * long_:
            break
        point = evaluate(step)
        slope = point[4]
        if not (math.isfinite(point[3]) and math.isfinite(slope)) or slope > _ARMIJO * initial_slope:
            long_ = step
        elif slope < _CURVATURE * initial_slope:
            short, best = step, point
        else:
            return (step,) + point[:4]
    if best is None:
        return None
    return (short,) + best[:4]


def solve_fluid(params: FluidParams, particle_y, particle_u, particle_v, concentration, initial_velocity=None,
                source=None, raise_on_failure: bool = True, device=None) -> FluidSolution:
    """Solve the steady layer-averaged fluid equations (9), (11), (12) for U.

    Newton's method on :func:`~warpflow.fluid.residual.fluid_residual` with
    the exact tridiagonal Jacobian (stress and drag reaction, including
    dC_D/dRe), solved by ``scipy.linalg.solve_banded((1, 1), ...)``.  Globalisation: the discrete
    equations are the stationarity conditions of a strictly convex energy
    E(U) (R = -grad E / dy, see :func:`_line_search`), so the Newton step is
    a descent direction of E from any profile.  The full step is taken when
    it lowers max|R| by the Armijo factor (1 - 1e-4) or satisfies Armijo on
    E; otherwise the step length is bisected (down to 2**-100) until the
    slope of E along the step is between 1e-4 and 0.9 of its initial value.
    This converges from any warm start, including U = 0 where the
    regularised Jacobian is nearly singular.

    Convergence: max_j |R_j| <= tolerance * residual_scale with
    residual_scale = F h / dy, F = max(|rho g sin(theta)|, max|G_j|,
    max|D_j(U=0)|, max|source_j|) the largest force per volume driving the
    fluid: F h / dy is the size of each stress-divergence term, so the
    tolerance is relative to what rounding can resolve.  When F = 0 (no
    slope, no source, no particle moving streamwise) U = 0 is the exact
    solution and is returned without iterating.

    Args:
        params: the fluid parameters.
        particle_y, particle_u, particle_v: particle centre heights [m] and
            velocities [m/s], shape (N,) each (N may be 0).
        concentration: C_j of the layers [-], shape (M,), in [0, 1)
            (from :class:`~warpflow.fluid.layers.LayerAverager`).
        initial_velocity: warm start U [m/s], shape (M,).  Newton starts
            from it unless the stress-only profile (tau from the driving
            terms without drag, exact in clear water) has a smaller max|R|,
            which guards against poor warm starts (Newton on the S|S| law
            converges slowly from profiles with the wrong shear sign).
        source: optional extra force per volume per layer [N/m^3], shape (M,).
        raise_on_failure: raise :class:`FluidConvergenceError` when Newton
            fails (default); otherwise return the last iterate with
            ``converged=False``.
        device: a Warp device for the grains' drag and its reaction
            (:func:`~warpflow.fluid.device_grains.scalar_problem`: the numbers of
            ``solve_fluid_batch(..., device=device)``), or None (numpy).

    Returns:
        The :class:`FluidSolution`.

    Raises:
        ValueError: invalid inputs (the message names the field).
        FluidConvergenceError: no convergence within ``max_iterations`` or the
            line search could not reduce the residual.
    """
    if not isinstance(params, FluidParams):
        raise ValueError(f"params: must be a FluidParams, got {type(params).__name__}")
    if device is None:
        problem = FluidProblem(params, particle_y, particle_u, particle_v, concentration, source)
    else:
        from warpflow.fluid.device_grains import newton_on_device, scalar_problem

        if newton_on_device(device):
            return _solve_on_device(params, particle_y, particle_u, particle_v, concentration, initial_velocity,
                                    source, raise_on_failure, device)
        problem = scalar_problem(params, particle_y, particle_u, particle_v, concentration, source, device)
    try:
        return _solve_problem(problem, params, initial_velocity, raise_on_failure)
    finally:
        if device is not None:
            problem.release()  # the device buffers go back to their pool


def _solve_on_device(params, particle_y, particle_u, particle_v, concentration, initial_velocity, source,
                     raise_on_failure, device) -> FluidSolution:
    """solve_fluid with its Newton loop on the device (:func:`~warpflow.fluid.device_newton.solve_on_device`)."""
    from warpflow.fluid.device_newton import solve_on_device

    y, u, v = check_particles(particle_y, particle_u, particle_v)
    concentration = check_concentration(concentration, params.layer_count)
    source = np.zeros(params.layer_count) if source is None else check_profile("source", source, params.layer_count)
    result = solve_on_device([(params, y, u, v, concentration, source, initial_velocity)], device,
                             raise_on_failure)[0]
    if isinstance(result, Exception):
        raise result
    return result


def _solve_problem(problem, params: FluidParams, initial_velocity, raise_on_failure: bool) -> FluidSolution:
    """solve_fluid on a built :class:`~warpflow.fluid.residual.FluidProblem`."""
    layer_count = params.layer_count
    dy = problem.layer_height

    zero_velocity = np.zeros(layer_count)
    drag_at_rest, _ = problem.drag(zero_velocity, with_jacobian=False)
    force_scale = max(abs(params.driving_force), float(np.max(np.abs(problem.driving))),
                      float(np.max(np.abs(drag_at_rest))), float(np.max(np.abs(problem.source))))
    residual_scale = force_scale * params.depth / dy
    target = params.tolerance * residual_scale

    def finish(velocity, history, steps, converged, message):
        stress, _ = problem.stress(velocity)
        reaction, _ = problem.drag(velocity, with_jacobian=False)
        particle_stress = _integral_from_surface(-reaction, dy)
        sink, _ = problem.wall_sink(velocity)
        wall_stress = None if sink is None else readonly(_integral_from_surface(sink, dy))
        return FluidSolution(
            velocity=readonly(velocity.copy()),
            fluid_stress=readonly(stress),
            particle_stress=readonly(particle_stress),
            drag_reaction=readonly(reaction),
            iterations=len(steps),
            residual_history=tuple(float(r) for r in history),
            step_lengths=tuple(steps),
            residual_scale=float(residual_scale),
            converged=converged,
            message=message,
            wall_stress=wall_stress,
        )

    if force_scale == 0.0:
        return finish(zero_velocity, [0.0], [], True, NO_DRIVING_MESSAGE)

    with np.errstate(over="ignore", invalid="ignore"):
        velocity = _initial_profile(problem)
        residual, bands = problem.residual(velocity)
        norm = float(np.max(np.abs(residual)))
        if initial_velocity is not None:
            warm = check_profile("initial_velocity", initial_velocity, layer_count).copy()
            warm_residual, warm_bands = problem.residual(warm)
            warm_norm = float(np.max(np.abs(warm_residual)))
            if not math.isfinite(warm_norm):
                raise ValueError(NON_FINITE_WARM_START)
            if warm_norm <= norm or not math.isfinite(norm):
                velocity, residual, bands, norm = warm, warm_residual, warm_bands, warm_norm
        if not math.isfinite(norm):
            raise FluidConvergenceError(NON_FINITE_INITIAL)
        history = [norm]
        steps = []
        smallest_step = 1.0
        failure = ""
        while norm > target:
            if len(steps) >= params.max_iterations:
                failure = iteration_limit_failure(params)
                break
            try:
                delta = scipy.linalg.solve_banded((1, 1), bands, -residual)
            except (np.linalg.LinAlgError, ValueError) as error:
                failure = singular_failure(error)
                break
            if not np.all(np.isfinite(delta)):
                failure = NON_FINITE_STEP
                break
            found = _line_search(problem, velocity, residual, norm, delta)
            if found is None:
                failure = LINE_SEARCH_FAILURE
                break
            step, trial, trial_residual, trial_bands, trial_norm = found
            smallest_step = min(smallest_step, step)
            velocity, residual, bands, norm = trial, trial_residual, trial_bands, trial_norm
            steps.append(step)
            history.append(norm)

    if not failure:
        return finish(velocity, history, steps, True, converged_message(len(steps), norm, target))
    message = failure_message(params, failure, len(steps), norm, residual_scale, target, smallest_step, history)
    if raise_on_failure:
        raise FluidConvergenceError(message)
    return finish(velocity, history, steps, False, message)


def total_stress(y, concentration, params: FluidParams) -> np.ndarray:
    """Integral of the fluid driving term from y to the surface [Pa].

    int_y^{y_s} G(C) dy' with G = rho g sin(theta) (1 - beta C) and C constant
    in each layer (the discrete C_j).  In clear water (or beta = 0) this is
    rho g sin(theta) (h - (y - y_b)), the total shear stress of model.md; the
    solution splits it as tau_f + tau_p (eqs (15)-(16)).  Heights outside
    [y_b, y_s] are clipped to that range.

    Args:
        y: heights [m], any shape.
        concentration: C_j [-], shape (M,).
        params: the fluid parameters.
    """
    concentration = check_profile("concentration", concentration, params.layer_count)
    dy = params.layer_height
    driving = params.driving(concentration)
    at_faces = _integral_from_surface(driving, dy)
    y = np.asarray(y, dtype=np.float64)
    position = np.clip((y - params.bed_y) / dy, 0.0, float(params.layer_count))
    cell = np.minimum(np.floor(position).astype(np.int64), params.layer_count - 1)
    return at_faces[cell + 1] + driving[cell] * (cell + 1 - position) * dy

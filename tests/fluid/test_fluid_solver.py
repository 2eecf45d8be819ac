"""Newton solve of eqs (9), (11), (12) and the stress split of eqs (15)-(16) (warpflow/fluid/solver.py).

Tolerances are stated per test with where they come from; the solver's own
tolerance and the integrated bound are in fluid_cases.py.
"""

import math
import re

import numpy as np
import pytest
from fluid_cases import DEPTH, DIAMETER, SLOPE, concentration_of, make_params, random_particles, stress_tolerance

from warpflow.derived import DRAG_LAWS, GRAVITY_OPTIONS
from warpflow.fluid.drag import drag_speed_product, hindrance_factor
from warpflow.fluid.params import FluidParams
from warpflow.fluid.residual import fluid_residual
from warpflow.fluid.interpolation import interpolate_to_particles
from warpflow.fluid.solver import FluidConvergenceError, FluidSolution, solve_fluid, total_stress


# ---------------------------------------------------------------------------
# Clear water: the mixing-length log law
# ---------------------------------------------------------------------------


def clear_water_velocity(height, depth, roughness, gravity, slope, karman=0.4):
    """Analytic U of tau = rho g sin(theta)(h - y'), l = kappa (y' + z0).

    dU/dy' = u* sqrt(1 - y'/h) / (kappa (y' + z0)), u* = sqrt(g sin(theta) h).
    With w = sqrt(1 - y'/h): y' + z0 = h (a^2 - w^2), a^2 = (h + z0)/h and
    dy' = -2 h w dw, so dU = -(2 u*/kappa) w^2/(a^2 - w^2) dw
    = (u*/kappa) d[2w - a ln((a + w)/(a - w))]; U(0) = 0 fixes
    U = (u*/kappa)(F(w) - F(1)), F(w) = 2w - a ln((a + w)/(a - w)).
    """
    friction = math.sqrt(gravity * math.sin(slope) * depth)
    a = math.sqrt((depth + roughness) / depth)

    def antiderivative(w):
        return 2 * w - a * np.log((a + w) / (a - w))

    w = np.sqrt(1.0 - height / depth)
    return friction / karman * (antiderivative(w) - antiderivative(1.0))


@pytest.mark.parametrize("roughness, layer_counts", [
    (DIAMETER / 30, (400, 800, 1600, 3200)),  # the default z0 = d/30: asymptotic once dy < z0
    (DEPTH / 20, (25, 50, 100, 200, 400)),
])
def test_clear_water_log_law_second_order(roughness, layer_counts):
    """No particles, capped mixing length: U_j against the analytic U(y_j).

    The nodal values of this cell-centred scheme are point values at the
    centres (U_j = U_{j-1} + S_{j-1/2} dy integrates the exact face shear by
    the midpoint rule, U_0 = S_0 dy/2), so the max error at the centres is
    the fair norm.  Observed order 2 +- 0.3 over each refinement; the
    fluid stress is rho g sin(theta)(h - y') to the solver tolerance.
    """
    errors = []
    for layer_count in layer_counts:
        params = make_params(layer_count=layer_count, roughness_height=roughness, bed_mixing_length="linear")
        solution = solve_fluid(params, [], [], [], np.zeros(layer_count))
        # In clear water the discrete problem is explicit (tau from the driving
        # term, then S, then U): the stress-only initial profile solves it.
        assert solution.iterations == 0 and solution.converged
        exact = clear_water_velocity(params.grid.cell_centres(), DEPTH, roughness, params.gravity, SLOPE)
        errors.append(np.max(np.abs(solution.velocity - exact)))
        faces = params.grid.face_heights()
        linear = params.driving_force * (DEPTH - faces)
        assert np.max(np.abs(solution.fluid_stress - linear)) <= stress_tolerance(params, solution)
        assert np.all(solution.particle_stress == 0.0)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    print("clear water errors", errors, "orders", orders)
    assert np.all(np.abs(orders - 2.0) <= 0.3), orders
    assert errors[-1] < 1e-3 * np.max(exact)


@pytest.mark.parametrize("drag_law", DRAG_LAWS)
def test_newton_from_poor_starts(drag_law):
    """Particles at rest in the lower 60 % (strong drag, so the stress-only
    initial profile is far off): from U = 0 (zero shear, where the
    regularised Jacobian is nearly singular and the first step is cut to
    ~1e-8 by the energy line search), from far-off profiles and from the
    default start, Newton reaches the same profile: to 1e-8 of max U (the
    1e-10 residual tolerance times the Jacobian's condition in these units)."""
    rng = np.random.default_rng(9)
    params = make_params(layer_count=100, drag_law=drag_law, hindrance_exponent=2.0)
    y, _, v = random_particles(rng, 600, params, high=0.6)
    u = np.zeros(600)
    concentration = concentration_of(y, params)
    reference = solve_fluid(params, y, u, v, concentration)
    for start in (np.zeros(100), np.full(100, 5.0), np.linspace(0.0, -2.0, 100), 1.5 * reference.velocity,
                  0.1 * reference.velocity):
        solution = solve_fluid(params, y, u, v, concentration, initial_velocity=start)
        print("start", start[:2], "iterations", solution.iterations, "steps", solution.step_lengths)
        assert solution.converged
        np.testing.assert_allclose(solution.velocity, reference.velocity, rtol=0,
                                   atol=1e-8 * np.max(reference.velocity))


def test_newton_converges_where_a_grain_sits_at_the_schiller_naumann_switch():
    """One 6 mm grain at mid-depth, its velocity stepped through the window where its equilibrium slip is at
    Re ~ 1000 (201 values in 0.265..0.269 m/s): every solve converges.  With the textbook switch at Re = 1000
    (a 0.4 % jump of C_D) the drag reaction jumps across the root and Newton cycles for 25 of these 201 (the
    failure of the Frey run 6 scene at t = 3.35 s); the continuous max form has a root for every state."""
    params = make_params(layer_count=20, diameter=6e-3, depth=0.03, periodic_length=0.03, slope=0.01,
                         drag_law="schiller_naumann", hindrance_exponent=0.0)
    y, v = np.array([params.bed_y + 0.5 * params.depth]), np.zeros(1)
    concentration = concentration_of(y, params)
    reynolds = []
    for u in np.linspace(0.265, 0.269, 201):
        solution = solve_fluid(params, y, np.array([u]), v, concentration, raise_on_failure=False)
        assert solution.converged, (u, solution.message)
        fluid_velocity, _ = interpolate_to_particles(y, solution.velocity, concentration, params)
        reynolds.append((fluid_velocity[0] - u) * params.diameter / params.kinematic_viscosity)
    assert min(reynolds) < 1000 < max(reynolds)  # the window spans the textbook switch


def test_log_law_bed_face_on_coarse_grids():
    """bed_mixing_length='log_law' on the paper's case (z0 = d/30, dy >> z0):
    clear-water U within 2.5 % of the analytic maximum at M = 25 (observed
    1.6 %; the specified 'linear' bed face is off by > 50 % there), and it
    converges to the same analytic solution (orders 1.66, 1.82, 1.91 over
    M = 400..3200: still pre-asymptotic, so only > 1.5 is asserted)."""
    roughness = DIAMETER / 30
    coarse = {}
    for bed in ("linear", "log_law"):
        params = make_params(layer_count=25, bed_mixing_length=bed)
        solution = solve_fluid(params, [], [], [], np.zeros(25))
        exact = clear_water_velocity(params.grid.cell_centres(), DEPTH, roughness, params.gravity, SLOPE)
        coarse[bed] = np.max(np.abs(solution.velocity - exact)) / np.max(exact)
    assert coarse["log_law"] < 0.025 < 0.5 < coarse["linear"], coarse
    errors = []
    for layer_count in (400, 800, 1600, 3200):
        params = make_params(layer_count=layer_count, bed_mixing_length="log_law")
        solution = solve_fluid(params, [], [], [], np.zeros(layer_count))
        exact = clear_water_velocity(params.grid.cell_centres(), DEPTH, roughness, params.gravity, SLOPE)
        errors.append(np.max(np.abs(solution.velocity - exact)))
    orders = np.log2(np.array(errors[:-1]) / errors[1:])
    print("log-law bed face: coarse relative errors", coarse, "errors", errors, "orders", orders)
    assert np.all(orders > 1.5), orders


# ---------------------------------------------------------------------------
# Manufactured solution with particles
# ---------------------------------------------------------------------------


class Manufactured:
    """U(y), C(y) and particle velocities with the source that makes U exact.

    z = (y - y_b)/h.  U = U0 (z - z^4/4) (U = 0 at the bed, U' = 0 at the
    surface, U'' = U''' = 0 at the bed), C = 0.2 + 0.2 z^3 (C' = C'' = 0 at
    the bed), particles evenly spaced at P heights (P / M even, so the nodes
    fall between particles) moving at u_p = U - s0 sin^2(pi z), v_p = v0: the
    slip, and so the drag, vanishes quadratically at bed and surface.  Flat
    fields at the bed keep the one-sided bed flux (U_0/(dy/2)), the constant
    C_0 used for the bed face and the dropped wall share of the drag from
    spoiling the max-norm residual; the source is minus the continuous
    eq (9) evaluated at the centres, with d tau/dy by complex-step
    differentiation (exact to rounding).  Paper mixing length with fluid
    fraction, Dallavalle drag with hindrance n = 2, gravity option "paper".
    """

    velocity_scale = 1.0
    slip = 0.2
    normal_velocity = 0.05
    particle_count = 1280
    length = 0.2
    bed_y = 0.001

    def params(self, layer_count):
        return FluidParams(depth=DEPTH, layer_count=layer_count, diameter=DIAMETER, periodic_length=self.length,
                           slope=SLOPE, bed_y=self.bed_y, mixing_length="paper", fluid_fraction_in_stress=True,
                           drag_law="dallavalle", hindrance_exponent=2.0, gravity_option="paper")

    def velocity(self, y):
        z = (y - self.bed_y) / DEPTH
        return self.velocity_scale * (z - z**4 / 4)

    def concentration(self, y):
        z = (y - self.bed_y) / DEPTH
        return 0.2 + 0.2 * z**3

    def slip_velocity(self, y):
        return self.slip * np.sin(np.pi * (y - self.bed_y) / DEPTH) ** 2

    def particles(self):
        y = self.bed_y + (np.arange(self.particle_count) + 0.5) * DEPTH / self.particle_count
        return y, self.velocity(y) - self.slip_velocity(y), np.full(y.size, self.normal_velocity)

    def stress_derivative(self, y, params):
        step = 1e-30
        complex_y = y + 1j * step
        z = (complex_y - self.bed_y) / DEPTH
        shear = self.velocity_scale / DEPTH * (1 - z**3)
        concentration = 0.2 + 0.2 * z**3
        length = math.sqrt(params.k_f) * ((1 - concentration) / concentration) ** (1 / 3) * DIAMETER
        stress = (params.density * (1 - concentration) * length**2 * shear
                  * np.sqrt(shear**2 + params.slope_regularisation**2))
        return stress.imag / step

    def source(self, y, params):
        number_density = self.particle_count / (DEPTH * self.length * DIAMETER)
        slip = self.slip_velocity(y)
        speed = np.hypot(slip, self.normal_velocity)
        g, _ = drag_speed_product(speed, params.drag_law, params.drag_coefficient, DIAMETER,
                                  params.kinematic_viscosity)
        hindrance = hindrance_factor(self.concentration(y), params.hindrance_exponent)
        reaction = -number_density * params.drag_prefactor * hindrance * g * slip
        driving = params.driving_force * (1 - params.driving_beta * self.concentration(y))
        return -(self.stress_derivative(y, params) + driving + reaction)


def test_manufactured_solution_second_order():
    """Truncation error max_j |R_j(U(y_j))| and solution error
    max_j |U_j - U(y_j)| both fall as dy^2: observed orders 2 +- 0.3 over
    five refinements (M = 10..320)."""
    case = Manufactured()
    y, u, v = case.particles()
    residuals, errors = [], []
    for layer_count in (10, 20, 40, 80, 160, 320):
        params = case.params(layer_count)
        centres = params.grid.cell_centres()
        concentration = case.concentration(centres)
        source = case.source(centres, params)
        residual, _ = fluid_residual(case.velocity(centres), params, y, u, v, concentration, source)
        residuals.append(np.max(np.abs(residual)) / params.driving_force)
        solution = solve_fluid(params, y, u, v, concentration, source=source)
        errors.append(np.max(np.abs(solution.velocity - case.velocity(centres))))
    residual_orders = np.log2(np.array(residuals[:-1]) / residuals[1:])
    error_orders = np.log2(np.array(errors[:-1]) / errors[1:])
    print("manufactured residuals / (rho g sin)", residuals, "orders", residual_orders)
    print("manufactured errors [m/s]", errors, "orders", error_orders)
    assert np.all(np.abs(residual_orders - 2.0) <= 0.3), residual_orders
    assert np.all(np.abs(error_orders - 2.0) <= 0.3), error_orders


@pytest.mark.parametrize("layer_count", [10, 40])
def test_newton_converges_quadratically(layer_count, record_property):
    """From U = 0 on the manufactured problem: once the scaled residual
    r_k = max|R| / residual_scale is below 1e-4 (asymptotic range) and the
    next one above the rounding floor 1e-14, r_{k+1} / r_k^2 <= 1e4 (observed
    ~1e2-1e3; the constant grows with M like the Jacobian's condition number),
    for at least two steps, and the steps there are full Newton steps."""
    case = Manufactured()
    y, u, v = case.particles()
    params = case.params(layer_count)
    centres = params.grid.cell_centres()
    solution = solve_fluid(params, y, u, v, case.concentration(centres), initial_velocity=np.zeros(layer_count),
                           source=case.source(centres, params))
    scaled = np.array(solution.residual_history) / solution.residual_scale
    record_property("residual_history", solution.residual_history)
    print("Newton residual history [N/m^3]", solution.residual_history)
    print("scaled", scaled, "steps", solution.step_lengths)
    asymptotic = [k for k in range(len(scaled) - 1) if scaled[k] < 1e-4 and scaled[k + 1] > 1e-14]
    ratios = [scaled[k + 1] / scaled[k] ** 2 for k in asymptotic]
    print("r_{k+1}/r_k^2", ratios)
    assert len(asymptotic) >= 2, scaled
    assert max(ratios) <= 1e4, ratios
    assert all(solution.step_lengths[k] == 1.0 for k in asymptotic)
    assert solution.converged and scaled[-1] <= params.tolerance


# ---------------------------------------------------------------------------
# Stress split, eqs (15)-(16)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("drag_law", DRAG_LAWS)
@pytest.mark.parametrize("gravity_option", GRAVITY_OPTIONS)
def test_stress_split_adds_up_to_total(drag_law, gravity_option):
    """tau_f + tau_p = integral of G from y to the surface at every face, to
    the integrated solver tolerance (module docstring); tau_p >= 0 where the
    fluid drags slow particles along."""
    rng = np.random.default_rng(12)
    params = make_params(layer_count=50, drag_law=drag_law, gravity_option=gravity_option, hindrance_exponent=2.0)
    y, u, v = random_particles(rng, 600, params)
    concentration = concentration_of(y, params)
    solution = solve_fluid(params, y, u, v, concentration)
    faces = params.grid.face_heights()
    total = total_stress(faces, concentration, params)
    assert np.max(np.abs(solution.fluid_stress + solution.particle_stress - total)) <= stress_tolerance(
        params, solution)
    if drag_law == "none":  # drag off: no particle stress, tau_f carries the total
        assert np.all(solution.particle_stress == 0.0)
    else:
        assert solution.particle_stress[0] > 0.0
    assert isinstance(solution, FluidSolution) and solution.converged


def test_total_stress_between_faces():
    params = make_params(layer_count=4, gravity_option="steady")
    concentration = np.array([0.4, 0.3, 0.2, 0.1])
    dy = params.layer_height
    inside = total_stress(np.array([2.5 * dy]), concentration, params)[0]
    expected = params.driving_force * dy * ((1 - 0.1) + 0.5 * (1 - 0.2))
    assert inside == pytest.approx(expected, rel=1e-14)
    assert total_stress(DEPTH, concentration, params) == 0.0


# ---------------------------------------------------------------------------
# Extreme inputs
# ---------------------------------------------------------------------------


def test_zero_slope_at_rest_gives_exact_zero():
    rng = np.random.default_rng(1)
    params = make_params(slope=0.0)
    y, _, v = random_particles(rng, 200, params)
    concentration = concentration_of(y, params)
    for start in (None, np.full(40, 0.7)):
        solution = solve_fluid(params, y, np.zeros(200), v, concentration, initial_velocity=start)
        assert np.all(solution.velocity == 0.0) and solution.iterations == 0
        assert np.all(solution.fluid_stress == 0.0) and np.all(solution.particle_stress == 0.0)


@pytest.mark.parametrize("drag_law", DRAG_LAWS)
def test_zero_slope_moving_particles_drag_the_fluid(drag_law):
    """Only the particles (lower half) drive: 0 <= U <= max u_p (maximum
    principle), finite, converged."""
    rng = np.random.default_rng(2)
    params = make_params(slope=0.0, drag_law=drag_law)
    y, _, v = random_particles(rng, 300, params, high=0.5)
    u = rng.uniform(0.0, 0.5, 300)
    solution = solve_fluid(params, y, u, v, concentration_of(y, params))
    assert solution.converged and np.all(np.isfinite(solution.velocity))
    assert np.all(solution.velocity >= -1e-12) and np.all(solution.velocity <= u.max())
    assert abs(solution.fluid_stress[0] + solution.particle_stress[0]) <= stress_tolerance(params, solution)


def test_empty_layer_dense_layers_and_particles_at_rest():
    """A layer without particles, C ~ 0.65 in the lowest layers with strong
    hindrance and the fluid fraction, all particles at rest: converges, no
    NaN; with the paper's uncapped mixing length too (the empty face takes
    the clear-water wall distance)."""
    rng = np.random.default_rng(3)
    params = make_params(hindrance_exponent=4.0, fluid_fraction_in_stress=True, drag_law="schiller_naumann")
    y, _, v = random_particles(rng, 400, params)
    concentration = concentration_of(y, params)
    concentration[:6] = 0.65
    concentration[20:22] = 0.0  # the face between layers 20 and 21 has C = 0
    solution = solve_fluid(params, y, np.zeros(400), np.zeros(400), concentration)
    assert solution.converged and np.all(np.isfinite(solution.velocity)) and np.all(solution.velocity > 0.0)
    assert np.all(np.isfinite(solution.fluid_stress)) and np.all(solution.particle_stress >= 0.0)
    paper = solve_fluid(params.replace(mixing_length="paper"), y, np.zeros(400), v, concentration)
    assert paper.converged and np.all(np.isfinite(paper.velocity)) and np.all(paper.velocity > 0.0)


def test_particles_outside_the_flow():
    """Below the bed (weights 0) and, with above_surface='dry', above the
    surface: no effect on the fluid at all; 'submerged' ones drag the top
    layer."""
    rng = np.random.default_rng(5)
    params = make_params()
    y, u, v = random_particles(rng, 200, params)
    concentration = concentration_of(y, params)
    base = solve_fluid(params, y, u, v, concentration)
    outside_y = np.concatenate((y, [-0.3 * DIAMETER, DEPTH + 0.2 * DIAMETER, DEPTH + 1e-9]))
    outside_u = np.concatenate((u, [0.0, 0.0, 0.0]))
    outside_v = np.concatenate((v, [0.0, 0.0, 0.0]))
    dry = solve_fluid(params, outside_y, outside_u, outside_v, concentration)
    assert np.array_equal(dry.velocity, base.velocity)
    wet = solve_fluid(params.replace(above_surface="submerged"), outside_y, outside_u, outside_v, concentration)
    assert wet.velocity[-1] < base.velocity[-1]


def test_failure_raises_with_what_was_tried():
    rng = np.random.default_rng(9)
    params = make_params(layer_count=100, max_iterations=2)
    y, _, v = random_particles(rng, 600, params, high=0.6)
    arguments = (params, y, np.zeros(600), v, concentration_of(y, params))
    with pytest.raises(FluidConvergenceError) as caught:
        solve_fluid(*arguments)
    message = str(caught.value)
    for word in ("2 iterations", "max_iterations = 2", "last max|R|", "tolerance", "damping"):
        assert word in message
    assert isinstance(caught.value, RuntimeError)
    result = solve_fluid(*arguments, raise_on_failure=False)
    assert not result.converged and np.all(np.isfinite(result.velocity)) and result.iterations == 2
    assert "failed" in result.message


def test_warm_start_from_solution_needs_no_iteration():
    rng = np.random.default_rng(6)
    params = make_params(drag_law="dallavalle")
    y, u, v = random_particles(rng, 300, params)
    concentration = concentration_of(y, params)
    first = solve_fluid(params, y, u, v, concentration)
    again = solve_fluid(params, y, u, v, concentration, initial_velocity=first.velocity)
    assert again.iterations == 0 and np.array_equal(again.velocity, first.velocity)


@pytest.mark.parametrize("change, field", [
    (dict(particle_y=[0.0, np.nan]), "particle_y"),
    (dict(particle_u=[0.0]), "particle_y, particle_u, particle_v"),
    (dict(particle_v=[[0.0, 0.0]]), "particle_v"),
    (dict(concentration=np.zeros(39)), "concentration"),
    (dict(concentration=np.full(40, 1.0)), "concentration"),
    (dict(concentration=np.full(40, -0.1)), "concentration"),
    (dict(initial_velocity=np.full(40, np.inf)), "initial_velocity"),
    (dict(source=np.zeros(3)), "source"),
])
def test_input_errors_name_the_field(change, field):
    arguments = dict(particle_y=[0.001, 0.002], particle_u=[0.0, 0.1], particle_v=[0.0, 0.0],
                     concentration=np.zeros(40))
    arguments.update(change)
    with pytest.raises(ValueError, match=re.escape(field)):
        solve_fluid(make_params(), **arguments)

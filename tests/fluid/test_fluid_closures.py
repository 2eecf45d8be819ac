"""The closures of a narrow flume (warpflow/fluid: mixing.py li_sawamoto, viscous stress, walls.py, channel width).

Each against an analytic or published value:

- Li & Sawamoto's mixing length: kappa (y - y_b) in clear water, constant
  across a packed bed, slope kappa (phi_max - phi)/phi_max through a loose one;
- the viscous film (no turbulence) on a slope: the half-Poiseuille profile;
- viscous + laminar side walls: the Hele-Shaw free-surface channel,
  U = (g sin(theta) W^2 / 12 nu) (1 - cosh(k (h - y)) / cosh(k h)), k = sqrt(12) / W;
- viscous + Li-Sawamoto in clear water: the algebraic shear rate of
  nu S + kappa^2 y^2 S^2 = g sin(theta) (h - y), integrated by quadrature;
- Dean's (1978) wall friction and its crossover with the laminar law; the
  reference code's ("yade_natural_log") law against its own fixed-point iteration;
- the width conversion: C over W is the slab's C d / W, and the drag reaction
  integrates to minus the drag on the particles over a W-wide channel.
"""

import math

import numpy as np
import pytest
from fluid_cases import random_particles
from scipy.integrate import quad

from warpflow.derived import A2, A3
from warpflow.fluid import FluidParams, LayerAverager, solve_fluid, total_stress
from warpflow.fluid.drag import particle_drag
from warpflow.fluid.mixing import mixing_length_at_faces, viscous_coefficient
from warpflow.fluid.reference import layer_areas_reference
from warpflow.fluid.residual import fluid_residual
from warpflow.fluid.walls import (DEAN_COEFFICIENT, YADE_MIN_REYNOLDS, laminar_turbulent_crossover,
                                  wall_shear_stress, yade_friction_factor)
from warpflow.scene import FluidSpec, SceneError

# A Frey-like flume (Frey 2014): d = 6 mm glass beads in a 6.5 mm wide channel on a 10 % slope.
D = 6.0e-3
WIDTH = 6.5e-3
DEPTH = 0.05
SLOPE = 0.1
G = 9.81
NONE = np.zeros(0)


def flume(layer_count=100, **changes):
    values = dict(depth=DEPTH, layer_count=layer_count, diameter=D, periodic_length=100 * D, slope=SLOPE, gravity=G,
                  viscous_stress=True, mixing_length="li_sawamoto", karman=0.41)
    values.update(changes)
    return FluidParams(**values)


def observed_orders(errors):
    return [math.log2(a / b) for a, b in zip(errors, errors[1:])]


# ---------------------------------------------------------------------------
# Li & Sawamoto (1995)
# ---------------------------------------------------------------------------


def test_li_sawamoto_is_kappa_z_in_clear_water():
    params = flume(layer_count=40, bed_mixing_length="linear")
    length = mixing_length_at_faces(np.zeros(40), params)
    faces = params.grid.face_heights() - params.bed_y
    np.testing.assert_allclose(length[1:], params.karman * faces[1:], rtol=1e-13)
    assert length[0] == pytest.approx(params.karman * params.effective_roughness_height, rel=1e-14)  # the wall value
    log_law = mixing_length_at_faces(np.zeros(40), params.replace(bed_mixing_length="log_law"))
    half = 0.5 * params.layer_height
    assert log_law[0] == pytest.approx(params.karman * half / math.log1p(half / params.effective_roughness_height))


def test_li_sawamoto_through_a_bed():
    """Constant across a packed bed (phi >= phi_max), 0 under it, slope kappa (phi_max - phi)/phi_max above."""
    params = flume(layer_count=30, max_volume_fraction=0.5)
    phi = np.concatenate((np.full(10, 0.55), np.full(10, 0.25), np.zeros(10)))
    length = mixing_length_at_faces(phi, params)
    dy, kappa = params.layer_height, params.karman
    np.testing.assert_array_equal(length[:11], 0.0)  # a packed bed: no eddies, and no wall value under it
    np.testing.assert_allclose(np.diff(length[10:21]), kappa * dy * 0.5, rtol=1e-12)  # (0.5 - 0.25)/0.5
    np.testing.assert_allclose(np.diff(length[20:]), kappa * dy, rtol=1e-12)  # clear water above
    assert length[-1] == pytest.approx(kappa * dy * (5.0 + 10.0), rel=1e-12)


# ---------------------------------------------------------------------------
# The viscous stress and the side walls: laminar analytic profiles
# ---------------------------------------------------------------------------


PACKED = 0.6  # with phi_max = 0.51 Li-Sawamoto's l is 0 everywhere: a purely viscous fluid (no particles move)


def test_viscous_film_is_the_half_poiseuille_profile():
    """nu U'' + g sin(theta) = 0, U(0) = 0, U'(h) = 0: U = g sin(theta) (h y - y^2/2) / nu.  The interior
    differences are exact for a quadratic; the bed cell's one-sided S_0 = U_0 / (dy/2) shifts every centre by
    exactly g sin(theta) dy^2 / (8 nu) (second order)."""
    nu = 1e-3
    params = flume(layer_count=20, kinematic_viscosity=nu)
    solution = solve_fluid(params, NONE, NONE, NONE, np.full(20, PACKED))
    y = params.grid.cell_centres() - params.bed_y
    force = G * math.sin(SLOPE)
    expected = force * (DEPTH * y - 0.5 * y**2) / nu
    np.testing.assert_allclose(solution.velocity - expected, force * params.layer_height**2 / (8 * nu),
                               rtol=1e-7)
    np.testing.assert_allclose(solution.fluid_stress[:-1], total_stress(params.grid.face_heights()[:-1], np.full(20, PACKED), params),
                               rtol=1e-9)


@pytest.mark.parametrize("fraction_in_stress", [False, True])
def test_hele_shaw_channel_second_order(fraction_in_stress):
    """Viscous stress + laminar side walls: the free-surface Hele-Shaw profile, second order at the centres.
    With the fluid fraction phi_f = 1 - C on both, the same profile with g / (1 - C)."""
    nu = 1e-6
    k = math.sqrt(12.0) / WIDTH
    gravity = G / (1.0 - PACKED) if fraction_in_stress else G
    errors = []
    for layer_count in (100, 200, 400, 800):
        params = flume(layer_count=layer_count, kinematic_viscosity=nu, channel_width=WIDTH, side_wall_friction="laminar",
                       fluid_fraction_in_stress=fraction_in_stress)
        solution = solve_fluid(params, NONE, NONE, NONE, np.full(layer_count, PACKED))
        y = params.grid.cell_centres() - params.bed_y
        expected = gravity * math.sin(SLOPE) * WIDTH**2 / (12 * nu) * (1 - np.cosh(k * (DEPTH - y)) / np.cosh(k * DEPTH))
        errors.append(np.max(np.abs(solution.velocity - expected)) / expected.max())
        # the split: fluid stress + wall stress = total at every face
        faces = params.grid.face_heights()
        np.testing.assert_allclose(solution.fluid_stress + solution.wall_stress,
                                   total_stress(faces, np.full(layer_count, PACKED), params),
                                   atol=1e-9 * params.driving_force * DEPTH)
    assert errors[-1] < 2e-4
    orders = observed_orders(errors)
    assert all(1.8 < order < 2.3 for order in orders[1:]), (errors, orders)


def test_viscous_and_li_sawamoto_clear_water_against_quadrature():
    """nu S + kappa^2 y^2 S^2 = g sin(theta)(h - y) (l = kappa y, a smooth bed: z0 -> 0), U = int S, second order."""
    nu, kappa = 1e-4, 0.41
    force = G * math.sin(SLOPE)

    def shear(y):
        stress = force * (DEPTH - y)
        return 2.0 * stress / (nu + math.sqrt(nu**2 + 4.0 * kappa**2 * y**2 * stress))

    errors = []
    for layer_count in (100, 200, 400, 800):
        params = flume(layer_count=layer_count, kinematic_viscosity=nu, bed_mixing_length="linear", roughness_height=1e-12)
        solution = solve_fluid(params, NONE, NONE, NONE, np.zeros(layer_count))
        y = params.grid.cell_centres() - params.bed_y
        expected = np.array([quad(shear, 0.0, top, limit=200, epsabs=1e-13, epsrel=1e-12)[0] for top in y])
        errors.append(np.max(np.abs(solution.velocity - expected)) / expected.max())
    assert errors[-1] < 5e-5
    assert all(1.8 < order < 2.3 for order in observed_orders(errors)), errors


def test_viscous_coefficient_values():
    params = flume(layer_count=4, kinematic_viscosity=2e-6, density=998.0, fluid_fraction_in_stress=True)
    phi = np.array([0.5, 0.3, 0.1, 0.0])
    coefficient = viscous_coefficient(phi, params)
    np.testing.assert_allclose(coefficient, 998.0 * 2e-6 * np.array([0.5, 0.6, 0.8, 0.95, 0.0]), rtol=1e-14)
    plain = viscous_coefficient(phi, params.replace(fluid_fraction_in_stress=False))
    np.testing.assert_allclose(plain, 998.0 * 2e-6 * np.array([1, 1, 1, 1, 0.0]), rtol=1e-14)


# ---------------------------------------------------------------------------
# Side-wall shear laws
# ---------------------------------------------------------------------------


def test_wall_laws_laminar_and_dean():
    rho, nu = 1000.0, 1e-6
    u = np.array([-0.4, -0.01, 0.0, 1e-4, 0.01, 0.1, 0.4, 1.0])
    laminar, laminar_slope = wall_shear_stress(u, "laminar", WIDTH, rho, nu)
    np.testing.assert_allclose(laminar, 6 * rho * nu * u / WIDTH, rtol=1e-14)
    np.testing.assert_allclose(laminar_slope, 6 * rho * nu / WIDTH, rtol=1e-14)
    smooth, _ = wall_shear_stress(u, "smooth", WIDTH, rho, nu)
    reynolds = np.abs(u) * WIDTH / nu
    turbulent = reynolds > laminar_turbulent_crossover()
    dean = 0.5 * DEAN_COEFFICIENT * np.where(turbulent, reynolds, 1.0) ** -0.25 * rho * u * np.abs(u)
    np.testing.assert_allclose(smooth[turbulent], dean[turbulent], rtol=1e-12)
    np.testing.assert_allclose(smooth[~turbulent], laminar[~turbulent], rtol=1e-14, atol=0.0)
    # Dean's law at Kim, Moin & Moser's Re_m = 5600: c_f = 0.073 / 5600^(1/4) = 8.44e-3 (KMM's DNS: 8.18e-3)
    u_kmm = 5600 * nu / WIDTH
    tau, _ = wall_shear_stress(np.array([u_kmm]), "smooth", WIDTH, rho, nu)
    assert tau[0] / (0.5 * rho * u_kmm**2) == pytest.approx(8.44e-3, rel=2e-3)
    none, none_slope = wall_shear_stress(u, "none", WIDTH, rho, nu)
    assert not none.any() and not none_slope.any()


def test_wall_law_continuous_and_slope_matches_finite_differences():
    rho, nu = 1000.0, 1e-6
    crossover = laminar_turbulent_crossover() * nu / WIDTH
    below, _ = wall_shear_stress(np.array([crossover * (1 - 1e-9)]), "smooth", WIDTH, rho, nu)
    above, _ = wall_shear_stress(np.array([crossover * (1 + 1e-9)]), "smooth", WIDTH, rho, nu)
    assert above[0] == pytest.approx(below[0], rel=1e-8)
    u = np.array([-0.5, -0.05, 0.05, 0.3, 2.0])
    _, slope = wall_shear_stress(u, "smooth", WIDTH, rho, nu)
    step = 1e-7
    plus, _ = wall_shear_stress(u + step, "smooth", WIDTH, rho, nu)
    minus, _ = wall_shear_stress(u - step, "smooth", WIDTH, rho, nu)
    np.testing.assert_allclose(slope, (plus - minus) / (2 * step), rtol=1e-6)


def _yade_fixed_point(reynolds):
    """HydroForceEngine's own iteration (f <- (2 ln(Re sqrt f) + 0.32)^-2 from f = 0.32^-2), run to round-off."""
    f = 0.32**-2
    for _ in range(2000):
        f = (2.0 * math.log(reynolds * math.sqrt(f)) + 0.32) ** -2
    return f


def test_yade_wall_law_against_the_reference_iteration():
    """f of the "yade_natural_log" law is the root the reference code's iteration converges to (Re >= 20, where it contracts
    well), to 1e-13; tau_w = f rho U^2 / 8 lies below the laminar 6 rho nu U / W up to Re ~ 2e4 and ~5x below
    Dean's; continuous at the frozen Re = 5 and odd; its slope is the finite-difference one."""
    rho, nu = 1000.0, 1e-6
    reynolds = np.array([20.0, 100.0, 650.0, 3250.0, 6500.0, 1e5])
    friction, x = yade_friction_factor(reynolds)
    np.testing.assert_allclose(friction, [_yade_fixed_point(r) for r in reynolds], rtol=1e-13)
    np.testing.assert_allclose(x + 2 * np.log(x), 2 * np.log(reynolds) + 0.32, rtol=1e-15)
    u = reynolds * nu / WIDTH
    tau, _ = wall_shear_stress(u, "yade_natural_log", WIDTH, rho, nu)
    np.testing.assert_allclose(tau, friction * rho * u**2 / 8, rtol=1e-14)
    laminar, _ = wall_shear_stress(u, "laminar", WIDTH, rho, nu)
    dean, _ = wall_shear_stress(u, "smooth", WIDTH, rho, nu)
    assert np.all(tau[:-1] < laminar[:-1]) and tau[-1] > laminar[-1]  # crosses the laminar value between 6500 and 1e5
    assert tau[3] / dean[3] == pytest.approx(0.19, abs=0.02)  # U = 0.5 m/s: f = 0.0075 against Dean's 0.039
    u_min = YADE_MIN_REYNOLDS * nu / WIDTH
    below, _ = wall_shear_stress(np.array([u_min * (1 - 1e-10)]), "yade_natural_log", WIDTH, rho, nu)
    above, _ = wall_shear_stress(np.array([u_min * (1 + 1e-10)]), "yade_natural_log", WIDTH, rho, nu)
    assert above[0] == pytest.approx(below[0], rel=1e-8)
    v = np.array([-1.0, -0.2, -1e-5, 0.0, 1e-5, 3e-4, 0.05, 0.7])
    tau_v, slope = wall_shear_stress(v, "yade_natural_log", WIDTH, rho, nu)
    np.testing.assert_array_equal(tau_v, -wall_shear_stress(-v, "yade_natural_log", WIDTH, rho, nu)[0])
    assert tau_v[3] == 0.0 and np.all(slope >= 0.0)
    step = 1e-9
    plus, _ = wall_shear_stress(v + step, "yade_natural_log", WIDTH, rho, nu)
    minus, _ = wall_shear_stress(v - step, "yade_natural_log", WIDTH, rho, nu)
    np.testing.assert_allclose(slope, (plus - minus) / (2 * step), rtol=1e-5, atol=1e-7)  # at U = 0: f rho step / 4


def test_wall_law_refuses_bad_input():
    with pytest.raises(ValueError, match="side_wall_friction = 'rough'"):
        wall_shear_stress(np.zeros(2), "rough", WIDTH, 1000.0, 1e-6)
    with pytest.raises(ValueError, match="width = 0.0"):
        wall_shear_stress(np.zeros(2), "laminar", 0.0, 1000.0, 1e-6)


# ---------------------------------------------------------------------------
# The 2D layer fraction over the channel width
# ---------------------------------------------------------------------------


def test_layer_averager_over_the_width_is_the_slab_times_d_over_w(device):
    rng = np.random.default_rng(5)
    params = flume(layer_count=25, channel_width=WIDTH)
    y = params.bed_y + rng.uniform(-0.5 * D, DEPTH, 300)
    x = rng.uniform(0.0, params.periodic_length, 300)
    velocities = np.stack([rng.normal(0.2, 0.1, 300), rng.normal(0.0, 0.02, 300)], axis=1)
    positions = np.stack([x, y], axis=1)
    slab = LayerAverager.from_params(params.replace(channel_width=None), device=device).compute(positions, velocities)
    wide = LayerAverager.from_params(params, device=device).compute(positions, velocities)
    np.testing.assert_allclose(wide.concentration, slab.concentration * D / WIDTH, rtol=1e-14)
    np.testing.assert_allclose(wide.number_density, slab.number_density * D / WIDTH, rtol=1e-14)
    np.testing.assert_array_equal(wide.mean_velocity_x, slab.mean_velocity_x)
    area = layer_areas_reference(y, D, params.bed_y, DEPTH, 25)
    np.testing.assert_allclose(wide.concentration, area / (params.periodic_length * params.layer_height) * (A3 / A2) * D / WIDTH,
                               rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="LayerAverager.width = 0.005"):
        LayerAverager(25, D, 0.6, 0.0, DEPTH, device=device, width=0.005)


@pytest.mark.parametrize("wall", ["none", "smooth", "yade_natural_log"])
def test_drag_reaction_over_the_width_balances_the_particles(wall, device):
    """sum_j D_j dy L W = -sum_p F_x,p: the reaction per fluid volume is over the W-wide channel; the stress split
    tau_f + tau_p (+ wall) = total at the bed.  (Centres above the bed cell's centre: below it the adjoint drops the
    wall's share, interpolation.py.)"""
    rng = np.random.default_rng(7)
    params = flume(layer_count=60, channel_width=WIDTH, drag_law="dallavalle", hindrance_exponent=3.1,
                   fluid_fraction_in_stress=True, side_wall_friction=wall, gravity_option="steady")
    y, u, v = random_particles(rng, 400, params, low=0.02, high=0.6, speed=0.2)
    positions = np.stack([rng.uniform(0.0, params.periodic_length, 400), y], axis=1)
    phi = LayerAverager.from_params(params, device=device).compute(positions, np.stack([u, v], axis=1)).concentration
    solution = solve_fluid(params, y, u, v, np.asarray(phi))
    force_x, _ = particle_drag(y, u, v, solution.velocity, phi, params)
    reaction_total = np.sum(solution.drag_reaction) * params.layer_height * params.periodic_length * WIDTH
    assert reaction_total == pytest.approx(-np.sum(force_x), rel=1e-10)
    bed = params.grid.face_heights()[:1]
    wall_stress = 0.0 if solution.wall_stress is None else solution.wall_stress[0]
    assert solution.fluid_stress[0] + solution.particle_stress[0] + wall_stress == pytest.approx(
        total_stress(bed, np.asarray(phi), params)[0], rel=1e-8)


def test_jacobian_with_every_new_closure_matches_finite_differences(device):
    rng = np.random.default_rng(11)
    params = flume(layer_count=30, channel_width=WIDTH, drag_law="dallavalle", hindrance_exponent=3.1,
                   fluid_fraction_in_stress=True, side_wall_friction="smooth", gravity_option="steady")
    y, u, v = random_particles(rng, 150, params, low=0.0, high=0.5, speed=0.2)
    positions = np.stack([rng.uniform(0.0, params.periodic_length, 150), y], axis=1)
    phi = np.asarray(LayerAverager.from_params(params, device=device).compute(positions, np.stack([u, v], axis=1)).concentration)
    velocity = 0.5 * (params.grid.cell_centres() - params.bed_y) / DEPTH + 0.01
    residual, bands = fluid_residual(velocity, params, y, u, v, phi)
    dense = np.zeros((30, 30))
    step = 1e-7
    for k in range(30):
        e = np.zeros(30)
        e[k] = step
        plus, _ = fluid_residual(velocity + e, params, y, u, v, phi)
        minus, _ = fluid_residual(velocity - e, params, y, u, v, phi)
        dense[:, k] = (plus - minus) / (2 * step)
    assert np.allclose(np.diag(dense), bands[1], rtol=1e-5, atol=1e-6 * np.abs(bands[1]).max())
    assert np.allclose(np.diag(dense, 1), bands[0, 1:], rtol=1e-5, atol=1e-6 * np.abs(bands[1]).max())
    assert np.allclose(np.diag(dense, -1), bands[2, :-1], rtol=1e-5, atol=1e-6 * np.abs(bands[1]).max())
    off = dense - np.diag(np.diag(dense)) - np.diag(np.diag(dense, 1), 1) - np.diag(np.diag(dense, -1), -1)
    assert np.abs(off).max() < 1e-6 * np.abs(bands[1]).max()


# ---------------------------------------------------------------------------
# Refusals: field, value, what is allowed
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("field, value, fragment", [
    ("channel_width", 0.004, "FluidParams.channel_width = 0.004: must be >= the particle diameter"),
    ("channel_width", -1.0, "FluidParams.channel_width = -1.0: must be a finite number > 0"),
    ("max_volume_fraction", 1.0, "FluidParams.max_volume_fraction = 1.0: must be a number in (0, 1)"),
    ("side_wall_friction", "rough", "FluidParams.side_wall_friction = 'rough': must be one of"),
    ("viscous_stress", 1, "FluidParams.viscous_stress = 1: must be True or False"),
])
def test_params_refuse_bad_closure_fields(field, value, fragment):
    with pytest.raises(ValueError) as error:
        flume(**{field: value})
    assert fragment in str(error.value)


@pytest.mark.parametrize("field, value, fragment", [
    ("channel_width", -0.1, "fluid.channel_width = -0.1"),
    ("viscous_stress", "yes", "fluid.viscous_stress = 'yes': must be true or false"),
    ("max_volume_fraction", 0.0, "fluid.max_volume_fraction = 0.0: must lie in (0, 1)"),
    ("side_wall_friction", "rough", "fluid.side_wall_friction = 'rough': must be one of 'none', 'laminar', 'smooth', 'yade_natural_log'"),
])
def test_fluid_spec_refuses_bad_closure_fields(field, value, fragment):
    with pytest.raises(SceneError) as error:
        FluidSpec(**{field: value})
    assert fragment in str(error.value)


def test_from_scene_carries_the_closures():
    from warpflow.scene import ContactSpec, DomainSpec, NumericsSpec, ParticleSpec, Scene

    scene = Scene(particles=ParticleSpec(diameter=D, density=2500.0, concentration=0.2, depth=0.03),
                  contact=ContactSpec(), domain=DomainSpec(length=30 * D, slope=5.0),
                  fluid=FluidSpec(depth=0.03, channel_width=WIDTH, viscous_stress=True, max_volume_fraction=0.5,
                                  side_wall_friction="smooth", mixing_length="li_sawamoto"),
                  numerics=NumericsSpec(time_step=1e-5))
    params = FluidParams.from_scene(scene)
    assert (params.channel_width, params.viscous_stress, params.max_volume_fraction, params.side_wall_friction,
            params.mixing_length) == (WIDTH, True, 0.5, "smooth", "li_sawamoto")
    assert params.width == WIDTH
    slab = FluidParams.from_scene(scene.replace(fluid={"channel_width": 0.0}))
    assert slab.channel_width is None and slab.width == D

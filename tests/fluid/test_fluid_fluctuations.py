"""The grains' turbulent fluctuations (warpflow/fluid/fluctuations.py): the random walk of Maurin et al. (2015).

- the draws have the moments the model states: <v'^2> = u*^2, <u'^2> = 2 u*^2,
  <u'v'> = -u*^2 (correlated), 0 (independent); tolerance 6 standard errors
  of the sample moments of 2e5 draws (a false failure about 1 in 5e8);
- u* in clear water: the discrete momentum balance gives tau_t at face k equal
  to rho g sin(theta) (h - y_k) to the Newton tolerance, so u* is
  sqrt(g sin(theta) (h - y)) (viscous stress off, no particles);
- the bed elevation (Maurin et al.'s rule) on constructed profiles;
- the lifetimes: eddy turnover h_w / U_w for all grains, 0.33 kappa z / u* per
  grain (capped at 10 s, floored at the viscous sublayer);
- determinism: one draw per (seed, substep), independent of the device;
- the kernel's drag with the fluctuation equals the numpy reference with the
  slip (U + u' - u, v' - v), 1e-12 relative (tests/kernels for the plain drag);
- the spanwise component w': <w'^2> = u*^2, uncorrelated with u' and v', the
  (u', v') stream unchanged by it; the kernel's drag with the slip speed
  sqrt(|slip|^2 + w'^2) against the numpy reference of the same speed, and
  the solve's effective velocities give that speed.
Resume with fluctuations: tests/test_checkpoint.py ("walk").
"""

import math

import numpy as np
import pytest
from dem_scenes import D, drag_scene

from warpflow.coupling import fluid_params
from warpflow.fluid import particle_drag, solve_fluid
from warpflow.fluid.fluctuations import (
    LOCAL_LIFETIME_CAP,
    TurbulentFluctuations,
    bed_elevation,
    draw_fluctuations,
    friction_velocity,
    turbulent_stress,
)
from warpflow.fluid.params import FluidParams
from warpflow.scene import FluidSpec
from warpflow.simulation import Simulation

N = 200_000


def _params(**changes):
    base = dict(depth=0.02, layer_count=40, diameter=0.006, periodic_length=0.6, slope=0.1, density=1000.0)
    base.update(changes)
    return FluidParams(**base)


@pytest.mark.parametrize("correlated", [True, False])
def test_draws_have_the_stated_moments(correlated):
    friction = np.full(N, 0.05)
    values = draw_fluctuations(np.random.default_rng(3), friction, correlated)
    u, v = values[:, 0], values[:, 1]
    ustar2 = 0.05**2
    # standard errors of the sample second moments of Gaussian variables: var(x y) / N etc.
    var_u = 2.0 * ustar2 if correlated else ustar2
    cov = -ustar2 if correlated else 0.0
    se_vv = math.sqrt(2.0 / N) * ustar2
    se_uu = math.sqrt(2.0 / N) * var_u
    se_uv = math.sqrt((var_u * ustar2 + cov**2) / N)
    assert abs(np.mean(v * v) - ustar2) < 6 * se_vv
    assert abs(np.mean(u * u) - var_u) < 6 * se_uu
    assert abs(np.mean(u * v) - cov) < 6 * se_uv
    assert abs(np.mean(u)) < 6 * math.sqrt(var_u / N) and abs(np.mean(v)) < 6 * math.sqrt(ustar2 / N)


def test_spanwise_draws_have_the_stated_moments_and_leave_the_plane_stream_alone():
    friction = np.full(N, 0.05)
    plane = draw_fluctuations(np.random.default_rng(3), friction, True)
    values, w = draw_fluctuations(np.random.default_rng(3), friction, True, spanwise=True)
    np.testing.assert_array_equal(values, plane)  # drawn after the other two: the same (u', v')
    ustar2 = 0.05**2
    se = math.sqrt(2.0 / N) * ustar2
    assert abs(np.mean(w * w) - ustar2) < 6 * se
    assert abs(np.mean(w)) < 6 * math.sqrt(ustar2 / N)
    # uncorrelated with u' (variance 2 u*^2) and v' (u*^2): standard errors sqrt(var_a var_w / N)
    assert abs(np.mean(w * values[:, 0])) < 6 * math.sqrt(2.0 * ustar2 * ustar2 / N)
    assert abs(np.mean(w * values[:, 1])) < 6 * math.sqrt(ustar2 * ustar2 / N)


def test_spanwise_walk_keeps_w_with_u_and_v_and_the_solve_sees_its_speed():
    params = _params()
    plain = TurbulentFluctuations(params, 3, seed=4, lifetime="local")
    walk = TurbulentFluctuations(params, 3, seed=4, lifetime="local", spanwise=True)
    c = np.zeros(params.layer_count)
    u = np.linspace(0.2, 0.6, params.layer_count)
    y = params.bed_y + np.array([0.2, 0.5, 0.8]) * params.depth
    for w in (plain, walk):
        w.update(7, 0.0, y, u, c)
    np.testing.assert_array_equal(walk.values, plain.values)
    np.testing.assert_array_equal(walk.expires, plain.expires)
    assert np.all(walk.spanwise_values != 0.0) and plain.spanwise_values is None
    grain_u, grain_v = np.array([0.1, 0.2, 0.3]), np.array([0.01, -0.02, 0.0])
    eff_u, eff_v = walk.effective_velocities(grain_u, grain_v)
    np.testing.assert_array_equal(eff_u, grain_u - walk.values[:, 0])
    np.testing.assert_allclose(eff_v**2, (grain_v - walk.values[:, 1]) ** 2 + walk.spanwise_values**2, rtol=1e-14)
    np.testing.assert_array_equal(np.sign(eff_v), np.sign(grain_v - walk.values[:, 1]))
    arrays, attrs = walk.state()
    again = TurbulentFluctuations(params, 3, seed=4, lifetime="local", spanwise=True)
    again.restore(arrays, attrs)
    np.testing.assert_array_equal(again.spanwise_values, walk.spanwise_values)
    arrays.pop("fluctuation_spanwise")
    with pytest.raises(ValueError, match="no spanwise fluctuations"):
        again.restore(arrays, attrs)


def test_friction_velocity_in_clear_water_is_the_shear_velocity_of_the_depth():
    params = _params()
    empty = np.zeros(0)
    solution = solve_fluid(params, empty, empty, empty, np.zeros(params.layer_count))
    stress = turbulent_stress(params, solution.velocity, np.zeros(params.layer_count))
    faces = params.grid.face_heights()
    g_sin = params.gravity * math.sin(params.slope)
    expected = params.density * g_sin * (params.grid.surface_y - faces)
    assert np.max(np.abs(stress - expected)) < 1e-8 * expected[0]
    y = np.array([0.25, 0.5, 0.9]) * params.depth + params.bed_y
    np.testing.assert_allclose(friction_velocity(params, stress, y), np.sqrt(g_sin * (params.grid.surface_y - y)),
                               rtol=1e-8)
    assert friction_velocity(params, stress, np.array([params.bed_y - 0.001, params.grid.surface_y + 0.001])).tolist() == [0, 0]


def test_bed_elevation_is_the_highest_peak_above_the_threshold():
    params = _params(layer_count=10)
    centres = params.grid.cell_centres()
    c = np.array([0.55, 0.52, 0.56, 0.53, 0.54, 0.30, 0.1, 0.0, 0.0, 0.0])
    assert bed_elevation(params, c, 0.5) == centres[4]  # 0.54 is the highest local maximum above 0.5
    assert bed_elevation(params, c, 0.545) == centres[2]
    assert bed_elevation(params, np.full(10, 0.3), 0.5) == params.bed_y  # no packed bed: the bed top


def _walk(lifetime, count=3):
    params = _params()
    return params, TurbulentFluctuations(params, count, seed=7, lifetime=lifetime)


def test_eddy_turnover_lifetime_is_depth_over_mean_velocity():
    params, walk = _walk("eddy_turnover")
    c = np.zeros(params.layer_count)
    u = np.linspace(0.2, 0.6, params.layer_count)
    y = params.bed_y + np.array([0.2, 0.5, 0.8]) * params.depth
    assert walk.update(100, 0.01, y, u, c)
    period = params.depth / np.mean(u)  # no packed bed: y_e = y_b, h_w = h
    np.testing.assert_allclose(walk.expires, 0.01 + period, rtol=1e-14)
    assert np.all(walk.values != 0.0)
    assert not walk.update(101, 0.01 + 0.5 * period, y, u, c)  # nobody due
    assert walk.update(102, 0.01 + period, y, u, c) and walk.draws == 2


def test_local_lifetime_follows_the_mixing_length_scale():
    params, walk = _walk("local")
    c = np.zeros(params.layer_count)
    empty = np.zeros(0)
    u = solve_fluid(params, empty, empty, empty, c).velocity
    y = params.bed_y + np.array([0.1, 0.5, 0.9]) * params.depth
    walk.update(1, 0.0, y, u, c)
    ustar = friction_velocity(params, turbulent_stress(params, u, c), y)
    height = np.maximum(y - params.bed_y, 11.6 * params.kinematic_viscosity / ustar)
    np.testing.assert_allclose(walk.expires, np.minimum(0.33 * params.karman * height / ustar, LOCAL_LIFETIME_CAP),
                               rtol=1e-12)


def test_grains_in_the_bed_and_in_the_air_get_none():
    params, walk = _walk("eddy_turnover", count=4)
    c = np.zeros(params.layer_count)
    c[:10] = 0.55  # a packed bed under layer 10
    c[9] = 0.58
    u = np.linspace(0.0, 0.5, params.layer_count)
    y = np.array([params.bed_y + 0.1 * params.depth, params.bed_y + 0.6 * params.depth,
                  params.bed_y + 0.8 * params.depth, params.grid.surface_y + 0.001])
    walk.update(5, 0.0, y, u, c)
    assert np.all(walk.values[0] == 0.0) and np.all(walk.values[3] == 0.0)
    assert np.all(walk.values[1:3] != 0.0)


def test_a_draw_depends_on_seed_and_substep_only():
    params, a = _walk("eddy_turnover")
    _, b = _walk("eddy_turnover")
    c = np.zeros(params.layer_count)
    u = np.linspace(0.2, 0.6, params.layer_count)
    y = params.bed_y + np.array([0.2, 0.5, 0.8]) * params.depth
    a.update(40, 0.0, y, u, c)
    b.update(40, 0.0, y, u, c)
    np.testing.assert_array_equal(a.values, b.values)
    _, other = _walk("eddy_turnover")
    other.update(41, 0.0, y, u, c)
    assert not np.array_equal(a.values, other.values)


def test_scene_refuses_bad_fluctuation_fields():
    with pytest.raises(ValueError, match="fluid.turbulent_fluctuations"):
        FluidSpec(turbulent_fluctuations="langevin")
    with pytest.raises(ValueError, match="fluid.fluctuation_lifetime"):
        FluidSpec(fluctuation_lifetime="forever")
    with pytest.raises(ValueError, match="fluid.fluctuation_bed_concentration"):
        FluidSpec(fluctuation_bed_concentration=1.5)
    with pytest.raises(ValueError, match="fluid.fluctuation_spanwise = 1: must be true or false"):
        FluidSpec(fluctuation_spanwise=1)


@pytest.mark.parametrize("spanwise", [False, True])
def test_kernel_drag_with_fluctuations_matches_the_numpy_reference(device, spanwise):
    """The substep's slip is (U + u' - u, v' - v): particle_drag of the velocities (u - u', v - v'), 1e-12 relative;
    with w' the drag's speed is sqrt(|slip|^2 + w'^2): particle_drag's force at that speed is its force at the
    plane speed times g(speed_3) / g(speed_2) (C_D |w| of the law, kernels/drag.py), computed here from it."""
    rng = np.random.default_rng(11)
    length = 0.1
    xs = np.arange(0.6 * D, length - 0.6 * D, 1.5 * D)
    pos = np.array([(x, y) for x in xs for y in np.arange(2e-3, 0.018, 2.9e-3)])
    pos = pos + rng.uniform(-0.1, 0.1, pos.shape) * D
    vel = rng.normal(0.0, 0.2, pos.shape)
    fluid = FluidSpec(depth=0.02, drag_law="dallavalle", turbulent_fluctuations="random_walk",
                      fluctuation_spanwise=spanwise)
    scene = drag_scene(pos, vel, fluid, device)
    sim = Simulation(scene)
    walk = sim.fluid.fluctuations
    assert walk is not None
    walk.values = rng.normal(0.0, 0.05, (len(pos), 2))
    walk.expires[:] = np.inf  # keep these for the test
    sim.fluid.device_fluctuation.assign(walk.values)
    if spanwise:
        walk.spanwise_values = rng.normal(0.0, 0.05, len(pos))
        sim.fluid.device_spanwise.assign(walk.spanwise_values)
    sim.run(steps=1)  # the first fluid solve (with the fluctuations), then one substep with drag
    u_eff, v_eff = vel[:, 0] - walk.values[:, 0], vel[:, 1] - walk.values[:, 1]
    expected_x, expected_y = particle_drag(pos[:, 1], u_eff, v_eff, sim.fluid.last.U, sim.fluid.last.C, fluid_params(scene))
    if spanwise:  # Dallavalle: g(s) = (0.63 sqrt(s) + 4.8 sqrt(nu / d))^2, the force g(s) slip
        nu = scene.fluid.kinematic_viscosity
        slip_x = np.interp(pos[:, 1], fluid_params(scene).grid.cell_centres(), sim.fluid.last.U) - u_eff
        plane = np.hypot(slip_x, v_eff)
        solid = np.hypot(plane, walk.spanwise_values)

        def g(speed):
            return (0.63 * np.sqrt(speed) + 4.8 * math.sqrt(nu / D)) ** 2

        ratio = g(solid) / g(plane)
        assert np.max(ratio) > 1.05  # w' matters here
        expected_x, expected_y = expected_x * ratio, expected_y * ratio
    plain_x, _ = particle_drag(pos[:, 1], vel[:, 0], vel[:, 1], sim.fluid.last.U, sim.fluid.last.C, fluid_params(scene))
    drag = sim.forces()[:, 2]
    scale = np.max(np.abs(expected_x))
    assert np.max(np.abs(plain_x - expected_x)) > 0.05 * scale  # the fluctuations matter here
    np.testing.assert_allclose(drag[:, 0], expected_x, rtol=1e-12, atol=1e-14 * scale)
    np.testing.assert_allclose(drag[:, 1], expected_y, rtol=1e-12, atol=1e-14 * scale)

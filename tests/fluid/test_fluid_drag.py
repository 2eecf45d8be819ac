"""The drag law of eq (10) in numpy (warpflow/fluid/drag.py)."""

import math

import numpy as np
import pytest
from fluid_cases import DEPTH, DIAMETER, make_params

from warpflow.derived import DRAG_LAWS
from warpflow.fluid.drag import drag_speed_product, hindrance_factor, particle_drag
from warpflow.fluid.interpolation import interpolate_to_particles


def test_drag_laws_match_their_formulas():
    """C_D |w| of each law against C_D(Re) |w| written directly, at
    Re = 0.1..5000 (1e-13 relative); the Re -> 0 limits; |w| g' against a
    central difference (1e-6 relative, the difference's truncation)."""
    nu, d = 1e-6, 2e-3
    speed = np.array([5e-5, 1e-3, 0.02, 0.3, 2.49, 2.6])
    reynolds = speed * d / nu
    direct = {
        "constant": 0.4 * np.ones_like(reynolds),
        "dallavalle": (0.63 + 4.8 / np.sqrt(reynolds)) ** 2,
        "dallavalle_linear": 0.44 + 24.4 / reynolds,
        "schiller_naumann": np.maximum(24 / reynolds * (1 + 0.15 * reynolds**0.687), 0.44),
        "none": np.zeros_like(reynolds),  # drag off
    }
    for law in DRAG_LAWS:
        g, s_dg = drag_speed_product(speed, law, 0.4, d, nu)
        np.testing.assert_allclose(g, direct[law] * speed, rtol=1e-13)
        step = 1e-6 * speed
        g_plus, _ = drag_speed_product(speed + step, law, 0.4, d, nu)
        g_minus, _ = drag_speed_product(speed - step, law, 0.4, d, nu)
        np.testing.assert_allclose(s_dg, speed * (g_plus - g_minus) / (2 * step), rtol=1e-6)
        g0, s_dg0 = drag_speed_product(np.zeros(1), law, 0.4, d, nu)
        assert np.isfinite(g0).all() and s_dg0[0] == 0.0
    assert drag_speed_product(0.0, "dallavalle", 0.4, d, nu)[0] == pytest.approx(4.8**2 * nu / d)
    assert drag_speed_product(0.0, "schiller_naumann", 0.4, d, nu)[0] == pytest.approx(24 * nu / d)
    assert drag_speed_product(0.0, "dallavalle_linear", 0.4, d, nu)[0] == pytest.approx(24.4 * nu / d)


def test_schiller_naumann_is_continuous_where_its_branches_meet():
    """C_D = max(24/Re (1 + 0.15 Re^0.687), 0.44): the branches meet at Re ~ 985 (solved here by bisection),
    the law takes 0.44 from there on and jumps nowhere; the textbook switch at Re = 1000 would jump by 0.4 %.
    Checked on a grid of spacing 1e-6 in Re around 985 and 1000: no step between neighbours above twice the
    median step (the slope's own change, ~1e-9 relative; a 0.5 % jump would be 5e6 times it)."""
    nu, d = 1e-6, 6e-3

    def laminar(re):
        return 24 / re * (1 + 0.15 * re**0.687)

    low, high = 900.0, 1000.0
    for _ in range(80):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if laminar(mid) > 0.44 else (low, mid)
    assert 980 < low < 990
    for centre in (low, 1000.0):
        reynolds = centre + np.arange(-2000, 2001) * 1e-6
        g, _ = drag_speed_product(reynolds * nu / d, "schiller_naumann", 0.4, d, nu)
        steps = np.abs(np.diff(g))
        assert np.max(steps) <= 2.0 * np.median(steps)
    assert laminar(1000.0) < 0.44 * (1 - 3e-3)  # the jump that the max removes


def test_particle_drag_vector_and_limits():
    params = make_params(layer_count=10, drag_law="dallavalle", hindrance_exponent=2.0)
    velocity = np.linspace(0.1, 1.0, 10)
    concentration = np.full(10, 0.3)
    y = np.array([0.5 * DEPTH, 0.5 * DEPTH, DEPTH + 1e-3, -1e-3])
    fluid_velocity, c_particle = interpolate_to_particles(y[:1], velocity, concentration, params)
    u = np.array([fluid_velocity[0], 0.0, 0.0, 0.2])
    v = np.array([0.0, 0.1, 0.0, 0.0])
    force_x, force_y = particle_drag(y, u, v, velocity, concentration, params)
    assert force_x[0] == 0.0 and force_y[0] == 0.0  # no relative velocity, no force
    relative = np.array([fluid_velocity[0], -0.1])
    speed = np.hypot(*relative)
    reynolds = speed * DIAMETER / params.kinematic_viscosity
    expected = (params.drag_prefactor * (0.63 + 4.8 / math.sqrt(reynolds)) ** 2 * (1 - c_particle[0]) ** -2
                * speed * relative)
    np.testing.assert_allclose([force_x[1], force_y[1]], expected, rtol=1e-13)
    assert force_x[2] == 0.0 and force_y[2] == 0.0  # dry above the surface
    assert force_x[3] < 0.0  # below the bed: still water slows the particle
    assert hindrance_factor(0.5, 0.0) == 1.0
    with pytest.raises(ValueError, match="concentration"):
        hindrance_factor(1.0, 2.0)

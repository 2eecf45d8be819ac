"""The drag law of eq (10) of model.md in numpy: F = a C_D(Re) H(C) |w| w on a particle.

w = (U_p - u_p, -v_p), a = 0.5 rho A2 d^2; the fluid receives -F (a fast
fluid over slow particles is slowed).  The DEM kernel's drag
(:mod:`warpflow.kernels.drag`) is checked against :func:`particle_drag`.
"""

from __future__ import annotations

import math

import numpy as np

from warpflow.derived import DRAG_LAWS
from warpflow.fluid.checks import check_choice, check_particles
from warpflow.fluid.interpolation import interpolate_to_particles
from warpflow.fluid.params import FluidParams

__all__ = ["drag_speed_product", "hindrance_factor", "particle_drag"]


def drag_speed_product(speed, drag_law: str, drag_coefficient: float, diameter: float, kinematic_viscosity: float):
    """C_D(Re) |w| and |w| d(C_D |w|)/d|w| of a drag law [m/s].

    Written as products with |w| so that |w| = 0 gives finite values (and
    zero force, since the force is a C_D |w| w): with Re = |w| d / nu,

    - ``constant``: C_D |w| = C_D |w|;
    - ``dallavalle`` (Dallavalle 1948), C_D = (0.63 + 4.8 / sqrt(Re))^2:
      C_D |w| = (0.63 sqrt(|w|) + 4.8 sqrt(nu / d))^2, which tends to the
      Stokes-like 23.04 nu / d at |w| = 0;
    - ``dallavalle_linear``, C_D = 0.44 + 24.4 / Re: C_D |w| = 0.44 |w| +
      24.4 nu / d, the form that YADE's HydroForceEngine (the code of
      Maurin et al. 2015) calls Dallavalle's; 15-70 % below ``dallavalle``
      at Re = 200-3000;
    - ``schiller_naumann`` (Schiller & Naumann 1933),
      C_D = max(24 / Re (1 + 0.15 Re^0.687), 0.44): C_D |w| = 24 nu / d
      (1 + 0.15 Re^0.687) up to Re ~ 985, where the two branches meet, and
      0.44 |w| above (continuous, so that the fluid's Newton solve has a
      root; the textbook switch at Re = 1000 jumps by 0.4 % and left Newton
      cycling between the branches);
    - ``none``: 0 (no drag on the grains, no reaction on the fluid).

    The second output, |w| g'(|w|) with g = C_D |w|, is finite and tends to 0
    at |w| = 0 for every law; the Jacobian of the force uses it.

    Args:
        speed: |w| >= 0 [m/s], any shape.
        drag_law: one of :data:`~warpflow.derived.DRAG_LAWS`.
        drag_coefficient: C_D of the constant law [-].
        diameter: d [m].
        kinematic_viscosity: nu [m^2/s].

    Returns:
        ``(g, s_dg)``: C_D |w| and |w| d(C_D |w|)/d|w|, arrays like ``speed``.
    """
    check_choice("drag_law", drag_law, DRAG_LAWS, owner=None)
    speed = np.asarray(speed, dtype=np.float64)
    if drag_law == "none":
        return np.zeros_like(speed), np.zeros_like(speed)
    if drag_law == "constant":
        g = drag_coefficient * speed
        return g, g.copy()
    if drag_law == "dallavalle":
        root = np.sqrt(speed)
        base = 0.63 * root + 4.8 * math.sqrt(kinematic_viscosity / diameter)
        return base * base, 0.63 * root * base
    if drag_law == "dallavalle_linear":
        return 0.44 * speed + 24.4 * kinematic_viscosity / diameter, 0.44 * speed
    reynolds = speed * (diameter / kinematic_viscosity)  # schiller_naumann
    stokes = 24.0 * kinematic_viscosity / diameter
    power = reynolds**0.687
    g_laminar, g_turbulent = stokes * (1.0 + 0.15 * power), 0.44 * speed
    laminar = (reynolds < 1000.0) & (g_laminar > g_turbulent)
    g = np.where(laminar, g_laminar, g_turbulent)
    s_dg = np.where(laminar, stokes * 0.15 * 0.687 * power, g_turbulent)
    return g, s_dg


def hindrance_factor(concentration, exponent: float) -> np.ndarray:
    """H(C) = (1 - C)^(-n) [-] (1 where n = 0).

    Raises:
        ValueError: C outside [0, 1) where n > 0.
    """
    concentration = np.asarray(concentration, dtype=np.float64)
    if exponent == 0.0:
        return np.ones_like(concentration)
    if np.any(~np.isfinite(concentration)) or np.any(concentration < 0.0) or np.any(concentration >= 1.0):
        raise ValueError("concentration: must lie in [0, 1) for the hindrance (1 - C)^(-n)")
    return (1.0 - concentration) ** (-exponent)


def particle_drag(y, u, v, velocity, concentration, params: FluidParams):
    """Drag force of eq (10) on each particle [N].

    F = a C_D(Re) H(C) |w| w with w = (U_p - u, -v), a = 0.5 rho A2 d^2,
    U_p and C the interpolated fluid velocity and concentration
    (:func:`interpolate_to_particles`).  Particles above the surface with
    ``above_surface="dry"`` feel none; below the bed they feel still water.

    Args:
        y, u, v: particle centre heights [m] and velocities [m/s], shape (N,).
        velocity: U_j [m/s], shape (M,).
        concentration: C_j [-], shape (M,).
        params: the fluid parameters.

    Returns:
        ``(F_x, F_y)``, arrays of shape (N,) [N].
    """
    y, u, v = check_particles(y, u, v)
    fluid_velocity, particle_concentration = interpolate_to_particles(y, velocity, concentration, params)
    relative_x = fluid_velocity - u
    relative_y = -v
    speed = np.hypot(relative_x, relative_y)
    g, _ = drag_speed_product(speed, params.drag_law, params.drag_coefficient, params.diameter,
                              params.kinematic_viscosity)
    factor = params.drag_prefactor * g * hindrance_factor(particle_concentration, params.hindrance_exponent)
    if params.above_surface == "dry":
        factor = np.where(y > params.grid.surface_y, 0.0, factor)
    return factor * relative_x, factor * relative_y

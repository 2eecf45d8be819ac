"""Quantities derived from a scene's inputs, each defined once (model.md, "Derived").

Shape factors of a sphere, the named options of the model's [choice]s, the
driving weight W of eqs (5)-(6) for each gravity option and the matching
fluid driving coefficient beta of eq (9), the drag prefactor a of eq (10).
Scene validation, the model's device constants, the fluid solver and the
analysis all take these from here.
"""

from __future__ import annotations

import math

from warpflow.kernels.drag import DRAG_LAWS as _KERNEL_DRAG_LAWS

__all__ = [
    "A2",
    "A3",
    "GRAVITY_OPTIONS",
    "MIXING_LENGTH_OPTIONS",
    "BED_MIXING_LENGTH_OPTIONS",
    "DRAG_LAWS",
    "ABOVE_SURFACE_OPTIONS",
    "CONTACT_TIMING_OPTIONS",
    "SIDE_WALL_FRICTION_OPTIONS",
    "FLUCTUATION_OPTIONS",
    "FLUCTUATION_LIFETIME_OPTIONS",
    "FLUCTUATION_CORRELATION_OPTIONS",
    "fluid_driving_beta",
    "particle_driving_weight",
    "driving_weights",
    "drag_prefactor",
]

#: Projected-area coefficient of a sphere: area = A2 d^2 [-] (model.md, Geometry).
A2 = math.pi / 4.0
#: Volume coefficient of a sphere: volume = A3 d^3 [-].
A3 = math.pi / 6.0

#: domain.gravity_model: eqs (5)-(6) as printed, buoyant weight, steady free-surface flow.
GRAVITY_OPTIONS = ("buoyant", "steady", "paper")
#: fluid.mixing_length: eq (12) capped by the wall distance, eq (12) as printed, or Li & Sawamoto (1995)
#: (kappa times the integral of (phi_max - phi)/phi_max from the bed; warpflow.fluid.mixing).
MIXING_LENGTH_OPTIONS = ("capped", "paper", "li_sawamoto")
#: fluid.bed_mixing_length: the mixing length at the bed face.
BED_MIXING_LENGTH_OPTIONS = ("log_law", "linear")
#: fluid.drag_law: C_D(Re) of eq (10); the kernels' list is the definition.
DRAG_LAWS = tuple(_KERNEL_DRAG_LAWS)
#: numerics.contact_timing: a contact's first and last steps interpolated, or whole steps.
CONTACT_TIMING_OPTIONS = ("interpolated", "step")
#: fluid.above_surface: what a grain whose centre is above the free surface feels.
ABOVE_SURFACE_OPTIONS = ("dry", "submerged")
#: fluid.side_wall_friction: the shear of the two side walls of a channel of width W on the fluid
#: (none, plane-Poiseuille laminar, smooth-wall turbulent with the laminar floor, the reference code's
#: law; warpflow.fluid.walls).
SIDE_WALL_FRICTION_OPTIONS = ("none", "laminar", "smooth", "yade_natural_log")
#: fluid.turbulent_fluctuations: the fluid velocity each grain sees, U(y) alone or plus a discrete
#: random walk (warpflow.fluid.fluctuations); its lifetime law and the correlation of u' and v'.
FLUCTUATION_OPTIONS = ("none", "random_walk")
FLUCTUATION_LIFETIME_OPTIONS = ("eddy_turnover", "local")
FLUCTUATION_CORRELATION_OPTIONS = ("correlated", "independent")


def _check_gravity_option(gravity_option: str, added_mass_coefficient: float) -> None:
    if gravity_option not in GRAVITY_OPTIONS:
        raise ValueError(f"gravity_option = {gravity_option!r}: must be one of {GRAVITY_OPTIONS}")
    if not (math.isfinite(added_mass_coefficient) and added_mass_coefficient >= 0.0):
        raise ValueError(f"added_mass_coefficient = {added_mass_coefficient!r}: must be finite and >= 0")


def fluid_driving_beta(gravity_option: str, added_mass_coefficient: float = 0.5) -> float:
    """beta of the fluid driving term G(C) = rho g sin(theta) (1 - beta C), eq (9).

    Matched to the particles' driving weight (eqs 5-7) so that fluid plus
    particles carry the mixture weight ((sigma - rho) C + rho) g sin(theta):
    ``buoyant`` 0 (the particle weight already carries the buoyancy),
    ``steady`` 1 (no downstream pressure gradient under a free surface: the
    particle volume's share is in the particle weight), ``paper`` C_M (the
    printed particle weight overshoots the buoyant one by C_M rho V g sin(theta)).

    Raises:
        ValueError: unknown option or negative C_M.
    """
    _check_gravity_option(gravity_option, added_mass_coefficient)
    if gravity_option == "buoyant":
        return 0.0
    if gravity_option == "steady":
        return 1.0
    return float(added_mass_coefficient)


def particle_driving_weight(
    gravity_option: str,
    particle_density: float,
    fluid_density: float,
    gravity: float,
    slope: float,
    added_mass_coefficient: float = 0.5,
) -> float:
    """Downstream driving weight per unit particle volume [N/m^3] (x of W in eq (5) over V_p).

    ``buoyant`` (sigma - rho) g sin(theta), ``steady`` sigma g sin(theta),
    ``paper`` (sigma + C_M rho - rho) g sin(theta); ``slope`` in radians.
    """
    _check_gravity_option(gravity_option, added_mass_coefficient)
    sin_slope = math.sin(slope)
    if gravity_option == "buoyant":
        return (particle_density - fluid_density) * gravity * sin_slope
    if gravity_option == "steady":
        return particle_density * gravity * sin_slope
    return (particle_density + added_mass_coefficient * fluid_density - fluid_density) * gravity * sin_slope


def driving_weights(
    gravity_option: str,
    particle_density: float,
    fluid_density: float,
    volume: float,
    mass: float,
    gravity: float,
    slope_deg: float,
) -> tuple[tuple[float, float], tuple[float, float]]:
    """W of eqs (5)-(6) as an (x, y) force [N] on one submerged particle, and the dry weight.

    ``mass`` is the inertial mass with added mass (sigma + C_M rho) V_p, used
    by ``paper``'s (m - rho V) g.  With ``fluid_density`` 0 both are the dry
    weight sigma V g.  The arithmetic is the one the substep kernel has always
    been given (bit-identical results).
    """
    theta = math.radians(slope_deg)
    g = gravity
    sigma, rho = particle_density, fluid_density
    dry = (sigma * volume * g * math.sin(theta), -sigma * volume * g * math.cos(theta))
    if rho == 0.0:
        return dry, dry
    _check_gravity_option(gravity_option, 0.0)
    if gravity_option == "paper":
        w = (mass - rho * volume) * g
        return (w * math.sin(theta), -w * math.cos(theta)), dry
    if gravity_option == "buoyant":
        w = (sigma - rho) * volume * g
        return (w * math.sin(theta), -w * math.cos(theta)), dry
    return (sigma * volume * g * math.sin(theta), -(sigma - rho) * volume * g * math.cos(theta)), dry


def drag_prefactor(fluid_density: float, diameter: float) -> float:
    """a = 0.5 rho A2 d^2 of eq (10) [kg/m]."""
    return 0.5 * fluid_density * A2 * diameter**2

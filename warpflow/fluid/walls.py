"""The spanwise side-wall friction on the fluid of a narrow channel (``fluid.side_wall_friction``).

A 1D layer-averaged fluid in a channel of width W between two side walls
loses momentum to the walls: per unit volume of a layer a sink
phi_f (2 / W) tau_w(U) (two walls of height dy per W dy of channel section;
phi_f = 1, or the fluid fraction 1 - C with ``fluid_fraction_in_stress``, as
in Maurin et al. 2015, Phys. Fluids 27, 113302), U the layer's velocity
averaged over the width.  The wall shear stress tau_w is that of a
hydraulically smooth channel of gap W at the bulk velocity U:

- ``laminar``: plane Poiseuille flow between the walls,
  tau_w = 6 rho nu U / W (Darcy f = 96 / Re_h, Re_h = 2 U W / nu), exact
  for a laminar flow whose spanwise profile is parabolic;
- ``smooth``: the larger of the laminar value and Dean's (1978) turbulent
  channel law, c_f = tau_w / (rho U^2 / 2) = 0.073 Re_m^(-1/4) with
  Re_m = |U| W / nu (Dean, J. Fluids Eng. 100, 215), i.e.
  tau_w = 0.0365 rho U^2 Re_m^(-1/4); the two meet at Re_m = 894.
  Continuous and increasing in |U|, so the fluid energy stays convex.
- ``yade_natural_log``: the law in the versions of YADE's HydroForceEngine
  read here (the code of Maurin et al. 2015): Darcy's tau_w = f rho U^2 / 8
  with 1 / sqrt(f) = 2 ln(Re sqrt(f)) + 0.32, Re = |U| W / nu (the code
  cites Graf & Altinakar 1993; its logarithm is the natural one).  f is
  about a fifth of Dean's at these Reynolds numbers and tau_w lies *below*
  the laminar value up to Re_m = 8400 (half of it at Re_m = 3000), so it is
  weaker than any wall: kept to reproduce the reference model, not as a
  physical law.  The root is exact (Newton on x + 2 ln x = 2 ln Re + 0.32, x =
  1 / sqrt(f)); below Re = 5, where the reference's fixed-point iteration
  stops converging and returns f = 0, f is frozen at f(5), so tau_w is
  continuous and goes to 0 with U.

All are odd in U.  :func:`wall_shear_stress` returns tau_w and
d tau_w / dU for the Newton Jacobian.
"""

from __future__ import annotations

import numpy as np

from warpflow.derived import SIDE_WALL_FRICTION_OPTIONS
from warpflow.fluid.checks import check_choice, check_positive

__all__ = ["DEAN_COEFFICIENT", "YADE_CONSTANT", "YADE_MIN_REYNOLDS", "wall_shear_stress",
           "laminar_turbulent_crossover", "yade_friction_factor", "yade_wall_stress"]

#: Dean (1978): c_f = 0.073 Re_m^(-1/4), so tau_w = (0.073 / 2) rho U^2 Re_m^(-1/4).
DEAN_COEFFICIENT = 0.073
#: YADE's wall law: 1 / sqrt(f) = 2 ln(Re sqrt(f)) + YADE_CONSTANT.
YADE_CONSTANT = 0.32
#: Below this Re = |U| W / nu the law's f is frozen (the reference's iteration returns 0 there).
YADE_MIN_REYNOLDS = 5.0
#: Newton iterations for x = 1 / sqrt(f): from x0 = 2 ln Re + 0.32 the iterates converge
#: monotonically (the function is concave), to round-off in 5 for Re in [5, 1e8].
_YADE_ITERATIONS = 7


def yade_friction_factor(reynolds):
    """Darcy's f and x = 1 / sqrt(f) of the ``yade_natural_log`` law at Re = |U| W / nu (clipped below at 5).

    Solves x + 2 ln x = 2 ln Re + 0.32 by Newton (g concave and increasing:
    one step from x0 lands left of the root, then the iterates rise to it).
    """
    reynolds = np.maximum(np.asarray(reynolds, dtype=np.float64), YADE_MIN_REYNOLDS)
    target = 2.0 * np.log(reynolds) + YADE_CONSTANT
    x = target.copy()
    for _ in range(_YADE_ITERATIONS):
        x = x - (x + 2.0 * np.log(x) - target) / (1.0 + 2.0 / x)
    return 1.0 / (x * x), x


def yade_wall_stress(velocity, width_over_nu, density):
    """tau_w [Pa] and d tau_w / dU of the ``yade_natural_log`` law, elementwise (arrays or scalars broadcast).

    tau_w = f rho U |U| / 8; d tau_w / dU = f rho |U| / 8 (2 x / (x + 2)) where
    Re >= 5 (d ln f / d ln Re = -4 / (x + 2)), f rho |U| / 4 below (f frozen).
    """
    speed = np.abs(velocity)
    reynolds = speed * width_over_nu
    friction, x = yade_friction_factor(reynolds)
    scaled = 0.125 * density * friction * speed
    slope = np.where(reynolds >= YADE_MIN_REYNOLDS, scaled * (2.0 * x / (x + 2.0)), 2.0 * scaled)
    return scaled * velocity, slope


def laminar_turbulent_crossover() -> float:
    """Re_m = U W / nu where the laminar 12 / Re_m meets Dean's 0.073 Re_m^(-1/4) [-]."""
    return (12.0 / DEAN_COEFFICIENT) ** (4.0 / 3.0)


def wall_shear_stress(velocity, law: str, width: float, density: float, kinematic_viscosity: float):
    """tau_w(U) of one side wall [Pa] and its derivative d tau_w / dU [Pa s/m].

    Args:
        velocity: U [m/s], any shape.
        law: ``"none"``, ``"laminar"``, ``"smooth"`` or ``"yade_natural_log"``.
        width: channel width W [m].
        density: rho [kg/m^3].
        kinematic_viscosity: nu [m^2/s].

    Returns:
        ``(tau_w, dtau_w)``, arrays like ``velocity``.
    """
    check_choice("side_wall_friction", law, SIDE_WALL_FRICTION_OPTIONS, owner=None)
    for name, value in (("width", width), ("density", density), ("kinematic_viscosity", kinematic_viscosity)):
        check_positive(name, value, owner=None)
    velocity = np.asarray(velocity, dtype=np.float64)
    if law == "none":
        return np.zeros_like(velocity), np.zeros_like(velocity)
    if law == "yade_natural_log":
        return yade_wall_stress(velocity, width / kinematic_viscosity, density)
    laminar_slope = 6.0 * density * kinematic_viscosity / width
    laminar = laminar_slope * velocity
    if law == "laminar":
        return laminar, np.full_like(velocity, laminar_slope)
    speed = np.abs(velocity)
    # 0.0365 rho |U|^(7/4) (W / nu)^(-1/4) sign(U)
    factor = 0.5 * DEAN_COEFFICIENT * density * (width / kinematic_viscosity) ** -0.25
    turbulent = factor * speed**1.75 * np.sign(velocity)
    turbulent_slope = 1.75 * factor * speed**0.75
    use_turbulent = np.abs(turbulent) > np.abs(laminar)
    return (np.where(use_turbulent, turbulent, laminar),
            np.where(use_turbulent, turbulent_slope, laminar_slope))

"""Constants of the fluid solve, eqs (9)-(14) of model.md: :class:`FluidParams` and the layer grid.

The grid: M cells of height dy = h / M on the bed top y_b, centres
y_j = y_b + (j + 1/2) dy, faces y_{j+1/2} = y_b + (j + 1) dy; face 0 is the
bed (U = 0), face M the free surface (tau_f = 0).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from warpflow import derived
from warpflow.fluid.checks import REAL, check_choice, check_finite, check_int, check_positive

__all__ = ["FluidGrid", "FluidParams"]


@dataclass(frozen=True)
class FluidGrid:
    """Layer geometry of the fluid: M cells of height dy on the bed top.

    Attributes:
        bed_y: bed top y_b [m].
        depth: flow depth h [m]; the surface is y_s = y_b + h.
        layer_count: number of layers (cells) M.
    """

    bed_y: float
    depth: float
    layer_count: int

    @property
    def layer_height(self) -> float:
        """dy = h / M [m]."""
        return self.depth / self.layer_count

    @property
    def surface_y(self) -> float:
        """y_s = y_b + h [m]."""
        return self.bed_y + self.depth

    def cell_centres(self) -> np.ndarray:
        """y_j = y_b + (j + 1/2) dy [m], shape (M,)."""
        return self.bed_y + (np.arange(self.layer_count) + 0.5) * self.layer_height

    def face_heights(self) -> np.ndarray:
        """y_{j-1/2} = y_b + j dy for j = 0..M [m], shape (M + 1,)."""
        return self.bed_y + np.arange(self.layer_count + 1) * self.layer_height



@dataclass(frozen=True)
class FluidParams:
    """Constants of the fluid solve (eqs (9)-(14)), validated on construction.

    Attributes:
        depth: flow depth h [m].
        layer_count: number of fluid layers M [-].
        diameter: particle diameter d [m].
        periodic_length: streamwise period L [m].
        slope: channel slope theta [rad], |theta| < pi/2.
        bed_y: bed top y_b [m].
        density: fluid density rho [kg/m^3].
        kinematic_viscosity: nu [m^2/s], for the particle Reynolds number.
        gravity: g [m/s^2].
        gravity_option: particle driving weight, ``"buoyant"`` (default),
            ``"steady"`` or ``"paper"``; fixes beta of the fluid driving term
            (:func:`warpflow.derived.fluid_driving_beta`).
        added_mass_coefficient: C_M [-] (enters beta for ``"paper"``).
        k_f: mixing-length constant of eq (12) [-].
        karman: von Karman constant kappa of the capped mixing length [-].
        roughness_height: z0 [m] of the capped mixing length
            l = min(l0, kappa (y - y_b + z0)); ``None`` (default) means d / 30
            (Nikuradse rough wall with k_s = d), resolved by
            :attr:`effective_roughness_height` so that ``replace(diameter=...)``
            follows the new d.
        mixing_length: ``"capped"`` (default, gives the log law in clear water),
            ``"paper"`` (l = l0 of eq (12), needs C > 0 on every face) or
            ``"li_sawamoto"`` (Li & Sawamoto 1995: l = kappa int_{y_b}^y
            (phi_max - min(phi, phi_max)) / phi_max dy', which is kappa (y - y_b)
            in clear water and stops growing inside a packed bed;
            :func:`warpflow.fluid.mixing.mixing_length_at_faces`).
        bed_mixing_length: l at the bed face with ``"capped"``.  ``"linear"``
            (the literal form): kappa z0, with the bed-cell profile
            linear, S_0 = U_0/(dy/2); this resolves the log layer only once
            dy << z0 (paper's case, z0 = d/30, clear water: U off by 53 % at
            M = 25, 7 % at M = 100, 0.6 % at M = 400).  ``"log_law"``: the
            wall-function value kappa (dy/2) / ln(1 + dy/(2 z0)) (still capped
            by l0(C_0)), with which the bed cell reproduces the log law
            U_0 = (u*/kappa) ln(1 + dy/(2 z0)) of a constant-stress wall layer
            at any dy (same case: 1.6 % at M = 25, 0.8 % at M = 100; default); it
            tends to kappa z0 as dy -> 0.
        fluid_fraction_in_stress: multiply the stress of eq (11) by the fluid
            fraction 1 - C at the face (Egashira's form) instead of 1 (paper).
        drag_law: ``"constant"`` (C_D = drag_coefficient, paper's form),
            ``"dallavalle"``, ``"dallavalle_linear"``, ``"schiller_naumann"`` or
            ``"none"`` (:func:`~warpflow.fluid.drag.drag_speed_product`).
        drag_coefficient: C_D of the constant law [-].
        hindrance_exponent: n of the hindrance (1 - C)^(-n), 0 is off [-].
        above_surface: particles with centre above y_s feel no drag
            (``"dry"``, default) or the top layer's U (``"submerged"``).
        channel_width: W [m], the spanwise width over which the layer
            averages and the fluid's momentum balance are taken; ``None``
            (default) is the slab one diameter thick (W = d).  The disc areas
            of a layer give the volume fraction over the width,
            C = sum A_p / (L dy) * (A3 / A2) * d / W (eq 14 for W = d), used by
            every closure (mixing length, fluid fraction, driving term,
            hindrance, Li-Sawamoto) and reported as C; the drag reaction per
            fluid volume is sum F / (L dy W).  Must be >= d.
        viscous_stress: add the viscous stress rho phi_f nu dU/dy to the
            turbulent one of eq (11) (phi_f = 1, or 1 - C with
            ``fluid_fraction_in_stress``); default off (the paper's eq (11)).
        max_volume_fraction: phi_max of ``"li_sawamoto"`` [-], in (0, 1).
        side_wall_friction: the shear of the two side walls of the channel
            (width W = :attr:`width`) on the fluid, a sink phi_f (2/W) tau_w(U)
            per volume in each layer (:mod:`warpflow.fluid.walls`): ``"none"``
            (default), ``"laminar"`` (plane Poiseuille between the walls,
            tau_w = 6 rho nu U / W) or ``"smooth"`` (hydraulically smooth
            walls: the larger of the laminar value and Dean's (1978)
            turbulent channel law tau_w = 0.0365 rho U^2 (|U| W / nu)^(-1/4))
            or ``"yade_natural_log"`` (the law of Maurin et al.'s code, below laminar).
        tolerance: Newton stops when max_j |R_j| <= tolerance * residual
            scale, the scale being (driving force per volume) * h / dy, the
            size of each stress-divergence term of the residual (so the
            tolerance is relative to what rounding can resolve) [-].
        max_iterations: Newton iterations before giving up [-].
        slope_regularisation: eps [1/s] of tau = rho phi l^2 S sqrt(S^2 + eps^2).
            It keeps the Jacobian regular where S = dU/dy = 0 (zero slope,
            the surface).  Shear rates of the flows modelled here are
            u*/(kappa h) ~ 10-100 1/s, so the default 1e-6 1/s changes tau by
            a relative (eps/S)^2/2 < 1e-12 except within ~1e-8 h of a point
            where S = 0.
    """

    depth: float
    layer_count: int
    diameter: float
    periodic_length: float
    slope: float
    bed_y: float = 0.0
    density: float = 1000.0
    kinematic_viscosity: float = 1.0e-6
    gravity: float = 9.81
    gravity_option: str = "buoyant"
    added_mass_coefficient: float = 0.5
    k_f: float = 0.16
    karman: float = 0.4
    roughness_height: float | None = None
    mixing_length: str = "capped"
    bed_mixing_length: str = "log_law"
    fluid_fraction_in_stress: bool = False
    drag_law: str = "constant"
    drag_coefficient: float = 0.4
    hindrance_exponent: float = 0.0
    above_surface: str = "dry"
    tolerance: float = 1.0e-10
    max_iterations: int = 50
    slope_regularisation: float = 1.0e-6
    channel_width: float | None = None
    viscous_stress: bool = False
    max_volume_fraction: float = 0.51
    side_wall_friction: str = "none"


    def __post_init__(self):
        for name in ("depth", "diameter", "periodic_length", "density", "kinematic_viscosity", "k_f", "karman",
                     "slope_regularisation"):
            check_positive(name, getattr(self, name))
        for name in ("gravity", "added_mass_coefficient", "drag_coefficient", "hindrance_exponent"):
            check_positive(name, getattr(self, name), allow_zero=True)
        check_int("layer_count", self.layer_count, 1)
        check_int("max_iterations", self.max_iterations, 1)
        check_finite("bed_y", self.bed_y)
        if not (isinstance(self.slope, REAL) and abs(self.slope) < math.pi / 2):
            raise ValueError(f"FluidParams.slope = {self.slope!r}: must be a number in (-pi/2, pi/2) [rad]")
        if not (isinstance(self.tolerance, REAL) and 0.0 < self.tolerance < 1.0):
            raise ValueError(f"FluidParams.tolerance = {self.tolerance!r}: must be in (0, 1)")
        check_choice("gravity_option", self.gravity_option, derived.GRAVITY_OPTIONS)
        check_choice("mixing_length", self.mixing_length, derived.MIXING_LENGTH_OPTIONS)
        check_choice("bed_mixing_length", self.bed_mixing_length, derived.BED_MIXING_LENGTH_OPTIONS)
        check_choice("drag_law", self.drag_law, derived.DRAG_LAWS)
        check_choice("above_surface", self.above_surface, derived.ABOVE_SURFACE_OPTIONS)
        if not isinstance(self.fluid_fraction_in_stress, bool):
            raise ValueError(
                f"FluidParams.fluid_fraction_in_stress = {self.fluid_fraction_in_stress!r}: must be True or False")
        if self.roughness_height is not None:
            check_positive("roughness_height", self.roughness_height)
        if self.channel_width is not None:
            check_positive("channel_width", self.channel_width)
            if not self.channel_width >= self.diameter:
                raise ValueError(f"FluidParams.channel_width = {self.channel_width!r}: must be >= the particle diameter "
                                 f"d = {self.diameter!r} m (a grain must fit between the side walls), or None (W = d)")
        for name in ("viscous_stress",):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"FluidParams.{name} = {getattr(self, name)!r}: must be True or False")
        if not (isinstance(self.max_volume_fraction, REAL) and 0.0 < self.max_volume_fraction < 1.0):
            raise ValueError(f"FluidParams.max_volume_fraction = {self.max_volume_fraction!r}: must be a number in (0, 1)")
        check_choice("side_wall_friction", self.side_wall_friction, derived.SIDE_WALL_FRICTION_OPTIONS)

    @classmethod
    def from_scene(cls, scene) -> "FluidParams":
        """The parameters of a scene with a fluid (``scene.fluid`` not ``None``)."""
        f = scene.fluid
        return cls(
            depth=f.depth,
            layer_count=f.layer_count,
            diameter=scene.particles.diameter,
            periodic_length=scene.domain.length,
            slope=math.radians(scene.domain.slope),
            bed_y=scene.bed_top,
            density=f.density,
            kinematic_viscosity=f.kinematic_viscosity,
            gravity=scene.domain.gravity,
            gravity_option=scene.domain.gravity_model,
            added_mass_coefficient=scene.particles.added_mass_coefficient,
            k_f=f.mixing_length_coefficient,
            karman=f.karman,
            roughness_height=f.roughness_height if f.roughness_height > 0 else None,
            mixing_length=f.mixing_length,
            bed_mixing_length=f.bed_mixing_length,
            fluid_fraction_in_stress=f.fluid_fraction_in_stress,
            drag_law=f.drag_law,
            drag_coefficient=f.drag_coefficient,
            hindrance_exponent=f.hindrance_exponent,
            above_surface=f.above_surface,
            tolerance=f.tolerance,
            max_iterations=f.max_iterations,
            **_closure_fields(f),
        )

    @property
    def width(self) -> float:
        """W [m]: ``channel_width``, or d where that is ``None`` (the slab)."""
        return self.diameter if self.channel_width is None else float(self.channel_width)

    @property
    def effective_roughness_height(self) -> float:
        """z0 [m]: ``roughness_height``, or d / 30 where that is ``None``."""
        return self.diameter / 30.0 if self.roughness_height is None else float(self.roughness_height)

    @property
    def grid(self) -> FluidGrid:
        """The layer geometry."""
        return FluidGrid(float(self.bed_y), float(self.depth), int(self.layer_count))

    @property
    def layer_height(self) -> float:
        """dy = h / M [m]."""
        return self.depth / self.layer_count

    @property
    def driving_beta(self) -> float:
        """beta of G(C) = rho g sin(theta) (1 - beta C) [-]."""
        return derived.fluid_driving_beta(self.gravity_option, self.added_mass_coefficient)

    @property
    def drag_prefactor(self) -> float:
        """a = 0.5 rho A2 d^2 of eq (10) [kg/m]."""
        return derived.drag_prefactor(self.density, self.diameter)

    @property
    def driving_force(self) -> float:
        """rho g sin(theta), the clear-water driving force per volume [N/m^3]."""
        return self.density * self.gravity * math.sin(self.slope)

    def driving(self, concentration) -> np.ndarray:
        """G(C) = rho g sin(theta) (1 - beta C) of eq (9) [N/m^3], like ``concentration``."""
        return self.driving_force * (1.0 - self.driving_beta * concentration)

    def replace(self, **changes) -> "FluidParams":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def _closure_fields(spec) -> dict:
    """The FluidParams fields of the optional closures of a FluidSpec (absent fields keep the defaults)."""
    out = {}
    width = getattr(spec, "channel_width", 0.0)
    if width:
        out["channel_width"] = float(width)
    for name in ("viscous_stress", "max_volume_fraction", "side_wall_friction"):
        if hasattr(spec, name):
            out[name] = getattr(spec, name)
    return out

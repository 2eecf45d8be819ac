"""Turbulent velocity fluctuations seen by the grains: a discrete random walk.

The layer-averaged fluid of eq (9) gives each grain the mean velocity U(y).
With ``fluid.turbulent_fluctuations = "random_walk"`` each grain also sees a
fluctuation (u', v') that it keeps for an eddy lifetime and then draws anew
(the discrete random walk that Maurin et al. 2015 needed to reproduce
Frey's 2014 runs; YADE's ``HydroForceEngine.turbulentFluctuation``):

- size: the local friction velocity u* = sqrt(tau_t(y) / rho), tau_t the
  turbulent (mixing-length) part of the fluid shear stress of eq (11) at the
  grain's height (linear between faces, 0 where tau_t <= 0);
- ``"correlated"`` (default): v' = a u*, u' = (b - a) u*, a and b
  independent standard normals, so that <u'v'> = -u*^2 (the Reynolds stress
  the mean flow carries), <v'^2> = u*^2 and <u'^2> = 2 u*^2 (the ratio of
  streamwise to wall-normal intensity of open-channel flow, Nezu 1977);
  ``"independent"``: u' = b u*, v' = a u*;
- ``spanwise`` (``fluid.fluctuation_spanwise``, YADE draws three
  components): also w' = c u*, c a third independent standard normal drawn
  after the other two (so the (u', v') stream is that of the run without it).
  A grain in the plane feels w' only through the slip speed of the drag law,
  |u_rel| = sqrt((U + u' - u)^2 + (v' - v)^2 + w'^2); the force stays in
  the plane;
- where: grains whose centre lies between the bed elevation y_e and the
  free surface; the others get (0, 0).  y_e is the top of the packed bed: the
  centre of the highest layer where C has a local maximum above
  ``fluctuation_bed_concentration`` (Maurin et al.'s rule; the bed top y_b
  where no layer qualifies);
- lifetime ``"eddy_turnover"`` (default, Maurin et al.): every grain draws
  at the same instants, T = h_w / U_w apart, h_w = surface - y_e the water
  depth above the bed and U_w the mean of U over the layers above y_e (the
  eddy turnover time of the flow); ``"local"`` (YADE's z-dependent variant):
  each grain keeps its draw for T_i = min(0.33 kappa z_i / u*_i, 10 s),
  z_i = max(y_i - y_e, 11.6 nu / u*_i).

Draws happen at fluid updates (a lifetime is rounded up to the next one)
from the profile of the previous update, before the new solve, so that the
solve's drag reaction uses the fluctuations the grains feel until the next
update: momentum is exchanged exactly, as without fluctuations.  The random
numbers of the draw at substep ``s`` come from numpy's generator seeded
with ``(seed, STREAM, s)``: the same scene, seed and substep give the same
draw on any device, and a resumed run draws what the uninterrupted run
would have.
"""

from __future__ import annotations

import math

import numpy as np

from warpflow.fluid.mixing import stress_coefficient
from warpflow.fluid.params import FluidParams
from warpflow.fluid.residual import shear_rates

__all__ = ["TurbulentFluctuations", "bed_elevation", "friction_velocity", "turbulent_stress", "draw_fluctuations"]

#: the second word of the generator's seed, so that this stream never meets another use of the scene seed
STREAM = 0x7475_7262

#: YADE's constants of the "local" lifetime: 0.33 kappa z / u*, capped at 10 s; the viscous floor 11.6 nu / u*
LOCAL_LIFETIME_FACTOR = 0.33
LOCAL_LIFETIME_CAP = 10.0
VISCOUS_SUBLAYER = 11.6


def turbulent_stress(params: FluidParams, velocity: np.ndarray, concentration: np.ndarray) -> np.ndarray:
    """tau_t = K_f S |S| at faces 0..M [Pa]: eq (11) without the viscous part (the solver's regularised form)."""
    rates = shear_rates(np.asarray(velocity, dtype=np.float64), params.layer_height)
    coefficient = stress_coefficient(np.asarray(concentration, dtype=np.float64), params)
    return coefficient * rates * np.sqrt(rates**2 + params.slope_regularisation**2)


def friction_velocity(params: FluidParams, stress_at_faces: np.ndarray, y: np.ndarray) -> np.ndarray:
    """u* = sqrt(max(tau_t(y), 0) / rho) at heights y [m/s], tau_t linear between faces (0 outside the layers)."""
    faces = params.grid.face_heights()
    stress = np.interp(y, faces, np.maximum(stress_at_faces, 0.0), left=0.0, right=0.0)
    return np.sqrt(stress / params.density)


def bed_elevation(params: FluidParams, concentration: np.ndarray, threshold: float) -> float:
    """y_e [m]: centre of the highest layer where C has a local maximum above ``threshold`` (else the bed top)."""
    c = np.asarray(concentration, dtype=np.float64)
    centres = params.grid.cell_centres()
    for j in range(c.size - 2, 0, -1):  # from the top down, as Maurin et al.
        if c[j] > threshold and c[j] >= c[j - 1] and c[j] > c[j + 1]:
            return float(centres[j])
    return float(params.bed_y)


def draw_fluctuations(generator: np.random.Generator, friction: np.ndarray, correlated: bool,
                      spanwise: bool = False):
    """(u', v') of shape (N, 2) for friction velocities u* of shape (N,) [m/s]; with ``spanwise`` also w' (N,)."""
    normals = generator.standard_normal((friction.size, 2))
    a, b = normals[:, 0], normals[:, 1]
    out = np.empty((friction.size, 2))
    out[:, 1] = a * friction
    out[:, 0] = (b - a) * friction if correlated else b * friction
    if not spanwise:
        return out
    return out, generator.standard_normal(friction.size) * friction


class TurbulentFluctuations:
    """The random walk's state for one scene: each grain's (u', v') and when it draws next.

    Args:
        params: the scene's fluid parameters.
        count: mobile grains N.
        seed: the scene's seed (``numerics.seed``).
        lifetime: ``"eddy_turnover"`` or ``"local"``.
        correlation: ``"correlated"`` or ``"independent"``.
        bed_concentration: the threshold of :func:`bed_elevation`.
        spanwise: also draw w'.

    Attributes:
        values: (N, 2) fluctuations [m/s] the grains feel now.
        spanwise_values: (N,) w' [m/s] with ``spanwise``, else None.
        expires: (N,) time [s] at which each grain draws next.
        draws: how many draws have been made (diagnostics).
    """

    def __init__(self, params: FluidParams, count: int, seed: int, lifetime: str = "eddy_turnover",
                 correlation: str = "correlated", bed_concentration: float = 0.5, spanwise: bool = False):
        self.params = params
        self.count = int(count)
        self.seed = int(seed)
        self.lifetime = lifetime
        self.correlated = correlation == "correlated"
        self.bed_concentration = float(bed_concentration)
        self.values = np.zeros((self.count, 2))
        self.spanwise_values = np.zeros(self.count) if spanwise else None
        self.expires = np.zeros(self.count)
        self.draws = 0

    @classmethod
    def from_scene(cls, scene, params: FluidParams, count: int) -> "TurbulentFluctuations | None":
        """The fluctuations of a scene that asks for them, else None."""
        spec = scene.fluid
        if spec is None or getattr(spec, "turbulent_fluctuations", "none") == "none":
            return None
        return cls(params, count, scene.numerics.seed, spec.fluctuation_lifetime, spec.fluctuation_correlation,
                   spec.fluctuation_bed_concentration, spec.fluctuation_spanwise)

    def update(self, step: int, time: float, y: np.ndarray, velocity, concentration) -> bool:
        """Redraw the grains whose lifetime is over, from the profile (U, C) of the last solve.

        Args:
            step: the substep (the draw's random stream).
            time: its time [s].
            y: grain centre heights (N,) [m].
            velocity, concentration: U and C at the layer centres of the last solve.

        Returns:
            whether any grain drew (the device copy must be refreshed).
        """
        due = self.expires <= time * (1.0 + 1e-12)
        if not due.any():
            return False
        params = self.params
        stress = turbulent_stress(params, velocity, concentration)
        elevation = bed_elevation(params, concentration, self.bed_concentration)
        surface = params.grid.surface_y
        friction = friction_velocity(params, stress, y)
        eligible = (y > elevation) & (y < surface) & (friction > 0.0)
        generator = np.random.default_rng((self.seed, STREAM, int(step)))
        # one draw per grain, used or not
        fresh = draw_fluctuations(generator, friction, self.correlated, self.spanwise_values is not None)
        if self.spanwise_values is not None:
            fresh, spanwise = fresh
            spanwise[~eligible] = 0.0
            self.spanwise_values[due] = spanwise[due]
        fresh[~eligible] = 0.0
        self.values[due] = fresh[due]
        if self.lifetime == "eddy_turnover":
            centres = params.grid.cell_centres()
            above = centres > elevation
            mean = float(np.mean(velocity[above])) if above.any() else 0.0
            depth = surface - elevation
            period = depth / mean if mean > 0.0 and depth > 0.0 else 0.0
            self.expires[due] = time + period
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                floor = np.where(friction > 0.0, VISCOUS_SUBLAYER * params.kinematic_viscosity / friction, 0.0)
                height = np.maximum(y - elevation, floor)
                period = np.where(friction > 0.0,
                                  np.minimum(LOCAL_LIFETIME_FACTOR * params.karman * height / friction, LOCAL_LIFETIME_CAP),
                                  0.0)
            period = np.where(eligible, period, 0.0)
            self.expires[due] = time + period[due]
        self.draws += 1
        return True

    def effective_velocities(self, u: np.ndarray, v: np.ndarray):
        """(u - u', v - v'): the grain velocities whose slip against U is the slip the grains feel.

        With ``spanwise`` the second is sign(v - v') sqrt((v - v')^2 + w'^2): the fluid's solve sees the
        normal velocity only in the slip speed, which then counts w' as the kernel does.
        """
        normal = v - self.values[:, 1]
        if self.spanwise_values is not None:
            normal = np.copysign(np.hypot(normal, self.spanwise_values), normal)
        return u - self.values[:, 0], normal

    # ---------------------------------------------------------------- checkpoints
    def state(self) -> tuple[dict, dict]:
        """(arrays, attrs) for a checkpoint."""
        arrays = {"fluctuation_values": self.values.copy(), "fluctuation_expires": self.expires.copy()}
        if self.spanwise_values is not None:
            arrays["fluctuation_spanwise"] = self.spanwise_values.copy()
        return arrays, {"fluctuation_draws": int(self.draws)}

    def restore(self, arrays: dict, attrs: dict) -> None:
        """Take the state of :meth:`state`."""
        values = np.asarray(arrays["fluctuation_values"], dtype=np.float64)
        if values.shape != (self.count, 2):
            raise ValueError(f"fluctuation_values: shape {values.shape}, expected {(self.count, 2)}")
        self.values = values.copy()
        if self.spanwise_values is not None:
            if "fluctuation_spanwise" not in arrays:
                raise ValueError("checkpoint has no spanwise fluctuations, but the scene's fluid.fluctuation_spanwise "
                                 "asks for them: resume with the scene the checkpoint was written with")
            self.spanwise_values = np.asarray(arrays["fluctuation_spanwise"], dtype=np.float64).copy()
        self.expires = np.asarray(arrays["fluctuation_expires"], dtype=np.float64).copy()
        self.draws = int(attrs.get("fluctuation_draws", 0))

    def rms(self) -> tuple[float, float]:
        """Root-mean-square u' and v' over the grains now [m/s]."""
        if self.count == 0:
            return 0.0, 0.0
        return (float(math.sqrt(np.mean(self.values[:, 0] ** 2))), float(math.sqrt(np.mean(self.values[:, 1] ** 2))))

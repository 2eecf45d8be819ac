"""The sections of a scene, each a frozen dataclass that checks its own fields (model.md, eqs (1)-(14)).

``[particles]``, ``[contact]`` (eqs (1)-(4)), ``[domain]``, ``[bed]``,
``[fluid]`` (eqs (8)-(14)), ``[numerics]`` and ``[output]``. The options of
the model's [choice]s come from :mod:`warpflow.derived`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from warpflow.derived import (
    A3,
    ABOVE_SURFACE_OPTIONS,
    CONTACT_TIMING_OPTIONS,
    BED_MIXING_LENGTH_OPTIONS,
    DRAG_LAWS,
    FLUCTUATION_CORRELATION_OPTIONS,
    FLUCTUATION_LIFETIME_OPTIONS,
    FLUCTUATION_OPTIONS,
    GRAVITY_OPTIONS,
    MIXING_LENGTH_OPTIONS,
    SIDE_WALL_FRICTION_OPTIONS,
)
from warpflow.scene._checks import boolean, choice, fail, finite, in_range, integer, non_negative, points, positive

__all__ = ["ParticleSpec", "ContactSpec", "DomainSpec", "BedSpec", "FluidSpec", "NumericsSpec", "OutputSpec", "BED_PLACEMENTS"]

#: bed.placement: glued row, settled deposit, flat wall, given centres, no bed.
BED_PLACEMENTS = ("row", "deposit", "flat", "given", "none")
#: largest bed.layers of a deposit
MAX_DEPOSIT_LAYERS = 16
#: smallest non-zero bed.jitter_step [d]
MIN_JITTER_STEP = 1e-3


@dataclass(frozen=True)
class ParticleSpec:
    """Mobile particles: spheres of one diameter whose centres move in x-y.

    Placement is either generated (``placement = "generate"``: a jittered lattice
    holding the particle count that gives ``concentration`` over ``depth``, see
    :meth:`Scene.generated_particle_count`) or given (``placement = "given"``:
    ``positions`` and ``velocities``).

    Attributes:
        diameter: d [m].
        density: solid density sigma [kg/m^3].
        added_mass_coefficient: C_M of model.md eq (5) [-]; acts only with a fluid
            (or ``domain.ambient_density``).
        placement: "generate" or "given".
        concentration: target depth-averaged volume concentration C [-] (generate).
        depth: depth above the bed top over which C is meant [m] (generate).
        velocity: initial downstream velocity of generated particles [m/s].
        positions: given centres [[x, y], ...] [m].
        velocities: given velocities [[u, v], ...] [m/s]; empty means at rest.
        angular_velocities: given angular velocities [rad/s]; empty means zero.
        overlap_tolerance: largest initial overlap accepted, as a fraction of d
            (0: none; a settled state restarted from a file needs ~1e-4).
    """

    diameter: float = 2.18e-3
    density: float = 2650.0
    added_mass_coefficient: float = 0.5
    placement: str = "generate"
    concentration: float = 0.3
    depth: float = 0.0139
    velocity: float = 0.0
    positions: tuple = ()
    velocities: tuple = ()
    angular_velocities: tuple = ()
    overlap_tolerance: float = 0.0

    def __post_init__(self):
        positive("particles.diameter", self.diameter)
        in_range("particles.overlap_tolerance", self.overlap_tolerance, 0.0, 0.01, closed_high=True)
        positive("particles.density", self.density)
        non_negative("particles.added_mass_coefficient", self.added_mass_coefficient)
        choice("particles.placement", self.placement, ("generate", "given"))
        in_range("particles.concentration", self.concentration, 0.0, 0.65, closed_high=True)
        positive("particles.depth", self.depth)
        finite("particles.velocity", self.velocity)
        object.__setattr__(self, "positions", points("particles.positions", self.positions))
        object.__setattr__(self, "velocities", points("particles.velocities", self.velocities))
        if not isinstance(self.angular_velocities, (list, tuple)):
            fail("particles.angular_velocities", self.angular_velocities, "must be a list of numbers [rad/s]")
        omegas = tuple(
            finite(f"particles.angular_velocities[{k}]", w) for k, w in enumerate(self.angular_velocities)
        )
        object.__setattr__(self, "angular_velocities", omegas)
        if self.placement == "given":
            n = len(self.positions)
            if self.velocities and len(self.velocities) != n:
                fail("particles.velocities", f"{len(self.velocities)} entries", f"must have one per position ({n}) or be empty")
            if omegas and len(omegas) != n:
                fail("particles.angular_velocities", f"{len(omegas)} entries", f"must have one per position ({n}) or be empty")

    @property
    def volume(self) -> float:
        """Sphere volume V_p = A3 d^3 [m^3]."""
        try:
            return A3 * self.diameter**3
        except OverflowError:  # an absurd d: inf (the scene refuses the mass)
            return float("inf")


@dataclass(frozen=True)
class ContactSpec:
    """Linear spring-dashpot contact law with Coulomb slip, eqs (1)-(4).

    Attributes:
        normal_stiffness: k_n [N/m].
        tangential_stiffness: k_s [N/m].
        normal_damping: eta_n [N s/m].
        tangential_damping: eta_s [N s/m].
        cohesion: c of eq (4) [N].
        friction_angle: phi of eq (4) [deg], in [0, 90).
        slip_dashpot: model.md [choice] during gross slip: "keep" the tangential
            dashpot (the paper's eq (2) as printed, default) or "drop" it (Cundall).
        tensile_normal: model.md [choice] for a negative total normal force
            e_n + d_n: "allow" it (the paper, default) or "clamp" it at zero.
        restitution: the restitution form of the dashpots: e of a head-on
            particle-particle impact [-], in (0, 1]; 0 (default) means the
            dashpots are normal_damping and tangential_damping as given.  With
            e > 0 they are derived (:meth:`resolved`): eta_n = 2 zeta
            sqrt(k_n m / 2), zeta = -ln(e) / sqrt(pi^2 + ln(e)^2), m the particle
            mass with added mass (the mass the contact moves), and eta_s =
            2 zeta sqrt(k_s m_t) with the same damping ratio on the tangential
            mode (m_t its effective mass with rotation, 1/m_t = 2 (1/m + r^2/I));
            a particle-bed impact (m_eff = m) then rebounds with
            exp(-pi (zeta/sqrt 2) / sqrt(1 - zeta^2/2)) (0.62 for e = 0.5).
            normal_damping and tangential_damping must be left at their defaults.
        tangential_dashpot: model.md [choice] of the restitution form's tangential
            dashpot: "same_ratio" (default: eta_s with the normal mode's damping
            ratio, above) or "none" (eta_s = 0, an undamped tangential spring with
            Coulomb slip: the ViscElMat law of YADE, whose restitution form damps
            the normal mode only, the code of Maurin et al. 2015).  Only with
            restitution > 0.
        friction_coefficient: the friction form of eq (4): mu = tan(phi) [-],
            >= 0; 0 (default) means friction_angle gives it.  With mu > 0,
            phi = atan(mu) and friction_angle must be left at its default.
        side_wall_friction_coefficient: mu_w, the Coulomb friction of the grains
            on the side walls of a narrow channel (model.md [choice], off in the
            paper's 2D model) [-], >= 0; 0 (default): none.
        side_wall_load_fraction: beta, the closure of the walls' normal load in
            2D: N_w = beta * sum of the grain's compressive contact normal forces
            (the spanwise part of contact forces between spheres offset across
            the channel; (W - d)/d is its geometric bound in a channel of width
            W) [-], in [0, 1].  The friction mu_w N_w opposes the grain's
            velocity, implicitly (it stops a grain, never reverses it: static
            friction holds exactly).  Both or neither must be > 0.
    """

    normal_stiffness: float = 2.0e4
    tangential_stiffness: float = 1.5e3
    normal_damping: float = 0.1
    tangential_damping: float = 0.01
    cohesion: float = 0.0
    friction_angle: float = 25.0
    slip_dashpot: str = "keep"
    tensile_normal: str = "allow"
    restitution: float = 0.0
    tangential_dashpot: str = "same_ratio"
    friction_coefficient: float = 0.0
    side_wall_friction_coefficient: float = 0.0
    side_wall_load_fraction: float = 0.0

    def __post_init__(self):
        positive("contact.normal_stiffness", self.normal_stiffness)
        positive("contact.tangential_stiffness", self.tangential_stiffness)
        non_negative("contact.normal_damping", self.normal_damping)
        non_negative("contact.tangential_damping", self.tangential_damping)
        non_negative("contact.cohesion", self.cohesion)
        in_range("contact.friction_angle", self.friction_angle, 0.0, 90.0)
        choice("contact.slip_dashpot", self.slip_dashpot, ("keep", "drop"))
        choice("contact.tensile_normal", self.tensile_normal, ("allow", "clamp"))
        in_range("contact.restitution", self.restitution, 0.0, 1.0, closed_high=True)
        choice("contact.tangential_dashpot", self.tangential_dashpot, ("same_ratio", "none"))
        non_negative("contact.friction_coefficient", self.friction_coefficient)
        non_negative("contact.side_wall_friction_coefficient", self.side_wall_friction_coefficient)
        in_range("contact.side_wall_load_fraction", self.side_wall_load_fraction, 0.0, 1.0, closed_high=True)
        if (self.side_wall_friction_coefficient > 0.0) != (self.side_wall_load_fraction > 0.0):
            name, value = (("contact.side_wall_load_fraction", self.side_wall_load_fraction) if self.side_wall_load_fraction == 0.0
                           else ("contact.side_wall_friction_coefficient", self.side_wall_friction_coefficient))
            fail(name, value, "must be > 0 together with the other of contact.side_wall_friction_coefficient and "
                 "contact.side_wall_load_fraction (the side-wall friction needs both), or both 0 (none)")
        defaults = ContactSpec.__dataclass_fields__
        if self.restitution == 0.0 and self.tangential_dashpot != defaults["tangential_dashpot"].default:
            fail("contact.tangential_dashpot", self.tangential_dashpot, "chooses the tangential dashpot of the restitution "
                 "form: set contact.restitution > 0, or give contact.tangential_damping itself")
        if self.restitution > 0.0:
            for name in ("normal_damping", "tangential_damping"):
                if getattr(self, name) != defaults[name].default:
                    fail(f"contact.{name}", getattr(self, name), f"is derived from contact.restitution = {self.restitution!r}: "
                         "leave it out, or set contact.restitution = 0 to give the dashpots")
        if self.friction_coefficient > 0.0 and self.friction_angle != defaults["friction_angle"].default:
            fail("contact.friction_angle", self.friction_angle, f"is derived from contact.friction_coefficient = "
                 f"{self.friction_coefficient!r} (phi = atan(mu)): leave it out, or set contact.friction_coefficient = 0")

    @property
    def side_wall_friction(self) -> float:
        """mu_w * beta: the side walls' friction per unit compressive contact load (0: none)."""
        return self.side_wall_friction_coefficient * self.side_wall_load_fraction

    def resolved(self, mass: float, inertia: float, diameter: float) -> "ContactSpec":
        """The same law with k and eta stated: the dashpots from ``restitution``, phi from ``friction_coefficient``.

        Args:
            mass: the particle mass the contact moves, with added mass [kg].
            inertia: the particle's moment of inertia [kg m^2].
            diameter: d [m].

        Returns:
            ``self`` where neither form is used (so the stated law is untouched),
            else a copy with ``restitution = friction_coefficient = 0`` and the
            derived normal_damping, tangential_damping, friction_angle.
        """
        from warpflow.scene.contact_scales import resolve_contact

        return resolve_contact(self, mass, inertia, diameter)


@dataclass(frozen=True)
class DomainSpec:
    """Periodic channel on a slope.

    Attributes:
        length: periodic length L along x [m].
        slope: theta [deg], in [0, 90).
        gravity: g [m/s^2].
        gravity_model: model.md [choice] for the driving weight W of eqs (5)-(6):
            "buoyant" (default, (sigma - rho) V g), "paper" ((m - rho V) g as
            printed, m with added mass) or "steady" (sigma V g sin(theta)
            downstream, (sigma - rho) V g cos(theta) normal).  Without a fluid
            all three are sigma V g.
        ambient_density: rho_a of a still fluid around the grains of a scene
            without [fluid] [kg/m^3], for the added mass only: the inertial mass
            is (sigma + C_M rho_a) V (eq 5), as with a fluid of that density, but
            no drag and no buoyancy act; so it needs gravity = 0 (single-contact
            scenes, e.g. an impact at the paper's contact mass).  0 (default):
            no added mass without a fluid.  With a [fluid] it must be 0.
    """

    length: float = 0.375
    slope: float = 15.0
    gravity: float = 9.81
    gravity_model: str = "buoyant"
    ambient_density: float = 0.0

    def __post_init__(self):
        positive("domain.length", self.length)
        in_range("domain.slope", self.slope, 0.0, 90.0)
        non_negative("domain.gravity", self.gravity)
        choice("domain.gravity_model", self.gravity_model, GRAVITY_OPTIONS)
        non_negative("domain.ambient_density", self.ambient_density)
        if self.ambient_density > 0.0 and self.gravity > 0.0:
            fail("domain.ambient_density", self.ambient_density,
                 f"needs domain.gravity = 0 (it gives the added mass only, no buoyancy or drag; domain.gravity = {self.gravity!r}): "
                 "for a fluid under gravity use a [fluid] table")


@dataclass(frozen=True)
class BedSpec:
    """The fixed bed: glued grains of the mobile diameter, or a flat wall (model.md, Geometry).

    ``placement``:

    - ``"row"`` (default): one row of centres at y = 0, spaced ``spacing`` d
      (adjusted so that a whole number of them fills L), each shifted up or
      down by up to ``jitter`` d: uniform in [-jitter, jitter] d, or, with
      ``jitter_step`` > 0, a random multiple of ``jitter_step`` d in that range
      (flume beds are glued at heights in steps such as d/12); seeded by
      ``numerics.seed``.
    - ``"deposit"``: a bed frozen from a settled deposit of ``layers`` x
      round(L/d) grains, built by sequential deposition with rolling (each
      grain dropped at a random x falls, then rolls over the grains it meets
      until it rests on two of them or on the floor below the lowest centres,
      y = -d/2); deterministic for a seed, :mod:`warpflow.scene.deposit`.
    - ``"flat"``: no glued grains; a flat frictional wall at y = d/2 (where the
      top of the default row of centres at y = 0 is), in contact with the
      mobile grains under the particle-bed law (eqs (1)-(4), m_eff = m).
    - ``"given"``: the centres in ``positions``; ``"none"``: no bed (a periodic
      box, e.g. for tests).

    The bed top y_b (where the fluid grid starts): the mean centre height plus
    d/2 (row, given; the paper's bed top is at y = 0.1 cm with centres at 0),
    of the grains exposed at the top for a deposit, the wall for flat, 0 for
    none.

    Attributes:
        placement: "row", "deposit", "flat", "given" or "none".
        spacing: centre spacing of the row in diameters, in (0, 2): wider gaps let particles through.
        jitter: the row's vertical jitter range in diameters, in [0, 0.5].
        jitter_step: the row's height step in diameters: 0 (default) continuous,
            else heights are random multiples of it, in [0.001, min(0.5, jitter)].
        layers: grains of the deposit in rows' worth (layers x round(L/d)), integer in [1, 16].
        positions: given centres [[x, y], ...] [m].
    """

    placement: str = "row"
    spacing: float = 1.0
    jitter: float = 0.0
    jitter_step: float = 0.0
    layers: int = 3
    positions: tuple = ()

    def __post_init__(self):
        choice("bed.placement", self.placement, BED_PLACEMENTS)
        v = finite("bed.spacing", self.spacing)
        if not 0.0 < v < 2.0:
            fail("bed.spacing", self.spacing, "must lie in (0, 2) diameters: at 2 or more particles fall through the bed")
        in_range("bed.jitter", self.jitter, 0.0, 0.5, closed_high=True)
        in_range("bed.jitter_step", self.jitter_step, 0.0, 0.5, closed_high=True)
        if 0.0 < self.jitter_step < MIN_JITTER_STEP:
            fail("bed.jitter_step", self.jitter_step, f"must be 0 (continuous heights) or at least {MIN_JITTER_STEP} diameters")
        if self.jitter_step > 0.0 and self.jitter_step > self.jitter:
            fail("bed.jitter_step", self.jitter_step, f"must be 0 (continuous heights) or at most bed.jitter = {self.jitter!r} (the range of the steps)")
        integer("bed.layers", self.layers, 1)
        if self.layers > MAX_DEPOSIT_LAYERS:
            fail("bed.layers", self.layers, f"must be an integer in [1, {MAX_DEPOSIT_LAYERS}]")
        object.__setattr__(self, "positions", points("bed.positions", self.positions))
        if self.placement == "given" and not self.positions:
            fail("bed.positions", [], "must hold at least one [x, y] when bed.placement = 'given'")


@dataclass(frozen=True)
class FluidSpec:
    """The layer-averaged fluid of eqs (8)-(14); a scene without it is dry.

    Attributes:
        density: rho [kg/m^3].
        kinematic_viscosity: nu [m^2/s] (for the Reynolds-number drag laws).
        depth: flow depth h above the bed top [m].
        layer_count: number of layers M, dy = h / M.
        mixing_length_coefficient: k_f of eq (12) [-].
        karman: kappa of the capped mixing length [-].
        roughness_height: z0 of the capped mixing length [m]; 0 means d/30.
        mixing_length: "capped" (default, min(l0, kappa (y - y_b + z0))),
            "paper" (l0 of eq (12), uncapped; needs C > 0 on every face) or
            "li_sawamoto" (Li & Sawamoto 1995: kappa times the integral from
            the bed of (phi_max - phi) / phi_max; kappa (y - y_b) in clear water).
        bed_mixing_length: the capped l at the bed face: "log_law" (default, the
            wall-function value kappa (dy/2) / ln(1 + dy/(2 z0)), right at any dy)
            or "linear" (kappa z0, right only for dy << z0).
        fluid_fraction_in_stress: model.md [choice]: multiply tau_f by (1 - C)
            (Egashira's interstitial-fluid stress) or not (the paper, default).
        drag_law: "constant" (C_D = drag_coefficient, the paper's form, default),
            "dallavalle", "dallavalle_linear" (0.44 + 24.4/Re, YADE's form),
            "schiller_naumann" or "none" (no drag on the grains and
            no reaction on the fluid, which is still solved: clear water).
        drag_coefficient: C_D for the constant law [-].
        hindrance_exponent: n of the hindrance factor (1 - C)^-n; 0 is off.
        above_surface: model.md [choice] for a particle whose centre is above the
            water surface: "dry" (no drag, no buoyancy, default) or "submerged"
            (U(h) extended upward, buoyant weight kept).
        update_interval: the fluid is solved every this many DEM substeps.
        tolerance: Newton relative residual tolerance [-].
        max_iterations: Newton iteration limit.
        channel_width: W [m], the spanwise width of the channel over which
            the layer averages and the fluid momentum balance are taken (a
            flume one grain wide: W slightly above d).  0 (default): the slab
            one diameter thick, W = d.  With W > 0 the layer fraction of
            eq (14) is the volume fraction over the width, C d / W, in every
            fluid closure and in the reported C; must be >= particles.diameter.
        viscous_stress: add the viscous stress rho phi_f nu dU/dy to the
            mixing-length stress of eq (11) (phi_f = 1 - C with
            fluid_fraction_in_stress); default false (the paper's eq (11)).
        max_volume_fraction: phi_max of mixing_length = "li_sawamoto" [-], in (0, 1).
        side_wall_friction: the shear of the two side walls (width W) on the
            fluid: "none" (default), "laminar" (6 rho nu U / W), "smooth" (the
            larger of that and Dean's 0.0365 rho U^2 (|U| W / nu)^(-1/4)) or
            "yade_natural_log" (Maurin et al.'s code, below laminar); fluid/walls.py.
        turbulent_fluctuations: "none" (default: each grain sees U(y)) or
            "random_walk" (plus a fluctuation of the size of the local
            u* = sqrt(tau_t / rho), kept for an eddy lifetime; Maurin et al.
            2015; warpflow.fluid.fluctuations).
        fluctuation_lifetime: "eddy_turnover" (default: every grain redraws
            each h_w / U_w) or "local" (0.33 kappa z / u* per grain).
        fluctuation_correlation: "correlated" (default: <u'v'> = -u*^2) or
            "independent".
        fluctuation_spanwise: also draw w' (YADE's third component), felt in
            the drag's slip speed only; default false.
        fluctuation_bed_concentration: grains below the highest layer whose
            C has a local maximum above this [-] (the packed bed) get none.
    """

    density: float = 1000.0
    kinematic_viscosity: float = 1.0e-6
    depth: float = 0.0139
    layer_count: int = 32
    mixing_length_coefficient: float = 0.16
    karman: float = 0.4
    roughness_height: float = 0.0
    mixing_length: str = "capped"
    bed_mixing_length: str = "log_law"
    fluid_fraction_in_stress: bool = False
    drag_law: str = "constant"
    drag_coefficient: float = 0.4
    hindrance_exponent: float = 0.0
    above_surface: str = "dry"
    update_interval: int = 100
    tolerance: float = 1.0e-10
    max_iterations: int = 50
    channel_width: float = 0.0
    viscous_stress: bool = False
    max_volume_fraction: float = 0.51
    side_wall_friction: str = "none"
    turbulent_fluctuations: str = "none"
    fluctuation_lifetime: str = "eddy_turnover"
    fluctuation_correlation: str = "correlated"
    fluctuation_bed_concentration: float = 0.5
    fluctuation_spanwise: bool = False

    def __post_init__(self):
        positive("fluid.density", self.density)
        positive("fluid.kinematic_viscosity", self.kinematic_viscosity)
        positive("fluid.depth", self.depth)
        integer("fluid.layer_count", self.layer_count, 2)
        positive("fluid.mixing_length_coefficient", self.mixing_length_coefficient)
        positive("fluid.karman", self.karman)
        non_negative("fluid.roughness_height", self.roughness_height)
        choice("fluid.mixing_length", self.mixing_length, MIXING_LENGTH_OPTIONS)
        choice("fluid.bed_mixing_length", self.bed_mixing_length, BED_MIXING_LENGTH_OPTIONS)
        boolean("fluid.fluid_fraction_in_stress", self.fluid_fraction_in_stress)
        choice("fluid.drag_law", self.drag_law, DRAG_LAWS)
        positive("fluid.drag_coefficient", self.drag_coefficient)
        non_negative("fluid.hindrance_exponent", self.hindrance_exponent)
        choice("fluid.above_surface", self.above_surface, ABOVE_SURFACE_OPTIONS)
        integer("fluid.update_interval", self.update_interval, 1)
        if not 0.0 < finite("fluid.tolerance", self.tolerance) < 1.0:
            fail("fluid.tolerance", self.tolerance, "must lie in (0, 1) (a relative residual)")
        integer("fluid.max_iterations", self.max_iterations, 1)
        non_negative("fluid.channel_width", self.channel_width)
        boolean("fluid.viscous_stress", self.viscous_stress)
        if not 0.0 < finite("fluid.max_volume_fraction", self.max_volume_fraction) < 1.0:
            fail("fluid.max_volume_fraction", self.max_volume_fraction, "must lie in (0, 1) (phi_max of Li & Sawamoto)")
        choice("fluid.side_wall_friction", self.side_wall_friction, SIDE_WALL_FRICTION_OPTIONS)
        choice("fluid.turbulent_fluctuations", self.turbulent_fluctuations, FLUCTUATION_OPTIONS)
        choice("fluid.fluctuation_lifetime", self.fluctuation_lifetime, FLUCTUATION_LIFETIME_OPTIONS)
        choice("fluid.fluctuation_correlation", self.fluctuation_correlation, FLUCTUATION_CORRELATION_OPTIONS)
        boolean("fluid.fluctuation_spanwise", self.fluctuation_spanwise)
        if not 0.0 < finite("fluid.fluctuation_bed_concentration", self.fluctuation_bed_concentration) < 1.0:
            fail("fluid.fluctuation_bed_concentration", self.fluctuation_bed_concentration,
                 "must lie in (0, 1) (a volume fraction)")


@dataclass(frozen=True)
class NumericsSpec:
    """Time integration, neighbour search, buffers, device and precision.

    Attributes:
        time_step: dt [s]; must stay below the stability limit of the contact law.
        skin: Verlet skin in diameters; the candidate list is rebuilt when a
            particle has moved skin/2 since the last build.
        contact_slots: history slots per particle (contacts at once).
        candidate_slots: Verlet candidates per particle (grown on overflow).
        chunk_steps: substeps launched as one captured graph between host checks.
        cpu_threads: CPU threads that share each substep (disjoint particle ranges,
            bit-identical results; warpflow.stepper.CpuTeam); 0 (default) uses every
            core from 4096 mobile particles on and one thread below.
        device: "cpu", "cuda" or "cuda:N".
        precision: "float64" (default) or "float32".
        seed: seed of every random choice (placement, jitter).
        contact_timing: "interpolated" (default): a contact's first and last
            steps carry the impulse of the part of the step it lasts (its
            onset and release interpolated from the overlap and the normal
            speed, consistent with symplectic Euler's half-step booking), so
            that restitution does not depend on where in a step a contact
            begins or ends (spread 0.006 % at the paper's dt, against 1.4 %
            with "step"); "step": the force of the contact at the
            start of a step acts for the whole step (the engine of the first session).
    """

    time_step: float = 1.0e-6
    skin: float = 0.2
    contact_slots: int = 8
    candidate_slots: int = 16
    chunk_steps: int = 20
    cpu_threads: int = 0
    device: str = "cpu"
    precision: str = "float64"
    seed: int = 0
    contact_timing: str = "interpolated"

    def __post_init__(self):
        positive("numerics.time_step", self.time_step)
        v = finite("numerics.skin", self.skin)
        if not 0.0 < v <= 1.0:
            fail("numerics.skin", self.skin, "must lie in (0, 1] diameters")
        integer("numerics.contact_slots", self.contact_slots, 1)
        integer("numerics.candidate_slots", self.candidate_slots, 1)
        integer("numerics.chunk_steps", self.chunk_steps, 1)
        integer("numerics.cpu_threads", self.cpu_threads, 0)
        if not isinstance(self.device, str) or not (
            self.device == "cpu" or self.device == "cuda" or (self.device.startswith("cuda:") and self.device[5:].isdigit())
        ):
            fail("numerics.device", self.device, "must be 'cpu', 'cuda' or 'cuda:N'")
        choice("numerics.precision", self.precision, ("float64", "float32"))
        integer("numerics.seed", self.seed, 0)
        choice("numerics.contact_timing", self.contact_timing, CONTACT_TIMING_OPTIONS)


@dataclass(frozen=True)
class OutputSpec:
    """What a run writes.

    Attributes:
        path: zarr store path; empty means no store.
        interval: simulated time between outputs [s].
        particles: "all" or "none" or a list of particle indices to record.
        forces: record per-particle forces split by source.
        collisions: record collision events.
        profiles: record layer profiles (with a fluid).
        chunk_outputs: outputs per zarr chunk along time.
    """

    path: str = ""
    interval: float = 1.0e-3
    particles: Any = "all"
    forces: bool = False
    collisions: bool = False
    profiles: bool = True
    chunk_outputs: int = 64

    def __post_init__(self):
        if not isinstance(self.path, str):
            fail("output.path", self.path, "must be a string")
        positive("output.interval", self.interval)
        if isinstance(self.particles, str):
            choice("output.particles", self.particles, ("all", "none"))
        else:
            if not isinstance(self.particles, (list, tuple)):
                fail("output.particles", self.particles, "must be 'all', 'none' or a list of particle indices")
            for k, i in enumerate(self.particles):
                if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
                    fail(f"output.particles[{k}]", i, "must be an integer particle index (not truncated from a number)")
            idx = tuple(int(i) for i in self.particles)
            if any(i < 0 for i in idx):
                fail("output.particles", list(idx), "indices must be >= 0")
            object.__setattr__(self, "particles", idx)
        for name in ("forces", "collisions", "profiles"):
            if not isinstance(getattr(self, name), bool):
                fail(f"output.{name}", getattr(self, name), "must be true or false")
        integer("output.chunk_outputs", self.chunk_outputs, 1)

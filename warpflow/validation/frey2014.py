"""Frey (2014): bedload of glass spheres in a one-grain-wide flume on a 10 % slope, as warpflow scenes.

The experiment (Frey 2014, Earth Surf. Process. Landforms 39, 646; reproduced
with a coupled DEM and 1D mixing-length fluid by Maurin, Chauchat, Chareyre &
Frey 2015, Phys. Fluids 27, 113302) and its facts
(``../shared/reference/frey2014/README.md``):

- glass spheres d = 6 mm, rho_s = 2500 kg/m^3, in water (1000 kg/m^3,
  nu = 1e-6 m^2/s), a channel W = 6.5 mm wide on a slope of 0.1 rad;
- a bed of spheres glued at random heights in steps of d/12 spanning 11 d/12;
- N_layers = 7.08, 7.37, 7.30 diameters of mobile grains per unit bed length
  (N = N_layers L / d grains in a period L), free surface 5.3, 5.7, 5.9 cm
  above the channel bottom for runs 6, 14, 20;
- measured: phi(z) and u_p(z) over the channel width, z above the channel
  bottom in diameters; Qs* = int phi u_p dz / sqrt((rho_s/rho - 1) g d^3).

Geometry of the scenes.  A one-grain-wide flume is a slab of spheres whose
centres move in a plane: warpflow's 2D DEM.  z = 0 (the "channel bottom" of
the data) is the nominal mean height of the glued bed centres: the bed grains
sit at z = (k - 11/2) d/12, k uniform in 0..11, one per diameter of length (as
in Maurin et al.'s construction, whose fluid grid starts there).  This is
also what the data say: the solid measured above the first measured height
plus the bed and the mobile grains below it only fit into the flume with
this reference (run 6: 3.9 d of solid per unit area in all, 2.07 d above
z = 3.14 d, so 1.83 d below, a mean phi of 0.45 over -0.96 d..3.14 d; with
z = 0 at the floor under the bed it would be 0.58, above the packing limit of
the flume, 0.56).  warpflow's fluid grid starts at the bed top y_b (the mean
bed centre + d/2, about z = d/2) and ends at the free surface.

The bed is ``placement = "given"`` (the exact 12 levels of the experiment;
the row's ``jitter_step`` draws 2K + 1 levels symmetric about 0, so it cannot
give the 12 levels, which are symmetric about a half step).

The closures (one set for every run, no per-run tuning; values from the
facts or the model's standard physical values):

- contact: restitution 0.5 (particle-particle; the single dashpot then gives
  0.62 particle-bed), friction coefficient 0.4, normal stiffness in the rigid
  limit k_n = 1e4 P d with P = (rho_s - rho) phi_max N_layers d g cos(theta)
  the largest static particle pressure (Maurin et al.); the tangential mode
  of the reference model's code (YADE's ViscElMat, en = 0.5, et = 0, Poisson
  ratio 0.5): k_s = k_n / 2, no tangential dashpot, the normal force clamped
  at zero (``tangential_dashpot = "none"``, ``tensile_normal = "clamp"``);
- fluid: Li & Sawamoto's mixing length (kappa = 0.41, phi_max = 0.51), the
  viscous stress, the fluid fraction in the stresses, the side-wall friction
  on the fluid with the reference model's code's law
  (``side_wall_friction = "yade_natural_log"``, below laminar; the physical
  laws ``"laminar"`` and ``"smooth"`` bracket the measured transport,
  docs/validation-frey2014.md),
  the volume fraction over W = 6.5 mm, the drag of the reference model's code
  (YADE's HydroForceEngine, which calls it Dallavalle's: C_D = 0.44 + 24.4/Re,
  ``drag_law = "dallavalle_linear"``) with Richardson-Zaki hindrance
  (1 - phi)^-3.1, the steady free-surface driving weight
  (``gravity_model = "steady"``), added mass C_M = 0.5, no drag above the
  free surface, and the grains' turbulent velocity fluctuations (Maurin et
  al.'s discrete random walk with their code's local lifetime 0.33 kappa z / u*
  and its three components, the spanwise one felt in the drag's slip speed,
  ``turbulent_fluctuations = "random_walk"``, ``fluctuation_lifetime = "local"``,
  ``fluctuation_spanwise = true``);
- numerics: dt = t_c / 20, the fluid every ~2 ms, dy ~ d/8.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from warpflow.scene import BedSpec, ContactSpec, DomainSpec, FluidSpec, NumericsSpec, OutputSpec, ParticleSpec, Scene
from warpflow.scene.contact_scales import ContactScales

__all__ = [
    "DIAMETER", "GRAIN_DENSITY", "WATER_DENSITY", "VISCOSITY", "WIDTH", "SLOPE", "GRAVITY", "PHI_MAX",
    "RUNS", "FreyRun", "MeasuredProfile", "measured_profile", "measurement_heights", "frey2014_scene",
    "bed_centres", "qs_star_scale", "DEFAULT_LENGTH_DIAMETERS", "check_run", "static_pressure",
]

DIAMETER = 6.0e-3
GRAIN_DENSITY = 2500.0
WATER_DENSITY = 1000.0
VISCOSITY = 1.0e-6
WIDTH = 6.5e-3
SLOPE = 0.1  # rad
GRAVITY = 9.81
#: phi_max of Li & Sawamoto's mixing length and of the static pressure, Maurin et al. 2015
PHI_MAX = 0.51
KARMAN = 0.41
RESTITUTION = 0.5
FRICTION_COEFFICIENT = 0.4
#: k_n / (P d) of the rigid limit (Roux & Combe 2002, as Maurin et al.)
RIGIDITY = 1.0e4
#: k_s / k_n: YADE's ViscElMat with Poisson ratio 0.5, Maurin et al.'s script (until the ninth session 2/7)
STIFFNESS_RATIO = 0.5
#: contact.tangential_dashpot and contact.tensile_normal of the reference code's contact law (ViscElMat: the
#: restitution form damps the normal mode only; the normal force is clamped at zero).  The paper's law (a
#: tangential dashpot with the normal mode's damping ratio, kept in gross slip) was the default until the ninth
#: session: its viscous friction in sliding contacts is ten times Coulomb's for these grains (docs, point 7)
TANGENTIAL_DASHPOT = "none"
TENSILE_NORMAL = "clamp"
RICHARDSON_ZAKI = 3.1
ADDED_MASS = 0.5
#: dt = t_c / this
DT_FRACTION = 20
#: the fluid is solved about this often [s]
FLUID_INTERVAL = 2.0e-3
#: dy about d / this
LAYER_FRACTION = 8
#: the period L / d of the validation: run 6 transports 2-4x more at 400 d than at 200 d, and the three runs at 400 d
#: fit the 30 min budget two at a time (docs/validation-frey2014.md, "Statistical errors, channel length")
DEFAULT_LENGTH_DIAMETERS = 400

_DATA = Path(__file__).with_name("data")


@dataclass(frozen=True)
class FreyRun:
    """One run of Frey (2014).

    Attributes:
        run: the run number.
        free_surface: height of the free surface above the channel bottom [m].
        layers: N_layers, diameters of mobile grains per unit bed length [-].
        qs_star: measured Qs* (integrated over the measured points), or None.
    """

    run: int
    free_surface: float
    layers: float
    qs_star: float | None


RUNS = {
    6: FreyRun(6, 0.053, 7.08, 0.066),
    14: FreyRun(14, 0.057, 7.37, None),
    20: FreyRun(20, 0.059, 7.30, 0.194),
}


@dataclass(frozen=True)
class MeasuredProfile:
    """A measured profile: z / d, phi, u_p [m/s] (numpy arrays)."""

    run: int
    z_over_d: np.ndarray
    phi: np.ndarray
    u_p: np.ndarray


def check_run(run) -> FreyRun:
    """The facts of a run; ValueError naming the run and the runs there are."""
    if isinstance(run, bool) or run not in RUNS:
        raise ValueError(f"run = {run!r}: must be one of {sorted(RUNS)} (Frey 2014's runs 6, 14, 20)")
    return RUNS[run]


def measured_profile(run: int) -> MeasuredProfile | None:
    """The measured profile of a run (runs 6 and 20), or None (run 14 is not published here)."""
    check_run(run)
    path = _DATA / f"frey2014_run{run}.csv"
    if not path.exists():
        return None
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return MeasuredProfile(run, data[:, 0].copy(), data[:, 1].copy(), data[:, 2].copy())


def measurement_heights(run: int) -> np.ndarray:
    """z / d where the run's profile is reported: the measured heights, or for run 14 (no data)
    a uniform spacing of d/15 from 2 d to 10 d."""
    measured = measured_profile(run)
    if measured is not None:
        return measured.z_over_d
    return np.round(np.arange(2.0 * 15, 10.0 * 15 + 0.5) / 15.0, 12)


def qs_star_scale() -> float:
    """sqrt((rho_s / rho - 1) g d^3) [m^2/s]: Qs* = q / this."""
    return math.sqrt((GRAIN_DENSITY / WATER_DENSITY - 1.0) * GRAVITY * DIAMETER**3)


def bed_centres(count: int, seed: int) -> np.ndarray:
    """The glued bed: one grain per d of length at z = (k - 11/2) d / 12, k uniform in 0..11 [m], shape (count, 2)."""
    rng = np.random.default_rng([seed, 2014])
    k = rng.integers(0, 12, count)
    x = (np.arange(count) + 0.5) * DIAMETER
    return np.stack([x, (k - 5.5) * DIAMETER / 12.0], axis=1)


def static_pressure(layers: float) -> float:
    """The largest static particle pressure P = (rho_s - rho) phi_max N_layers d g cos(theta) [Pa] (Maurin et al.)."""
    return (GRAIN_DENSITY - WATER_DENSITY) * PHI_MAX * layers * DIAMETER * GRAVITY * math.cos(SLOPE)


def frey2014_scene(run: int, length_diameters: int = DEFAULT_LENGTH_DIAMETERS, seed: int = 0,
                   device: str = "cpu") -> Scene:
    """The scene of one run of Frey (2014) in a period of ``length_diameters`` d (see the module docstring).

    Args:
        run: 6, 14 or 20.
        length_diameters: L / d, an integer >= 20.
        seed: seed of the bed heights and the initial lattice.
        device: numerics.device.
    """
    facts = check_run(run)
    if isinstance(length_diameters, bool) or not isinstance(length_diameters, (int, np.integer)) or length_diameters < 20:
        raise ValueError(f"length_diameters = {length_diameters!r}: must be an integer >= 20 (L / d)")
    d = DIAMETER
    n = int(length_diameters)
    length = n * d
    bed = bed_centres(n, seed)
    bed_top = float(bed[:, 1].mean()) + 0.5 * d
    depth = facts.free_surface - bed_top
    count = int(round(facts.layers * n))
    # the generated lattice holds round(C L H d / V) grains: C chosen for exactly `count` over the flow depth
    volume = math.pi / 6.0 * d**3
    concentration = count * volume / (length * depth * d)
    particles = ParticleSpec(diameter=d, density=GRAIN_DENSITY, added_mass_coefficient=ADDED_MASS,
                             concentration=concentration, depth=depth)
    k_n = RIGIDITY * static_pressure(facts.layers) * d
    contact = ContactSpec(normal_stiffness=float(f"{k_n:.6g}"), tangential_stiffness=float(f"{STIFFNESS_RATIO * k_n:.6g}"),
                          restitution=RESTITUTION, friction_coefficient=FRICTION_COEFFICIENT,
                          tangential_dashpot=TANGENTIAL_DASHPOT, tensile_normal=TENSILE_NORMAL)
    scales = ContactScales.of(particles, contact, WATER_DENSITY)
    dt = float(f"{scales.duration_pp / DT_FRACTION:.3g}")
    interval = max(1, int(round(FLUID_INTERVAL / dt)))
    layer_count = max(2, int(round(depth / (d / LAYER_FRACTION))))
    fluid = FluidSpec(
        density=WATER_DENSITY, kinematic_viscosity=VISCOSITY, depth=depth, layer_count=layer_count,
        karman=KARMAN, mixing_length="li_sawamoto", max_volume_fraction=PHI_MAX, viscous_stress=True,
        fluid_fraction_in_stress=True, channel_width=WIDTH, side_wall_friction="yade_natural_log",
        drag_law="dallavalle_linear", hindrance_exponent=RICHARDSON_ZAKI, above_surface="dry", update_interval=interval,
        turbulent_fluctuations="random_walk", fluctuation_lifetime="local", fluctuation_spanwise=True,
    )
    scene = Scene(
        name=f"frey2014-run{run}",
        particles=particles,
        contact=contact,
        domain=DomainSpec(length=length, slope=math.degrees(SLOPE), gravity=GRAVITY, gravity_model="steady"),
        bed=BedSpec(placement="given", positions=tuple(map(tuple, bed.tolist()))),
        fluid=fluid,
        numerics=NumericsSpec(time_step=dt, seed=seed, device=device),
        output=OutputSpec(interval=interval * dt, forces=False, collisions=False, profiles=True),
    )
    if scene.generated_particle_count() != count:
        raise AssertionError(f"frey2014_scene: {scene.generated_particle_count()} grains generated, {count} wanted")
    return scene

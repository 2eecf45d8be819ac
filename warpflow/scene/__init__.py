"""Scenes as declarative, validated data, loaded from and saved to TOML.

A :class:`Scene` is frozen: every section checks its own fields in
``__post_init__`` (the field, the value, what is allowed) and the scene checks
what needs several sections at once (the time step against the stability limit
of the contact law, initial overlaps, particles outside the domain).  Kernels
trust what a scene holds.  All quantities are SI; angles are in degrees in the
scene and in radians inside the code.

The sections and their TOML tables::

    [particles]   diameter, density, added_mass_coefficient, placement
    [contact]     k_n, k_s, eta_n, eta_s, c, phi and the model.md [choice] options
    [domain]      periodic length, slope, gravity, gravity_model, ambient_density
    [bed]         the fixed bed: a glued row (spacing, jitter, jitter_step), a settled
                  deposit (layers), a flat wall, given centres, or none
    [fluid]       optional: no table, no fluid (a dry granular scene)
    [numerics]    time step, neighbour skin, buffer capacities, device, precision, seed
    [output]      where and how often to write

A scene file (:meth:`Scene.from_dict`, hence ``from_toml`` and ``load``) must
hold ``[particles]``, ``[contact]`` and ``[domain]`` (:data:`REQUIRED_TABLES`:
what is simulated has no meaningful default); an empty file is refused.  The
other tables are optional, with the defaults documented on their sections:
``[bed]`` a row of glued grains at spacing d without jitter, ``[fluid]``
absent means dry, ``[numerics]`` the paper's dt = 1e-6 s on the CPU in
float64, ``[output]`` every 1 ms, all particles.  A field missing inside a
table takes its section's documented default.  A scene file must also have
mobile particles and, with a fluid, particles denser than the fluid; a scene
built in Python may have neither (the fluid alone, a neutrally buoyant grain).

Every scene, however built, is refused before anything is allocated when its
sizes are absurd (:mod:`warpflow.scene.memory`): more than 2^31 - 1 particles,
a domain longer than 1e12 d, or an estimated memory (from the particle and
bed counts, contact slots, candidates and layers) above the machine's
physical memory; the message gives the estimate.  Counts are integers, never
truncated from a number (``output.particles = [1.7]`` is refused).

The bed (``[bed] placement``, :class:`BedSpec`):

- ``row`` (default): glued grains at y = 0 spaced ``spacing`` d, heights
  jittered by up to ``jitter`` d, continuously or (``jitter_step`` > 0) in
  random multiples of ``jitter_step`` d (e.g. 1/12, as flume beds are built);
- ``deposit``: ``layers`` x round(L/d) grains frozen as they settle by
  sequential deposition with rolling (:mod:`warpflow.scene.deposit`: rigid,
  gravity-stable, no overlaps, deterministic for ``numerics.seed``, ~0.1 s);
- ``flat``: no grains; a flat frictional wall at y = d/2 under the
  particle-bed contact law (eqs (1)-(4), m_eff = m, tangential history);
- ``given`` centres, or ``none``.

The bed top y_b (:attr:`Scene.bed_top`: where the fluid grid starts, the
height origin of the results) is the mean centre height plus d/2 of the row,
of the given centres or of the deposit's grains exposed at the top; the wall
for ``flat``.

Without a ``[fluid]``, ``domain.ambient_density`` gives the grains the added
mass C_M rho_a V of a still fluid and nothing else (no drag, no buoyancy, so
it needs gravity = 0): single-contact scenes at the paper's contact mass.
``fluid.drag_law = "none"`` switches the drag off (the fluid is still
solved, with no reaction from the grains).

Modules: ``specs`` (the sections and their field checks), ``geometry`` (the
bed, the generated lattice and the overlap check, computed once per distinct
scene; ``deposit``, the settled-deposit bed), ``contact_scales`` (the analytic
contact numbers), ``memory`` (sizes
and the memory estimate).  ``A2`` and ``A3`` are re-exported from
:mod:`warpflow.derived`.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from warpflow.derived import A2, A3
from warpflow.scene._checks import SceneError, fail
from warpflow.scene.contact_scales import ContactScales
from warpflow.scene.geometry import generated_particle_count, scene_geometry
from warpflow.scene.memory import check_has_particles, check_sizes, memory_estimate, scene_sizes
from warpflow.scene.specs import BedSpec, ContactSpec, DomainSpec, FluidSpec, NumericsSpec, OutputSpec, ParticleSpec

__all__ = [
    "SceneError",
    "ParticleSpec",
    "ContactSpec",
    "DomainSpec",
    "BedSpec",
    "FluidSpec",
    "NumericsSpec",
    "OutputSpec",
    "Scene",
    "ContactScales",
    "A2",
    "A3",
]


_SECTIONS = {
    "particles": ParticleSpec,
    "contact": ContactSpec,
    "domain": DomainSpec,
    "bed": BedSpec,
    "fluid": FluidSpec,
    "numerics": NumericsSpec,
    "output": OutputSpec,
}


#: largest periodic length in neighbour cells (1 + skin) d: Warp's hash grid holds at most 2^31 - 1 cells,
#: and warpflow.neighbours uses up to 4096 across the height
MAX_GRID_CELLS_X = (2**31 - 1) // 4096
#: largest particle layer or fluid depth in particle diameters
MAX_HEIGHT_DIAMETERS = 1e12


def _check_initial_speeds(scene: "Scene") -> None:
    """Refuse initial velocities that move a particle more than skin/2 in one substep (the Verlet list would miss contacts)."""
    p, n = scene.particles, scene.numerics
    step = 0.5 * n.skin * p.diameter  # [m] per substep
    if p.placement == "given" and p.velocities:
        speeds = np.hypot(*np.asarray(p.velocities, dtype=np.float64).T)
        k = int(np.argmax(speeds))
        name, value, speed = f"particles.velocities[{k}]", list(p.velocities[k]), float(speeds[k])
    elif p.placement == "generate":
        name, value, speed = "particles.velocity", p.velocity, abs(p.velocity)
    else:
        return
    if not speed * n.time_step <= step:
        fail(name, value, f"moves {speed * n.time_step / p.diameter:.3g} d per substep at numerics.time_step = "
             f"{n.time_step!r} s; at most numerics.skin/2 = {0.5 * n.skin:g} d (a speed of at most {step / n.time_step:.4g} m/s), "
             "or the neighbour lists miss contacts")

#: tables a scene file must hold (what is simulated: the grains, their contact law, the channel)
REQUIRED_TABLES = ("particles", "contact", "domain")


def _required_list() -> str:
    return ", ".join(f"[{key}]" for key in REQUIRED_TABLES)


def _optional_list() -> str:
    notes = {"bed": "a row of glued grains", "fluid": "absent: dry", "numerics": "dt = 1e-6 s on the CPU", "output": "every 1 ms"}
    return ", ".join(f"[{key}] ({notes[key]})" for key in _SECTIONS if key not in REQUIRED_TABLES)


def _check_scene_file(scene: "Scene") -> None:
    """What a scene file may not be, though a scene built in Python may (tests of the fluid alone, of the drag on a
    neutrally buoyant grain): without mobile particles, or with particles not denser than the fluid."""
    check_has_particles(scene)
    p, fl = scene.particles, scene.fluid
    if fl is not None and not p.density > fl.density:
        fail("particles.density", p.density, f"must exceed fluid.density = {fl.density!r} kg/m^3 "
             "(particles not denser than the fluid float: no bed load, no debris flow)")


@dataclass(frozen=True)
class Scene:
    """A whole scene: validated on construction, TOML in and out.

    The initial centres (bed and mobile) are generated and checked once, on
    construction, and kept (`warpflow.scene.geometry.scene_geometry`; a
    ``replace()`` that keeps the particle and bed sections, L and the seed
    reuses them).

    Attributes:
        name: free text naming the scene.
        particles, contact, domain, bed, numerics, output: the sections.
        fluid: the fluid section, or None for a dry scene.
    """

    name: str = "scene"
    particles: ParticleSpec = field(default_factory=ParticleSpec)
    contact: ContactSpec = field(default_factory=ContactSpec)
    domain: DomainSpec = field(default_factory=DomainSpec)
    bed: BedSpec = field(default_factory=BedSpec)
    fluid: FluidSpec | None = None
    numerics: NumericsSpec = field(default_factory=NumericsSpec)
    output: OutputSpec = field(default_factory=OutputSpec)

    def __post_init__(self):
        if not isinstance(self.name, str):
            fail("name", self.name, "must be a string")
        for key, cls in _SECTIONS.items():
            value = getattr(self, key)
            if value is None and key == "fluid":
                continue
            if not isinstance(value, cls):
                fail(key, value, f"must be a {cls.__name__}")
        p = self.particles
        scales = self.contact_scales
        for what, value in (("mass", scales.mass), ("moment of inertia", scales.inertia)):
            if not (math.isfinite(value) and value > 0.0):
                fail("particles.diameter", p.diameter, f"with particles.density = {p.density!r} gives a particle {what} "
                     f"of {value!r}, not a finite number > 0 in double precision; use SI units (m, kg/m^3)")
        dt = self.numerics.time_step
        if not dt < scales.stability_limit:
            if scales.overdamped:
                advice = (f"the particle-particle contact is overdamped (contact.normal_damping = "
                          f"{self.contact.normal_damping!r} N s/m: no rebound, no contact duration), so use dt well "
                          f"below the limit, e.g. dt <= {scales.stability_limit / 10:.3g} s")
            else:
                advice = (f"particle-particle contact duration t_c = {scales.duration_pp:.4g} s; use dt <= t_c/20 = "
                          f"{scales.duration_pp / 20:.3g} s for about 1 % accuracy")
            fail(
                "numerics.time_step",
                dt,
                f"is at or above the stability limit {scales.stability_limit:.4g} s of the contact law "
                f"(symplectic Euler on the {scales.stiffest_mode} mode: dt < 2/omega (sqrt(1 + zeta^2) - zeta)); {advice}",
            )
        d = self.particles.diameter
        cutoff = d * (1.0 + self.numerics.skin)
        if self.domain.length < 3.0 * cutoff:
            fail("domain.length", self.domain.length, f"must be at least 3 (1 + skin) d = {3 * cutoff:.4g} m for the periodic neighbour grid")
        if not self.domain.length <= MAX_GRID_CELLS_X * cutoff:
            fail("domain.length", self.domain.length, f"must be at most {MAX_GRID_CELLS_X} (1 + skin) d = "
                 f"{MAX_GRID_CELLS_X * cutoff:.4g} m (Warp's hash grid holds at most 2^31 - 1 cells, up to 4096 across the height)")
        for name, depth in (("particles.depth", self.particles.depth), ("fluid.depth", self.fluid.depth if self.fluid else 0.0)):
            if not depth <= MAX_HEIGHT_DIAMETERS * d:
                fail(name, depth, f"must be at most {MAX_HEIGHT_DIAMETERS:g} d = {MAX_HEIGHT_DIAMETERS * d:.4g} m "
                     "(heights in double precision resolve an overlap no finer than y 2^-52)")
        _check_initial_speeds(self)
        if self.fluid is not None and self.fluid.depth <= 0.0:
            fail("fluid.depth", self.fluid.depth, "must be > 0")
        if self.fluid is not None and self.fluid.channel_width != 0.0 and not self.fluid.channel_width >= d:
            fail("fluid.channel_width", self.fluid.channel_width,
                 f"must be 0 (the slab one diameter thick) or >= particles.diameter = {d!r} m (a grain must fit between "
                 "the side walls)")
        if self.fluid is not None and self.domain.ambient_density != 0.0:
            fail("domain.ambient_density", self.domain.ambient_density,
                 f"must be 0 in a scene with a [fluid] (the fluid's density {self.fluid.density!r} is the ambient one)")
        if self.bed.placement == "deposit" and self.domain.length < 4.0 * d:
            fail("domain.length", self.domain.length, f"must be at least 4 d = {4 * d:.4g} m for bed.placement = 'deposit'")
        check_sizes(self)  # too many particles, or more memory than this machine: refused before allocating
        geometry = scene_geometry(self.particles, self.bed, self.domain.length, self.numerics.seed)
        object.__setattr__(self, "_geometry", geometry)

    # ------------------------------------------------------------------ derived
    @property
    def fluid_density(self) -> float:
        """rho [kg/m^3], 0 for a dry scene."""
        return 0.0 if self.fluid is None else self.fluid.density

    @property
    def contact_scales(self) -> ContactScales:
        """Analytic contact numbers (mass with the added mass C_M rho V of :attr:`ambient_density`, t_c, e, stability limit)."""
        return ContactScales.of(self.particles, self.contact, self.ambient_density)

    @property
    def ambient_density(self) -> float:
        """rho of the fluid around the grains [kg/m^3] (the added mass): the fluid's, else ``domain.ambient_density``."""
        return self.fluid.density if self.fluid is not None else self.domain.ambient_density

    def bed_positions(self) -> np.ndarray:
        """Bed particle centres, shape (B, 2) [m] (a new array each call)."""
        return self._geometry.bed.copy()

    @property
    def wall_height(self) -> float | None:
        """y of the flat wall (``bed.placement = "flat"``) [m], else None."""
        return self._geometry.wall

    @property
    def bed_top(self) -> float:
        """y_b [m]: mean centre height plus d/2 of the row, the given or the exposed deposit grains; the flat wall; 0 for none."""
        return self._geometry.bed_top

    def memory_estimate(self) -> float:
        """Bytes a run of this scene holds, estimated from its sizes (:mod:`warpflow.scene.memory`)."""
        sizes = scene_sizes(self.particles, self.bed, self.domain, self.fluid, self.numerics)
        return memory_estimate(sizes, self.numerics.precision, self.output.forces, self.output.collisions)

    def generated_particle_count(self) -> int:
        """Particles giving C over the depth in a slab one diameter thick, N = C L H d / (A3 d^3) (eq (14))."""
        return generated_particle_count(self.particles, self.domain.length)

    def particle_positions(self) -> np.ndarray:
        """Initial mobile centres, shape (N, 2) [m] (a new array each call)."""
        return self._geometry.mobile.copy()

    def particle_velocities(self) -> np.ndarray:
        """Initial mobile velocities, shape (N, 2) [m/s]."""
        p = self.particles
        n = len(self._geometry.mobile)
        if p.placement == "given" and p.velocities:
            return np.array(p.velocities, dtype=np.float64).reshape(-1, 2)
        v = np.zeros((n, 2))
        if p.placement == "generate":
            v[:, 0] = p.velocity
        return v

    def particle_angular_velocities(self) -> np.ndarray:
        """Initial angular velocities, shape (N,) [rad/s]."""
        n = len(self._geometry.mobile)
        if self.particles.placement == "given" and self.particles.angular_velocities:
            return np.array(self.particles.angular_velocities, dtype=np.float64)
        return np.zeros(n)

    def replace(self, **sections) -> "Scene":
        """A copy with whole sections or section fields replaced.

        ``scene.replace(numerics={"time_step": 5e-7})`` replaces fields of a
        section; ``scene.replace(fluid=None)`` replaces a whole section.
        """
        changes = {}
        for key, value in sections.items():
            if isinstance(value, dict):
                current = getattr(self, key)
                if current is None:
                    current = _SECTIONS[key]()
                changes[key] = dataclasses.replace(current, **value)
            else:
                changes[key] = value
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ TOML
    def to_dict(self) -> dict:
        """Plain nested dict (TOML tables); tuples become lists."""
        out: dict[str, Any] = {"name": self.name}
        for key in _SECTIONS:
            section = getattr(self, key)
            if section is None:
                continue
            table = {}
            for f in fields(section):
                value = getattr(section, f.name)
                if isinstance(value, tuple):
                    value = [list(v) if isinstance(v, tuple) else v for v in value]
                table[f.name] = value
            out[key] = table
        return out

    @classmethod
    def from_dict(cls, data: dict, as_file: bool = True) -> "Scene":
        """Build and validate a scene; unknown tables or keys are refused.

        ``as_file=False`` skips only what a scene *file* may not be (no mobile
        particles, particles not denser than the fluid): for the scene a store
        was written with, which may come from Python.
        """
        if not isinstance(data, dict):
            fail("scene", data, "must be a table")
        unknown = set(data) - set(_SECTIONS) - {"name"}
        if unknown:
            first = sorted(unknown, key=str)[0]
            fail(first, data[first], "is not a scene table; allowed: name, " + ", ".join(_SECTIONS))
        kwargs: dict[str, Any] = {}
        if "name" in data:
            kwargs["name"] = data["name"]
        for key, section_cls in _SECTIONS.items():
            if key not in data:
                continue
            table = data[key]
            if not isinstance(table, dict):
                fail(key, table, "must be a table")
            allowed = {f.name for f in fields(section_cls)}
            bad = sorted(set(table) - allowed, key=str)
            if bad:
                fail(f"{key}.{bad[0]}", table[bad[0]], f"is not a field of [{key}]; allowed: " + ", ".join(sorted(allowed)))
            kwargs[key] = section_cls(**table)
        if not set(data) - {"name"}:
            raise SceneError(f"the scene is empty: a scene file must hold the tables {_required_list()} "
                             f"(optional: {_optional_list()})")
        missing = [key for key in REQUIRED_TABLES if key not in data]
        if missing:
            raise SceneError(f"table [{missing[0]}] is missing: a scene file must hold the tables {_required_list()} "
                             f"(optional, with documented defaults: {_optional_list()})")
        scene = cls(**kwargs)
        if as_file:
            _check_scene_file(scene)
        return scene

    def to_toml(self) -> str:
        """TOML text that :meth:`from_toml` reads back to an equal scene."""
        import tomli_w

        return tomli_w.dumps(self.to_dict())

    @classmethod
    def from_toml(cls, text: str, as_file: bool = True) -> "Scene":
        """Parse TOML text into a validated scene (``as_file``: see :meth:`from_dict`)."""
        return cls.from_dict(tomllib.loads(text), as_file=as_file)

    def save(self, path: str | Path) -> None:
        """Write the scene as a TOML file."""
        Path(path).write_text(self.to_toml())

    @classmethod
    def load(cls, path: str | Path) -> "Scene":
        """Read a TOML scene file."""
        return cls.from_toml(Path(path).read_text())

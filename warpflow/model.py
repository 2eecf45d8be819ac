"""The model: a scene's constants on one device (one ``wp.struct``) and its double-buffered states.

Particle indices: mobile particles ``0 .. N-1`` first, then the bed
``N .. N+B-1``.  Bed entries of every state have zero velocity and are never
written by the substep kernel (infinite mass).  The model is read-only once
built: the neighbour lists (:mod:`warpflow.neighbours`), the records
(:mod:`warpflow.records`) and the fluid profile (:mod:`warpflow.coupling`)
own their device arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from warpflow.derived import drag_prefactor, driving_weights
from warpflow.kernels.substep import substep_types
from warpflow.scene import Scene

__all__ = ["Model", "State", "init_warp", "MAX_OVERLAP_FRACTION", "particles_per_thread"]

#: an overlap beyond this fraction of d stops the run (instability check)
MAX_OVERLAP_FRACTION = 0.1


def init_warp() -> None:
    """Initialise Warp once; quiet (no banner, no "Module ... load" lines, no CUDA-driver line on a
    CPU machine) unless the ``warpflow`` logger is at DEBUG (``-v``): :func:`warpflow.log.init_warp`."""
    from warpflow.log import init_warp as _init_warp

    _init_warp()


def particles_per_thread(device) -> int:
    """CPU: a thread walks a block of 128 particles (arguments loaded once per block); CUDA: one."""
    return 1 if device.is_cuda else 128


@dataclass
class State:
    """One buffer of the particle state and contact history.

    Attributes:
        positions: centres, (N+B,) vec2 [m]; x in [0, L).
        velocities: (N+B,) vec2 [m/s].
        spins: angular velocities omega, (N+B,) [rad/s].
        history: contact history slots (partner, e_n [N], e_s [N]), flat (N S,)
            (layout: :meth:`Model.rows`).
        contact_count: contacts in use per particle, (N,) int32.
        impulse: normal impulse of each contact so far, flat (N S,) [N s]; (1,)
            unless collision events are recorded.
        buffers: the same arrays as the kernel's ``Buffers`` struct.
    """

    positions: wp.array
    velocities: wp.array
    spins: wp.array
    history: wp.array
    contact_count: wp.array
    impulse: wp.array
    buffers: object = None


class Model:
    """Constants of a scene on one device, and the factory of its states.

    Args:
        scene: the validated scene.
        device: overrides ``scene.numerics.device``.

    Attributes:
        constants: the kernel's ``Constants`` struct (contact law, weights,
            dt, thresholds, fluid-grid constants, counts).
    """

    def __init__(self, scene: Scene, device: str | None = None):
        init_warp()
        self.scene = scene
        name = device or scene.numerics.device
        if name.startswith("cuda") and wp.get_cuda_device_count() == 0:
            raise ValueError(f"numerics.device = {name!r}: no CUDA device is available here (Warp sees only the CPU); use 'cpu'")
        self.device = wp.get_device(name)
        self.scalar = wp.float64 if scene.numerics.precision == "float64" else wp.float32
        self.np_scalar = np.float64 if self.scalar == wp.float64 else np.float32
        self.vec2 = wp.vec2d if self.scalar == wp.float64 else wp.vec2f
        self.vec3 = wp.vec3d if self.scalar == wp.float64 else wp.vec3f
        self.types = substep_types(self.scalar)
        self.slot_type = self.types["Slot"]

        p, dom = scene.particles, scene.domain
        scales = scene.contact_scales
        self.scales = scales
        #: the contact law with k and eta stated (contact.restitution / friction_coefficient resolved)
        self.contact = c = scene.contact.resolved(scales.mass, scales.inertia, p.diameter)
        self.mobile_positions0 = scene.particle_positions()
        self.bed_positions = scene.bed_positions()
        self.mobile_count = len(self.mobile_positions0)
        self.bed_count = len(self.bed_positions)
        self.total_count = self.mobile_count + self.bed_count
        self.length = dom.length
        self.radius = 0.5 * p.diameter
        self.bed_top = scene.bed_top
        self.dt = scene.numerics.time_step
        self.mass = scales.mass
        self.tan_friction = math.tan(math.radians(c.friction_angle))
        self.cutoff = p.diameter * (1.0 + scene.numerics.skin)
        self.skin = p.diameter * scene.numerics.skin
        self.max_overlap = MAX_OVERLAP_FRACTION * p.diameter
        self.weight, self.dry_weight = driving_weights(
            dom.gravity_model, p.density, scene.fluid_density, p.volume, scales.mass, dom.gravity, dom.slope
        )
        self.slot_capacity = scene.numerics.contact_slots
        # slot-major (k N + i) coalesces on CUDA; particle-major (i S + k) keeps a
        # particle's slots in one cache line on CPU
        self.slot_major = self.device.is_cuda
        self.particles_per_thread = particles_per_thread(self.device)
        fl = scene.fluid
        if fl is not None:
            self.surface = self.bed_top + fl.depth
            self.layer_height = fl.depth / fl.layer_count
            self.layer_count = fl.layer_count
        else:
            self.surface = math.inf
            self.layer_height = 1.0
            self.layer_count = 1
        self.constants = self._constants()

    def _constants(self):
        """The kernel's ``Constants`` struct (model.md eqs (1)-(7), (10))."""
        scene, s = self.scene, self.scalar
        c, fl = self.contact, scene.fluid
        k = self.types["Constants"]()
        soft, stale = 0.25 * self.skin, 0.5 * self.skin  # beyond soft the kernel predicts from the speed
        values = {
            "length": self.length, "radius": self.radius,
            "normal_stiffness": c.normal_stiffness, "tangential_stiffness": c.tangential_stiffness,
            "normal_damping": c.normal_damping, "tangential_damping": c.tangential_damping,
            "cohesion": c.cohesion, "tan_friction": self.tan_friction,
            "inverse_mass": 1.0 / self.scales.mass, "inverse_inertia": 1.0 / self.scales.inertia,
            "dt": self.dt, "soft_displacement_sq": soft * soft, "stale_displacement_sq": stale * stale,
            # bed_top is also the flat wall's y (bed.placement = "flat": the kernel's wall contact)
            "max_overlap": self.max_overlap, "bed_top": self.bed_top, "layer_height": self.layer_height,
            "surface": min(self.surface, 1e300),
            "drag_prefactor": drag_prefactor(fl.density, scene.particles.diameter) if fl else 0.0,
            "drag_coefficient": fl.drag_coefficient if fl else 0.0,
            "viscosity": fl.kinematic_viscosity if fl else 1.0,
            "hindrance_exponent": fl.hindrance_exponent if fl else 0.0,
            "side_wall_friction": scene.contact.side_wall_friction,
        }
        for name, value in values.items():
            setattr(k, name, s(value))
        k.weight = self.vec2(*self.weight)
        k.dry_weight = self.vec2(*self.dry_weight)
        k.particles_per_thread = self.particles_per_thread
        k.mobile_count = self.mobile_count
        k.slots = self.slot_capacity
        return k

    @property
    def inverse_mass(self) -> float:
        return 1.0 / self.scales.mass

    def rows(self, flat: np.ndarray, width: int) -> np.ndarray:
        """A flat slot array (history or candidates) as (N, width) rows, one per particle."""
        if self.slot_major:
            return flat.reshape(width, self.mobile_count).T
        return flat.reshape(self.mobile_count, width)

    def flat(self, rows: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`rows`."""
        return np.ascontiguousarray(rows.T if self.slot_major else rows).reshape(-1)

    def state(self) -> State:
        """A new state holding the scene's initial conditions."""
        scene = self.scene
        n, total = self.mobile_count, self.total_count
        pos = np.zeros((total, 2))
        vel = np.zeros((total, 2))
        spin = np.zeros(total)
        if n:
            pos[:n] = self.mobile_positions0
            vel[:n] = scene.particle_velocities()
            spin[:n] = scene.particle_angular_velocities()
        pos[n:] = self.bed_positions
        s = self.slot_capacity
        with wp.ScopedDevice(self.device):
            state = State(
                positions=wp.array(pos.astype(self.np_scalar), dtype=self.vec2),
                velocities=wp.array(vel.astype(self.np_scalar), dtype=self.vec2),
                spins=wp.array(spin.astype(self.np_scalar), dtype=self.scalar),
                history=wp.zeros(n * s, dtype=self.slot_type),
                contact_count=wp.zeros(n, dtype=wp.int32),
                impulse=wp.zeros(n * s if scene.output.collisions else 1, dtype=self.scalar),
            )
        return self.bind(state)

    def bind(self, state: State) -> State:
        """(Re)build ``state.buffers``, the kernel struct over the state's arrays."""
        b = self.types["Buffers"]()
        for name in ("positions", "velocities", "spins", "history", "contact_count", "impulse"):
            setattr(b, name, getattr(state, name))
        state.buffers = b
        return state

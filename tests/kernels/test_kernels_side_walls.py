"""The grains' friction on the side walls (``contact.side_wall_friction_coefficient`` mu_w and
``contact.side_wall_load_fraction`` beta; kernels/substep.py, ``side_wall_friction``).

A grain resting on the flat wall of ``bed.placement = "flat"`` on a slope theta, with a frictionless
grain-wall contact (friction angle 0, slip dashpot dropped: no tangential force, no spin), carries the
normal load m g cos(theta) on its one contact, so the side walls take mu_w beta m g cos(theta):

- it slides at a = g (sin(theta) - mu_w beta cos(theta)) when mu_w beta < tan(theta): symplectic Euler
  integrates a constant acceleration exactly in the velocity, so v(t) = a t to rounding (the normal
  force is constant: the grain starts at its equilibrium overlap);
- it stays at rest when mu_w beta >= tan(theta), exactly (the friction is implicit: it stops the
  velocity the other forces give and never reverses it, so static friction holds);
- on a level wall, launched at v0, it stops after v0^2 / (2 mu_w beta g) (to one step's travel) and stays.
"""

import math

import numpy as np
import pytest

from warpflow.kernels.layout import FORCE_BED
from warpflow.scene import BedSpec, ContactSpec, DomainSpec, NumericsSpec, OutputSpec, ParticleSpec, Scene
from warpflow.simulation import Simulation

D = 2.18e-3
G = 9.81
DT = 1e-6


def grain_on_flat_wall(slope, mu_w, beta, v0=0.0, forces=False, device="cpu"):
    contact = ContactSpec(friction_angle=0.0, slip_dashpot="drop", side_wall_friction_coefficient=mu_w, side_wall_load_fraction=beta)
    mass = 2650.0 * math.pi / 6 * D**3
    overlap = mass * G * math.cos(math.radians(slope)) / contact.normal_stiffness
    return Scene(
        domain=DomainSpec(length=0.05, slope=slope, gravity=G),
        contact=contact,
        particles=ParticleSpec(placement="given", positions=((0.01, D - overlap),), velocities=((v0, 0.0),), overlap_tolerance=1e-5),
        bed=BedSpec(placement="flat"),
        numerics=NumericsSpec(time_step=DT, device=device),
        output=OutputSpec(forces=forces),
    )


def test_a_grain_slides_at_the_coulomb_acceleration(device):
    slope, mu_w, beta = 25.0, 0.4, 0.5
    sim = Simulation(grain_on_flat_wall(slope, mu_w, beta, device=device))
    steps = 20000
    sim.run(steps=steps)
    theta = math.radians(slope)
    a = G * (math.sin(theta) - mu_w * beta * math.cos(theta))
    v = sim.velocities()[0]
    # rounding of 2e4 increments of a dt, and the normal force's rounding-level wobble: 1e-9 relative
    assert v[0] == pytest.approx(a * steps * DT, rel=1e-9)
    assert abs(v[1]) < 1e-9 * abs(v[0]) and sim.spins()[0] == 0.0


def test_without_the_side_walls_it_slides_at_g_sin_theta(device):
    sim = Simulation(grain_on_flat_wall(25.0, 0.0, 0.0, device=device))
    sim.run(steps=20000)
    assert sim.velocities()[0, 0] == pytest.approx(G * math.sin(math.radians(25.0)) * 20000 * DT, rel=1e-9)


def test_static_friction_holds_a_grain_exactly(device):
    slope = 25.0
    scene = grain_on_flat_wall(slope, 0.5, 1.0, device=device)  # mu_w beta = 0.5 > tan 25 deg = 0.466
    x0 = scene.particle_positions()[0].copy()
    sim = Simulation(scene)
    sim.run(steps=5000)
    assert sim.velocities()[0, 0] == 0.0 and sim.positions()[0, 0] == x0[0]


def test_a_launched_grain_stops_after_the_coulomb_distance(device):
    v0, mu_w, beta = 0.05, 0.4, 0.5
    sim = Simulation(grain_on_flat_wall(0.0, mu_w, beta, v0=v0, device=device))
    stop_time = v0 / (mu_w * beta * G)
    sim.run(steps=int(1.5 * stop_time / DT))
    travelled = sim.positions()[0, 0] - 0.01
    assert travelled == pytest.approx(v0**2 / (2 * mu_w * beta * G), abs=2 * v0 * DT)
    assert sim.velocities()[0, 0] == 0.0


def test_the_bed_row_carries_the_wall_friction(device):
    """The recorded forces of a step add up to the step's change of momentum: the friction is in the bed row."""
    slope = 25.0
    sim = Simulation(grain_on_flat_wall(slope, 0.4, 0.5, forces=True, device=device))
    sim.run(steps=100)
    v_before = sim.velocities()[0].copy()
    sim.run(steps=1)
    forces = sim.forces()[0]  # (rows, 2): particles, bed, drag, gravity
    change = (sim.velocities()[0] - v_before) * sim.model.mass / DT
    assert np.allclose(forces.sum(axis=0), change, rtol=1e-9, atol=1e-12 * sim.model.mass * G)
    theta = math.radians(slope)
    # the bed row's x: the side walls' -mu_w beta m g cos(theta) (the flat wall is frictionless)
    assert forces[FORCE_BED, 0] == pytest.approx(-0.4 * 0.5 * sim.model.mass * G * math.cos(theta), rel=1e-9)

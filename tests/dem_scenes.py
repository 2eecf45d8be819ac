"""Shared scenes of the DEM tests: a few given particles (and bed spheres), two grains in a stream, the contact-duration measure.

Imported by tests/kernels/test_kernels_contact.py, tests/kernels/test_kernels_substep.py,
tests/kernels/test_kernels_drag.py, tests/test_records.py and tests/test_coupling.py (tests/ is on
sys.path through tests/conftest.py).
"""

import numpy as np

from warpflow.scene import BedSpec, ContactSpec, DomainSpec, FluidSpec, NumericsSpec, OutputSpec, ParticleSpec, Scene

D = 2.18e-3


def given_scene(positions, velocities, bed=None, contact=None, slope=0.0, gravity=0.0, length=0.05, fluid=None, dt=1e-6, forces=False, device="cpu", spins=()):
    """Given particles (and given bed spheres, or none), one substep per chunk."""
    return Scene(
        domain=DomainSpec(length=length, slope=slope, gravity=gravity),
        contact=contact or ContactSpec(),
        particles=ParticleSpec(placement="given", positions=positions, velocities=velocities, angular_velocities=spins),
        bed=BedSpec(placement="given", positions=bed) if bed else BedSpec(placement="none"),
        fluid=fluid,
        numerics=NumericsSpec(chunk_steps=1, time_step=dt, device=device),
        output=OutputSpec(forces=forces),
    )


def wet_scene(u0, drag_law="none", device="cpu"):
    """Two grains in a flowing fluid over a flat wall, the first moving downstream at u0."""
    return Scene(
        domain=DomainSpec(length=0.05, slope=15.0),
        particles=ParticleSpec(placement="given", positions=((0.01, 0.006), (0.03, 0.004)), velocities=((u0, 0.0), (0.0, 0.0))),
        bed=BedSpec(placement="flat"),
        fluid=FluidSpec(depth=0.012, layer_count=16, drag_law=drag_law, update_interval=50),
        numerics=NumericsSpec(chunk_steps=10, device=device),
    )


def contact_duration(gap, dt):
    """Time with gap < 0, the two crossings linearly interpolated [s]."""
    inside = np.flatnonzero(gap < 0)
    first, last = inside[0], inside[-1]
    t_in = (first - 1) + gap[first - 1] / (gap[first - 1] - gap[first])
    t_out = last + gap[last] / (gap[last] - gap[last + 1])
    return (t_out - t_in) * dt


def drag_scene(positions, velocities, fluid, device="cpu"):
    """Given grains in a fluid on a 12 degree slope of L = 0.1 m over one bed sphere, force records on: the scene
    of the kernel-against-numpy drag tests."""
    return Scene(
        domain=DomainSpec(length=0.1, slope=12.0),
        particles=ParticleSpec(placement="given", positions=tuple(map(tuple, positions)),
                               velocities=tuple(map(tuple, velocities))),
        bed=BedSpec(placement="given", positions=((0.05 + 0.75 * D, -0.5 * D - 2.5e-3),)),
        fluid=fluid,
        numerics=NumericsSpec(device=device),
        output=OutputSpec(forces=True),
    )

"""Contact parameters stated as restitution and friction (ContactSpec.restitution, friction_coefficient).

The derived dashpots give the stated restitution of a head-on particle-particle
impact analytically (ContactScales) and in the DEM (a two-grain impact run
through the kernels); friction_coefficient is tan(phi); the stiffness form is
untouched (``resolved`` returns the very same spec).
"""

import math

import numpy as np
import pytest

from warpflow.scene import BedSpec, ContactSpec, DomainSpec, NumericsSpec, OutputSpec, ParticleSpec, Scene, SceneError
from warpflow.scene.contact_scales import ContactScales


def _scene(contact, dt=1e-6):
    """Two grains of d = 2 mm 0.2 mm apart closing at 0.2 m/s, no gravity, no bed, no fluid."""
    return Scene(
        particles=ParticleSpec(diameter=2e-3, density=2500.0, placement="given", positions=((0.01, 0.05), (0.0122, 0.05)),
                               velocities=((0.1, 0.0), (-0.1, 0.0))),
        contact=contact,
        domain=DomainSpec(length=0.05, slope=0.0, gravity=0.0),
        bed=BedSpec(placement="none"),
        numerics=NumericsSpec(time_step=dt),
        output=OutputSpec(interval=1e-3),
    )


@pytest.mark.parametrize("restitution", [0.2, 0.5, 0.9, 1.0])
def test_derived_dashpot_gives_the_stated_restitution(restitution):
    particles = ParticleSpec(diameter=6e-3, density=2500.0, added_mass_coefficient=0.5)
    contact = ContactSpec(normal_stiffness=1.9e4, tangential_stiffness=5.4e3, restitution=restitution)
    scales = ContactScales.of(particles, contact, 1000.0)
    assert scales.restitution_pp == pytest.approx(restitution, rel=1e-12, abs=1e-15)
    law = contact.resolved(scales.mass, scales.inertia, particles.diameter)
    zeta = -math.log(restitution) / math.hypot(math.pi, math.log(restitution))
    assert law.normal_damping == pytest.approx(2 * zeta * math.sqrt(1.9e4 * scales.mass / 2), rel=1e-14)
    # the same damping ratio on the tangential mode (effective mass with rotation)
    tangential_mass = 1.0 / (2.0 * (1.0 / scales.mass + 9e-6 / scales.inertia))
    assert law.tangential_damping == pytest.approx(2 * zeta * math.sqrt(5.4e3 * tangential_mass), rel=1e-14)
    # particle-bed (m_eff = m): damping ratio zeta / sqrt(2)
    zeta_pb = zeta / math.sqrt(2.0)
    assert scales.restitution_pb == pytest.approx(math.exp(-math.pi * zeta_pb / math.sqrt(1 - zeta_pb**2)), rel=1e-12)
    assert law.restitution == 0.0 and law.friction_coefficient == 0.0


def test_friction_coefficient_is_tan_phi():
    contact = ContactSpec(friction_coefficient=0.4)
    law = contact.resolved(1.0, 1.0, 1.0)
    assert law.friction_angle == pytest.approx(math.degrees(math.atan(0.4)), rel=1e-15)
    assert math.tan(math.radians(law.friction_angle)) == pytest.approx(0.4, rel=1e-14)
    assert law.normal_damping == contact.normal_damping  # the dashpots as given


def test_stiffness_form_is_untouched():
    contact = ContactSpec()
    assert contact.resolved(1.0, 1.0, 1.0) is contact


def test_dem_impact_rebounds_with_the_stated_restitution(device):
    """Two grains meet head on (no gravity, no fluid): the DEM's velocity ratio after/before is e to the time-step
    error (dt = t_c / 100: e within 1 %, benchmarks/RESULTS.md)."""
    from warpflow.simulation import Simulation

    contact = ContactSpec(normal_stiffness=2e3, tangential_stiffness=2e3 * 2 / 7, restitution=0.5, friction_coefficient=0.4)
    scene = _scene(contact)
    scales = scene.contact_scales
    assert scales.restitution_pp == pytest.approx(0.5, rel=1e-12)
    dt = float(f"{scales.duration_pp / 100:.3g}")
    scene = scene.replace(numerics={"time_step": dt})
    sim = Simulation(scene, device=device)
    sim.run(duration=0.01)
    velocities = sim.velocities()
    assert velocities[0, 0] < 0.0 < velocities[1, 0]  # they separated
    ratio = (velocities[1, 0] - velocities[0, 0]) / 0.2
    assert ratio == pytest.approx(0.5, rel=0.01)
    assert sim.model.tan_friction == pytest.approx(0.4, rel=1e-14)


@pytest.mark.parametrize("fields, fragment", [
    (dict(restitution=1.5), "contact.restitution = 1.5: must lie in [0.0, 1.0]"),
    (dict(restitution=-0.1), "contact.restitution = -0.1"),
    (dict(restitution=0.5, normal_damping=0.3), "contact.normal_damping = 0.3: is derived from contact.restitution = 0.5"),
    (dict(restitution=0.5, tangential_damping=0.3), "contact.tangential_damping = 0.3: is derived from contact.restitution"),
    (dict(friction_coefficient=-1.0), "contact.friction_coefficient = -1.0"),
    (dict(friction_coefficient=0.4, friction_angle=30.0),
     "contact.friction_angle = 30.0: is derived from contact.friction_coefficient = 0.4"),
])
def test_conflicting_or_bad_forms_are_refused(fields, fragment):
    with pytest.raises(SceneError) as error:
        ContactSpec(**fields)
    assert fragment in str(error.value)


def test_restitution_form_round_trips_through_toml():
    scene = _scene(ContactSpec(normal_stiffness=2e3, tangential_stiffness=500.0, restitution=0.5, friction_coefficient=0.4))
    again = Scene.from_toml(scene.to_toml())
    assert again.contact == scene.contact
    assert again.contact_scales == scene.contact_scales
    np.testing.assert_array_equal(again.particle_positions(), scene.particle_positions())


def test_the_tangential_dashpot_can_be_left_out_of_the_restitution_form():
    """contact.tangential_dashpot = "none" (YADE's ViscElMat restitution form): eta_s = 0, eta_n as with it."""
    particles = ParticleSpec(diameter=6e-3, density=2500.0, added_mass_coefficient=0.5)
    both = ContactSpec(normal_stiffness=1.9e4, tangential_stiffness=9.5e3, restitution=0.5)
    normal_only = ContactSpec(normal_stiffness=1.9e4, tangential_stiffness=9.5e3, restitution=0.5, tangential_dashpot="none")
    scales = ContactScales.of(particles, both, 1000.0)
    a = both.resolved(scales.mass, scales.inertia, particles.diameter)
    b = normal_only.resolved(scales.mass, scales.inertia, particles.diameter)
    assert b.tangential_damping == 0.0 < a.tangential_damping
    assert b.normal_damping == a.normal_damping and b.tangential_dashpot == "same_ratio" and b.restitution == 0.0
    assert ContactScales.of(particles, normal_only, 1000.0).restitution_pp == pytest.approx(0.5, rel=1e-12)
    with pytest.raises(SceneError) as error:
        ContactSpec(tangential_dashpot="none")
    assert "contact.tangential_dashpot = 'none': chooses the tangential dashpot of the restitution form" in str(error.value)
    with pytest.raises(SceneError):
        ContactSpec(restitution=0.5, tangential_dashpot="half")
    scene = _scene(normal_only)
    assert Scene.from_toml(scene.to_toml()).contact == normal_only

"""Analytic numbers of the linear spring-dashpot contact of eqs (1)-(2) and (5)-(7) (model.md, "Derived").

Mass with added mass, contact durations and restitution of particle-particle
and particle-bed impacts, and the largest stable time step of the stiffest
contact mode.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from warpflow.scene.specs import ContactSpec, ParticleSpec

__all__ = ["ContactScales", "resolve_contact"]


@dataclass(frozen=True)
class ContactScales:
    """Analytic numbers of the linear spring-dashpot (model.md, "Derived").

    Attributes:
        mass: particle mass with added mass m [kg].
        solid_mass: sigma V_p [kg].
        inertia: sigma V_p d^2 / 10 [kg m^2].
        omega_pp, omega_pb: undamped normal angular frequency for particle-particle
            (m_eff = m/2) and particle-bed (m_eff = m) contacts [rad/s].
        duration_pp, duration_pb: contact duration pi / omega_damped [s].
        restitution_pp, restitution_pb: normal restitution exp(-beta t_c) [-].
        stability_limit: largest dt for which symplectic Euler stays bounded on
            the stiffest contact mode (normal or tangential-rotational) [s].
        stiffest_mode: the mode that sets stability_limit.
    """

    mass: float
    solid_mass: float
    inertia: float
    omega_pp: float
    omega_pb: float
    duration_pp: float
    duration_pb: float
    restitution_pp: float
    restitution_pb: float
    stability_limit: float
    stiffest_mode: str

    @staticmethod
    def _damped(stiffness: float, damping: float, effective_mass: float) -> tuple[float, float, float, float]:
        """(omega0, t_c, e, zeta) of one mode; written so that extreme inputs give inf or 0, never an exception."""
        omega0 = math.sqrt(_ratio(stiffness, effective_mass))
        beta = _ratio(damping, 2.0 * effective_mass)
        zeta = _ratio(beta, omega0)
        if not zeta < 1.0:  # overdamped (or undefined): no contact duration, no rebound
            return omega0, math.inf, 0.0, zeta
        try:
            omega_d = math.sqrt(omega0**2 - beta**2)
        except OverflowError:  # the same without squaring an absurd omega0
            omega_d = omega0 * math.sqrt((1.0 - zeta) * (1.0 + zeta))
        duration = _ratio(math.pi, omega_d)
        decay = beta * duration if beta > 0.0 else 0.0
        return omega0, duration, math.exp(-decay), zeta

    @classmethod
    def of(cls, particles: ParticleSpec, contact: ContactSpec, fluid_density: float) -> "ContactScales":
        """The numbers of one scene's particles and contact law; ``fluid_density`` 0 for a dry scene.

        Extreme inputs give inf, 0 or nan numbers, never an exception; the
        scene refuses a mass or inertia that is not a finite number > 0.
        """
        volume = particles.volume
        d = particles.diameter
        solid_mass = particles.density * volume
        mass = (particles.density + particles.added_mass_coefficient * fluid_density) * volume
        inertia = solid_mass * _square(d) / 10.0
        contact = contact.resolved(mass, inertia, d)  # the restitution/friction form as k and eta (itself otherwise)
        w_pp, t_pp, e_pp, z_pp = cls._damped(contact.normal_stiffness, contact.normal_damping, mass / 2.0)
        w_pb, t_pb, e_pb, z_pb = cls._damped(contact.normal_stiffness, contact.normal_damping, mass)
        # tangential mode: the contact point's inverse mass includes rotation, r^2/I = 2.5/(sigma V)
        inv_t = 2.0 * (_ratio(1.0, mass) + _ratio(_square(d / 2.0), inertia))
        w_t, _, _, z_t = cls._damped(contact.tangential_stiffness, contact.tangential_damping, _ratio(1.0, inv_t))

        def limit(omega, zeta):  # symplectic Euler on a damped oscillator: dt < 2/w (sqrt(1+z^2) - z)
            try:
                return _ratio(2.0, omega) * (math.sqrt(1.0 + zeta**2) - zeta)
            except OverflowError:  # an absurd zeta: the same as 2 / (w (hypot(1, z) + z))
                return _ratio(2.0, omega * (math.hypot(1.0, zeta) + zeta))

        modes = {"normal particle-particle": limit(w_pp, z_pp), "tangential": limit(w_t, z_t)}
        mode = min(modes, key=modes.get)
        return cls(mass, solid_mass, inertia, w_pp, w_pb, t_pp, t_pb, e_pp, e_pb, modes[mode], mode)

    @property
    def overdamped(self) -> bool:
        """The particle-particle normal contact has no rebound and no finite duration (zeta >= 1)."""
        return not math.isfinite(self.duration_pp)


def _square(x: float) -> float:
    """x**2, inf where it overflows."""
    try:
        return x**2
    except OverflowError:
        return math.inf


def _ratio(a: float, b: float) -> float:
    """a / b for a, b >= 0 that gives inf for a > 0 = b and 0 for 0 / 0 instead of raising (or nan for inf / inf)."""
    if b == 0.0:
        return math.inf if a > 0.0 else 0.0
    return a / b


def resolve_contact(contact: ContactSpec, mass: float, inertia: float, diameter: float) -> ContactSpec:
    """:meth:`ContactSpec.resolved`: the dashpots from ``restitution`` (and ``tangential_dashpot``), phi from
    ``friction_coefficient``; ``contact`` itself where neither form is used."""
    if contact.restitution == 0.0 and contact.friction_coefficient == 0.0:
        return contact
    changes: dict[str, Any] = {}
    if contact.restitution > 0.0:
        log_e = math.log(contact.restitution)
        zeta = -log_e / math.hypot(math.pi, log_e)
        tangential_mass = 1.0 / (2.0 * (1.0 / mass + (0.5 * diameter) ** 2 / inertia))
        changes["normal_damping"] = 2.0 * zeta * math.sqrt(contact.normal_stiffness * 0.5 * mass)
        changes["tangential_damping"] = (2.0 * zeta * math.sqrt(contact.tangential_stiffness * tangential_mass)
                                         if contact.tangential_dashpot == "same_ratio" else 0.0)
        changes["restitution"] = 0.0
        changes["tangential_dashpot"] = "same_ratio"  # the resolved law states eta_s itself
    if contact.friction_coefficient > 0.0:
        changes["friction_angle"] = math.degrees(math.atan(contact.friction_coefficient))
        changes["friction_coefficient"] = 0.0
    return dataclasses.replace(contact, **changes)

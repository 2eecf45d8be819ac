"""From the kernel's flags, or an error of the fluid solve, to a :class:`~warpflow.records.RunStatus` and one message.

Each message names the step, the particle and the likely cause, and what to
change in the scene.
"""

from __future__ import annotations

import math

import numpy as np

from warpflow.kernels.layout import (
    FLAG_SLOTS,
    FLAG_SLOTS_PARTICLE,
    FLAG_STALE_PARTICLE,
    FLAG_UNSTABLE,
    FLAG_UNSTABLE_PARTICLE,
    FLAG_UNSTABLE_STEP,
)
from warpflow.records import RunStatus

__all__ = ["diagnose", "from_exception", "RECOVERABLE"]


def _fluid_errors() -> tuple:
    from warpflow.fluid import FluidConvergenceError

    return (FluidConvergenceError,)


#: errors during a run that end it with a status instead of a traceback
RECOVERABLE = _fluid_errors()


def _time_step_advice(sim) -> tuple[float, str]:
    """(dt / t_c, the advice on dt) — t_c is infinite for an overdamped contact."""
    m = sim.model
    t_c = m.scales.duration_pp
    if not math.isfinite(t_c) or t_c <= 0:
        limit = m.scales.stability_limit
        return 0.0, (f"the particle-particle contact is overdamped (no contact duration); keep dt well below the "
                     f"stability limit {limit:.3g} s, e.g. dt <= {limit / 10:.3g} s")
    return m.dt / t_c, f"reduce numerics.time_step to at most t_c/20 = {t_c / 20:.3g} s"


def diagnose(sim, flags: np.ndarray, chunk: int) -> tuple[RunStatus, str]:
    """Status and message for the flags raised by the chunk of ``chunk`` substeps ending at ``sim.step``."""
    m = sim.model
    scales = m.scales
    first = sim.step - chunk
    ratio, advice = _time_step_advice(sim)
    if flags[FLAG_UNSTABLE]:
        i = int(flags[FLAG_UNSTABLE_PARTICLE])
        step = first + int(flags[FLAG_UNSTABLE_STEP]) + 1
        cause = (
            f"dt = {m.dt:.3g} s against the contact duration t_c = {scales.duration_pp:.3g} s "
            f"(dt/t_c = {ratio:.3g}; stability limit {scales.stability_limit:.3g} s for k_n = {sim.scene.contact.normal_stiffness:.4g} N/m)"
        )
        if ratio > 0.05 or ratio == 0.0:
            fix = advice
        else:
            fix = (
                "the time step resolves the contact, so the impact was too fast for the spring: "
                "raise contact.normal_stiffness or check the initial velocities and placement"
            )
        return RunStatus.UNSTABLE, (
            f"unstable at step {step} (t = {step * m.dt:.6g} s): particle {i} has a non-finite state or an overlap "
            f"beyond {m.max_overlap / sim.scene.particles.diameter:.0%} of d; likely cause: {cause}; fix: {fix}"
        )
    if flags[FLAG_SLOTS]:
        i = int(flags[FLAG_SLOTS_PARTICLE])
        return RunStatus.OVERFLOW, (
            f"contact history overflow in the chunk ending at step {sim.step}: particle {i} has more than "
            f"numerics.contact_slots = {m.slot_capacity} contacts; raise numerics.contact_slots "
            f"(a packing this dense also suggests overlaps from too soft a spring)"
        )
    i = int(flags[FLAG_STALE_PARTICLE])
    speed = float(np.hypot(*sim.state.velocities.numpy()[i].astype(np.float64)))
    moved = (
        f"particle {i} moved more than skin/2 = {0.5 * m.skin:.3g} m within the chunk ending at step {sim.step} "
        f"(speed {speed:.3g} m/s), so its neighbour list may have missed contacts"
    )
    if ratio > 0.05:
        return RunStatus.UNSTABLE, (
            f"unstable at step {sim.step} (t = {sim.step * m.dt:.6g} s): {moved}; likely cause: dt = {m.dt:.3g} s against "
            f"the contact duration t_c = {scales.duration_pp:.3g} s (dt/t_c = {ratio:.3g}; a dense packing oscillates "
            f"faster than one contact, up to sqrt(Z) times); fix: {advice}"
        )
    return RunStatus.UNSTABLE, (
        f"{moved}; fix: lower numerics.chunk_steps (now {sim.scene.numerics.chunk_steps}) or raise numerics.skin; "
        "a particle this fast at a resolved dt usually means an impact or an initial state far from equilibrium"
    )


def from_exception(sim, error: Exception) -> tuple[RunStatus, str]:
    """Status and message for an error raised by the fluid solve at ``sim.step``."""
    fluid = sim.scene.fluid
    if fluid.mixing_length == "paper":
        cause = ("the particle state is far from equilibrium or the mixing-length option needs particles on every "
                 "face (fluid.mixing_length = 'paper'); fix: check the state, or use fluid.mixing_length = 'capped'")
    else:
        cause = (f"the particle state is far from equilibrium (an impact, a burst of grains into the flow), or the "
                 f"residual cannot reach fluid.tolerance = {fluid.tolerance:g} (see the residual history); fix: check "
                 f"the state, or raise fluid.tolerance or fluid.max_iterations (now {fluid.max_iterations})")
    return RunStatus.FLUID_FAILED, (
        f"fluid solve failed at step {sim.step} (t = {sim.time:.6g} s): {error}; likely cause: {cause}"
    )

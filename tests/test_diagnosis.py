"""Stability and its diagnosis (warpflow/diagnosis.py): the stiff and extreme matrix (issue 5), the rows that may stop.

Each row asserts its expected outcome: either "finite and physical" (stated
check) or "stops at once with a message naming the cause and the fix".  The
rows that only run finite are with what they exercise (tests/kernels/test_kernels_contact.py,
tests/kernels/test_kernels_substep.py, tests/test_coupling.py, tests/test_simulation.py,
tests/test_accuracy.py).  Issue 5 asks for the rows too long for a test as a
benchmark; none is in benchmarks/ yet.
"""

import math

import numpy as np
import pytest

from warpflow.scene import BedSpec, ContactSpec, DomainSpec, NumericsSpec, OutputSpec, ParticleSpec, Scene, SceneError
from warpflow.simulation import RunStatus, Simulation, SimulationError

D = 2.18e-3


def _drop(height, contact=None, dt=1e-6, chunk=20, device="cpu"):
    scene = Scene(
        domain=DomainSpec(length=0.03, slope=0.0),
        contact=contact or ContactSpec(),
        particles=ParticleSpec(placement="given", positions=((0.015, height),)),
        bed=BedSpec(spacing=1.0),
        numerics=NumericsSpec(time_step=dt, chunk_steps=chunk, device=device),
    )
    return scene, Simulation(scene)


def test_dt_at_the_stability_limit_is_refused_and_just_under_runs_or_stops(device):
    limit = Scene().contact_scales.stability_limit
    with pytest.raises(SceneError, match="stability limit"):
        Scene(numerics=NumericsSpec(time_step=limit))
    scene, sim = _drop(1.5 * D, dt=0.95 * limit, chunk=1, device=device)
    try:
        sim.run(duration=0.02)
        assert np.all(np.isfinite(sim.positions()))  # bounded: never NaN
    except SimulationError as err:
        assert "dt = " in str(err) and "t_c" in str(err) and "fix:" in str(err)


def test_dense_pile_at_an_unstable_dt_stops_with_the_message_and_keeps_the_store(tmp_path, device):
    """Six contacts per grain raise the network frequency by ~sqrt(6): a dt just under the
    single-contact limit is unstable in a dense pile; the run stops within a bounded number
    of steps, with the message, and the store keeps every output before the stop."""
    from warpflow.store import ZarrWriter, open_store

    limit = Scene().contact_scales.stability_limit
    scene = Scene(
        domain=DomainSpec(length=0.03, slope=0.0),
        particles=ParticleSpec(concentration=0.55, depth=0.01),
        numerics=NumericsSpec(time_step=0.9 * limit, chunk_steps=10, device=device),
        output=OutputSpec(interval=10 * 0.9 * limit),
    )
    sim = Simulation(scene)
    writer = ZarrWriter(tmp_path / "unstable.zarr")
    sim.attach(writer)
    with pytest.raises(SimulationError) as err:
        sim.run(steps=200000)
    result = err.value.result
    assert result.status is RunStatus.UNSTABLE
    assert result.steps < 200000
    message = str(err.value)
    assert "unstable at step" in message and "particle" in message and "t_c" in message and "fix: reduce numerics.time_step" in message
    writer.close()
    store = open_store(tmp_path / "unstable.zarr")
    assert store.output_count >= 1
    assert np.all(np.isfinite(store.read("particles/position")))


@pytest.mark.parametrize("height, outcome", [(0.05, "bounces"), (2.0, "bounces"), (20.0, "stops")])
def test_particle_dropped_from_high_above_the_bed(height, outcome, device):
    """From 5 cm and 2 m (6 m/s) the impact is resolved (overlap < 10 % d); from 20 m (20 m/s)
    the spring is too soft: the run stops with the cause named instead of tunnelling."""
    scene, sim = _drop(height, device=device)
    fall = math.sqrt(2 * height / 9.81)
    try:
        sim.run(duration=fall + 0.004)
    except SimulationError as err:
        assert outcome == "stops", str(err)
        assert "overlap" in str(err) or "skin/2" in str(err)
        return
    assert outcome == "bounces"
    assert np.all(np.isfinite(sim.positions()))
    assert sim.positions()[0, 1] > 0.5 * D


@pytest.mark.parametrize("mixing_length", ["capped", "paper"])
def test_a_fluid_failure_names_the_step_and_the_fields_that_fix_it(mixing_length):
    """A Newton solve that cannot reach its tolerance (one step allowed, 1e-15) stops the run with
    FLUID_FAILED, the step, the solve's own message and a likely cause that fits the scene: the paper's
    mixing length (which needs particles on every face) only where the scene uses it, else the tolerance
    and iteration limit by their values."""
    from warpflow.presets import preset

    scene = preset("paper-tau1.0").replace(fluid={"max_iterations": 1, "tolerance": 1e-15,
                                                  "mixing_length": mixing_length})
    result = Simulation(scene).run(steps=1, raise_on_failure=False)
    assert result.status is RunStatus.FLUID_FAILED
    assert "fluid solve failed at step 0" in result.message and "max_iterations = 1" in result.message
    if mixing_length == "paper":
        assert "fluid.mixing_length = 'capped'" in result.message
    else:
        assert "mixing_length" not in result.message
        assert "fluid.tolerance = 1e-15" in result.message and "fluid.max_iterations (now 1)" in result.message

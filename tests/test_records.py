"""What a run records (warpflow/records.py and the kernel's record stage): collision events and the contact-stress sums."""

import numpy as np

import math

import pytest
from dem_scenes import D, given_scene

from warpflow.records import COLLISION_DTYPE, sort_events
from warpflow.simulation import Simulation


def test_collision_event_records_the_impulse_of_an_impact(device):
    """One particle-bed impact: one event, impulse m (1 + e) v within 1 %."""
    v = 0.3
    scene = given_scene(((0.02, 1.002 * D),), ((0.0, -v),), bed=((0.02, 0.0),), device=device).replace(output={"collisions": True})
    sim = Simulation(scene)
    sim.run(steps=400)
    events = sim.take_collision_events()
    assert len(events) == 1
    event = events[0]
    assert (event["i"], event["j"], event["kind"]) == (0, 1, 1)
    scales = scene.contact_scales
    assert event["impulse"] == pytest.approx(scales.mass * (1 + scales.restitution_pb) * v, rel=0.01)
    assert 90 < event["step"] < 200
    assert len(sim.take_collision_events()) == 0


def test_contact_stress_of_a_resting_stack_is_its_weight_times_the_branch(device):
    """A grain resting on a grain that rests in a bed pocket: the one particle-particle
    contact carries the top grain's weight W along l = (0, d - W/k_n) (the branch shortened
    by the static overlap), so the Love-Weber sums of both grains add up to
    yy = -W (d - W/k_n) (compression negative), xy = 0, to 1e-6."""
    bed = ((0.02, 0.0), (0.02 + D, 0.0))
    y = math.sqrt(D**2 - (D / 2) ** 2)
    scene = given_scene(((0.02 + D / 2, y + 1e-7), (0.02 + D / 2, y + D + 2e-7)), ((0.0, 0.0), (0.0, 0.0)), bed=bed, gravity=9.81, forces=True, device=device)
    sim = Simulation(scene)
    sim.run(steps=20000)
    sim.take_contact_stress_sums()
    sim.run(steps=1000)
    stress = sim.take_contact_stress_sums().sum(axis=0) / 1000
    weight = scene.contact_scales.solid_mass * 9.81
    branch = D - weight / scene.contact.normal_stiffness
    assert stress[2] == pytest.approx(-weight * branch, rel=1e-6, abs=0)
    assert abs(stress[1]) < 1e-9 * weight * D and abs(stress[0]) < 1e-9 * weight * D


def _collisional_scene(device):
    from warpflow.presets import preset

    return preset("dry-chute").replace(domain={"length": 0.03}, output={"collisions": True}, numerics={"device": device})


def test_event_buffer_overflow_is_grown_and_replayed(device):
    """A chunk that overflows a (deliberately tiny) event buffer is replayed from its first state with a larger
    buffer: events and state bit-identical to a run that never overflowed."""
    from warpflow.simulation import Simulation

    reference = Simulation(_collisional_scene(device))
    reference.run(steps=6000)  # the layer lands: a few hundred events per 3000 substeps from here
    small = Simulation(_collisional_scene(device))
    small.run(steps=6000)
    small.take_collision_events()
    reference.take_collision_events()
    reference.run(steps=3000)
    small.records._allocate_events(2)
    small.stepper.invalidate()
    small._events_pending = 2  # the next chunk counts as at risk: it runs from a copy of its first state
    result = small.run(steps=3000)
    assert result.success and result.event_regrowths >= 1
    assert np.array_equal(reference.take_collision_events(), small.take_collision_events())
    np.testing.assert_array_equal(reference.positions(), small.positions())


def test_event_overflow_without_a_copy_stops_with_a_status(device):
    """More events than the buffer holds after a chunk that ran without a copy to replay from: the run loop
    gets RunStatus.OVERFLOW and a message naming the step and the capacity (no exception)."""
    from warpflow.records import RunStatus
    from warpflow.simulation import Simulation

    sim = Simulation(_collisional_scene(device))
    sim.run(steps=100)
    sim._events_pending = sim.records.event_capacity + 1  # as the kernel's counter reads after such a burst
    status, message = sim._take_events()
    assert status is RunStatus.OVERFLOW
    assert f"capacity {sim.records.event_capacity}" in message and "step 100" in message


def test_staged_chunk_reads_are_the_two_reads(device):
    """read_chunk's staged path (on CUDA with collision events: the flags and the event count in one pinned
    buffer, one wait) gives what the two separate reads give: a run with it forced on (also on the CPU, where
    it is off by default) is bit-identical to one with it off, events, overflow regrowths and state."""
    runs = []
    for staged in (False, True):
        sim = Simulation(_collisional_scene(device))
        sim.records.staged_reads = staged
        sim.run(steps=6000)
        sim.records._allocate_events(2)  # tiny buffer: the pending count must come back right for the replay
        sim.stepper.invalidate()
        sim._events_pending = 2
        result = sim.run(steps=3000)
        runs.append((result, sim.take_collision_events(), sim.positions(), sim.records.flags.numpy()))
    (a, events_a, pos_a, flags_a), (b, events_b, pos_b, flags_b) = runs
    assert a.success and b.success and a.event_regrowths == b.event_regrowths >= 1
    assert len(events_a) > 0 and np.array_equal(events_a, events_b)
    np.testing.assert_array_equal(pos_a, pos_b)
    np.testing.assert_array_equal(flags_a, flags_b)


def test_sort_events_is_the_structured_sort_ties_included():
    """sort_events (one lexsort) against numpy's structured sort by (step, i, j), which breaks ties by the other
    fields in the dtype's order: 2000 events with many ties on (step, i, j)."""
    rng = np.random.default_rng(8)
    events = np.zeros(2000, dtype=COLLISION_DTYPE)
    events["step"], events["i"], events["j"] = rng.integers(0, 3, 2000), rng.integers(0, 5, 2000), rng.integers(0, 5, 2000)
    events["kind"], events["height"], events["impulse"] = rng.integers(0, 3, 2000), rng.random(2000), rng.random(2000)
    events["time"] = events["step"] * 1e-6
    reference = events.copy()
    reference.sort(order=["step", "i", "j"])
    assert sort_events(events).tobytes() == reference.tobytes()


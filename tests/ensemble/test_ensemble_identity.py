"""An ensemble's scenes are bit-identical to their single runs: state, records, fluid, stores."""

import numpy as np
import pytest

from ensemble_scenes import three_scenes
from warpflow.ensemble import Ensemble
from warpflow.simulation import Simulation
from warpflow.store import ZarrWriter

STEPS = 10000  # 32.7 simulated ms: 33 fluid updates and outputs, ~20 rebuilds, hundreds of collision events per scene


def _digests(path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from store_identity import array_digests

    return {k: v for k, v in array_digests(path).items() if not k.startswith("checkpoint")}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{device: (ensemble, [single runs], store folder)}, computed once per device."""
    return {}


def _run(runs, device, tmp_path_factory):
    if device not in runs:
        folder = tmp_path_factory.mktemp(f"ensemble-{device.replace(':', '')}")
        scenes = three_scenes(device)
        ens = Ensemble(scenes)
        ens.attach_all([ZarrWriter(folder / f"ensemble-{k}.zarr") for k in range(len(scenes))])
        results = ens.run(steps=STEPS)
        ens.close()
        singles = []
        for k, scene in enumerate(scenes):
            sim = Simulation(scene)
            writer = ZarrWriter(folder / f"single-{k}.zarr")
            sim.attach(writer)
            sim.run(steps=STEPS)
            writer.close()
            singles.append(sim)
        runs[device] = (ens, results, singles, folder)
    return runs[device]


def test_the_scenes_differ_where_they_may():
    a, b, c = three_scenes()
    assert len({s.domain.slope for s in (a, b, c)}) == 3
    assert len({s.fluid.depth for s in (a, b, c)}) == 3 and len({s.fluid.layer_count for s in (a, b, c)}) == 3
    assert len({s.domain.length for s in (a, b, c)}) == 3
    assert len({s.fluid.drag_coefficient for s in (a, b, c)}) == 3 and len({s.numerics.seed for s in (a, b, c)}) == 3
    assert len({s.generated_particle_count() for s in (a, b, c)}) == 3


def test_each_scene_is_its_single_run(runs, device, tmp_path_factory):
    ens, results, singles, _ = _run(runs, device, tmp_path_factory)
    assert all(r.success for r in results), [r.message for r in results]
    for run, sim, result in zip(ens.runs, singles, results):
        assert run.step == sim.step == STEPS
        np.testing.assert_array_equal(run.positions(), sim.positions())
        np.testing.assert_array_equal(run.velocities(), sim.velocities())
        np.testing.assert_array_equal(run.spins(), sim.spins())
        assert run.contacts() == sim.contacts()
        np.testing.assert_array_equal(run.forces(), sim.forces())
        np.testing.assert_array_equal(run.take_force_sums(), sim.take_force_sums())
        np.testing.assert_array_equal(run.take_contact_stress_sums(), sim.take_contact_stress_sums())
        mine, theirs = run.take_collision_events(), sim.take_collision_events()  # since the last output
        assert mine.tobytes() == theirs.tobytes()
        np.testing.assert_array_equal(run.fluid.velocity, sim.fluid.velocity)
        for name in ("U", "C", "nu_g", "u_p", "v_p", "tau_f", "tau_p"):
            np.testing.assert_array_equal(getattr(run.fluid.last, name), getattr(sim.fluid.last, name))
        assert run.fluid.last.residual_history == sim.fluid.last.residual_history
        assert result.rebuilds == sim.counters["rebuilds"]
        assert result.fluid_solves == sim.counters["fluid_solves"]
        snap, ref = run.snapshot(), sim.snapshot()
        for key in ("positions", "velocities", "spins", "contact_count"):
            np.testing.assert_array_equal(snap[key], ref[key])
        count = ref["contact_count"]
        used = np.arange(ref["history"].shape[1])[None, :] < count[:, None]
        assert np.array_equal(snap["history"][used], ref["history"][used])


def test_each_store_is_its_single_runs_store(runs, device, tmp_path_factory):
    ens, _, singles, folder = _run(runs, device, tmp_path_factory)
    for k in range(len(singles)):
        mine, theirs = _digests(folder / f"ensemble-{k}.zarr"), _digests(folder / f"single-{k}.zarr")
        assert mine.keys() == theirs.keys()
        assert [key for key in mine if mine[key] != theirs[key]] == []
    import zarr

    events = sum(zarr.open_group(str(folder / f"single-{k}.zarr"), mode="r")["collisions/i"].shape[0] for k in range(len(singles)))
    assert events > 0  # the stores' collision events compared something
    a = zarr.open_group(str(folder / "ensemble-1.zarr"), mode="r").attrs.asdict()
    b = zarr.open_group(str(folder / "single-1.zarr"), mode="r").attrs.asdict()
    assert a["scene_toml"] == b["scene_toml"] and a["mobile_count"] == b["mobile_count"]


def test_a_second_run_call_continues_like_a_single_run(device):
    scenes = three_scenes(device)[:2]
    ens = Ensemble(scenes)
    ens.run(steps=700)
    ens.run(steps=500)
    for k, scene in enumerate(scenes):
        sim = Simulation(scene)
        sim.run(steps=1200)
        np.testing.assert_array_equal(ens[k].positions(), sim.positions())
        np.testing.assert_array_equal(ens[k].fluid.velocity, sim.fluid.velocity)


def test_dry_scenes_on_a_cpu_team_are_their_single_runs(device):
    """Dry scenes (no fluid), no collision records, two CPU threads per substep (the team splits the block table)."""
    from warpflow.presets import dry_chute_scene

    base = dry_chute_scene().replace(output={"forces": True}, numerics={"device": device, "cpu_threads": 2})
    scenes = [base.replace(domain={"length": 0.03, "slope": 25.0}),
              base.replace(domain={"length": 0.04, "slope": 22.0}, numerics={"seed": 3}),
              base.replace(domain={"length": 0.02, "slope": 28.0}, particles={"depth": 0.01}, numerics={"seed": 4})]
    ens = Ensemble(scenes)
    if not ens.model.device.is_cuda:
        assert ens.stepper.team is not None and ens.stepper.team.size == 2
    ens.run(steps=3000)
    for k, scene in enumerate(scenes):
        sim = Simulation(scene)
        sim.run(steps=3000)
        np.testing.assert_array_equal(ens[k].positions(), sim.positions())
        np.testing.assert_array_equal(ens[k].spins(), sim.spins())
        np.testing.assert_array_equal(ens[k].take_force_sums(), sim.take_force_sums())
        assert ens[k].contacts() == sim.contacts()
        assert ens.neighbours.rebuilds[k] == sim.counters["rebuilds"]


@pytest.mark.parametrize("staged", [False, True], ids=["two-reads", "staged-reads"])
def test_an_event_buffer_overflow_replays_the_chunk(device, staged):
    """A chunk that overflows a tiny event buffer is replayed: every scene's events and state are its single
    run's, also with the chunk's flags and event count read in one wait (Records.read_chunk's CUDA path,
    forced here on every device)."""
    scenes = three_scenes(device)
    ens = Ensemble(scenes)
    ens.records.staged_reads = staged or ens.records.staged_reads
    ens.records._allocate_events(2)  # far too small: the first chunk with events overflows
    ens._refresh_records()
    ens._events_pending = 2  # the first chunk counts as at risk: it runs from a copy of its first state
    ens.run(steps=9000)
    assert ens.counters["event_regrowths"] >= 1
    events = 0
    for k, scene in enumerate(scenes):
        sim = Simulation(scene)
        sim.run(steps=9000)
        mine = ens[k].take_collision_events()
        assert mine.tobytes() == sim.take_collision_events().tobytes()
        events += len(mine)
        np.testing.assert_array_equal(ens[k].positions(), sim.positions())
    assert events > 0


def test_scenes_with_the_random_walk_are_their_single_runs(device):
    """The grains' fluctuations (an offset per scene into the kernel's view) leave each scene its single run."""
    walk = {"turbulent_fluctuations": "random_walk", "fluctuation_lifetime": "local"}
    scenes = [s.replace(fluid=walk) for s in three_scenes(device)[:2]]
    ens = Ensemble(scenes)
    ens.run(steps=3000)
    for k, scene in enumerate(scenes):
        sim = Simulation(scene)
        sim.run(steps=3000)
        mine = ens[k]
        assert sim.fluid.fluctuations.draws > 2
        np.testing.assert_array_equal(mine.fluid.fluctuations.values, sim.fluid.fluctuations.values)
        np.testing.assert_array_equal(mine.positions(), sim.positions())
        np.testing.assert_array_equal(mine.velocities(), sim.velocities())


def test_an_event_overflow_without_a_copy_stops_every_scene_with_a_status(device):
    """As a single run: a chunk that ran without a copy (the last one's events were below an eighth of the
    buffer) and overflowed stops the running scenes with RunStatus.OVERFLOW, naming the step and the capacity."""
    from warpflow.records import RunStatus

    ens = Ensemble(three_scenes(device))
    ens.run(steps=100)
    ens._events_pending = ens.records.event_capacity + 1  # as the kernel's counter reads after such a burst
    stopped = ens._take_events()
    assert len(stopped) == 3 and all(run.status is RunStatus.OVERFLOW for run in stopped)
    assert f"capacity {ens.records.event_capacity}" in stopped[0].message and "step 100" in stopped[0].message


def test_the_outputs_read_each_device_array_once_for_all_scenes(monkeypatch, tmp_path):
    """At an output step every scene's writers take their rows from one host copy of each array (the store
    identity above shows the rows are the same): the device reads of three scenes' outputs are those of one."""
    import warp as wp

    reads = []
    original = wp.array.numpy

    def counting(self):
        reads.append(self.shape)
        return original(self)

    def outputs_reads(scenes):
        ens = Ensemble(scenes)
        ens.attach_all([ZarrWriter(tmp_path / f"{len(scenes)}-{k}.zarr") for k in range(len(scenes))])
        ens.run(steps=scenes[0].numerics.chunk_steps)  # compile, the first outputs
        seen = []
        write = type(ens.runs[0])._write_outputs

        def watched(run):
            before = len(reads)
            write(run)
            seen.append(len(reads) - before)

        monkeypatch.setattr(type(ens.runs[0]), "_write_outputs", watched)
        monkeypatch.setattr(wp.array, "numpy", counting)
        interval = ens.runs[0].writers[0].every_steps
        ens.run(steps=interval)
        monkeypatch.undo()
        ens.close()
        return seen

    scenes = three_scenes()
    one, three = outputs_reads(scenes[:1]), outputs_reads(scenes)
    assert sum(one) > 3  # the outputs read the device
    assert sum(three) == sum(one)  # the second and third scenes read nothing more

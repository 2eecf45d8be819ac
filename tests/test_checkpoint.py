"""Checkpoints (warpflow/checkpoint.py, warpflow/store/checkpoints.py): a run continued from one ends bit-identical
to the same run uninterrupted."""

import numpy as np
import pytest
import zarr

from warpflow import checkpoint
from warpflow.presets import preset
from warpflow.simulation import Simulation
from warpflow.store import ZarrWriter, open_store
from warpflow.store.checkpoints import latest_checkpoint, read_checkpoint


def _scenes():
    coupled = preset("paper-tau1.0-fast").replace(domain={"length": 0.06})
    dry = preset("dry-chute").replace(domain={"length": 0.03}, output={"forces": True, "collisions": True})
    # the grains' random walk with short (local) lifetimes: several draws inside the test's 2600 substeps
    walk = coupled.replace(fluid={"turbulent_fluctuations": "random_walk", "fluctuation_lifetime": "local"})
    spanwise = walk.replace(fluid={"fluctuation_spanwise": True})
    return {"coupled": coupled, "dry": dry, "walk": walk, "spanwise": spanwise}


def _same_run(a, b):
    for name in ("positions", "velocities", "spins"):
        np.testing.assert_array_equal(getattr(a, name)(), getattr(b, name)())
    assert a.contacts() == b.contacts()
    if a.fluid is not None:
        np.testing.assert_array_equal(a.fluid.velocity, b.fluid.velocity)
        if a.fluid.fluctuations is not None:
            assert a.fluid.fluctuations.draws > 2 and np.any(a.fluid.fluctuations.values != 0.0)
            np.testing.assert_array_equal(a.fluid.fluctuations.values, b.fluid.fluctuations.values)
            np.testing.assert_array_equal(a.fluid.fluctuations.expires, b.fluid.fluctuations.expires)
            if a.fluid.fluctuations.spanwise_values is not None:
                assert np.any(a.fluid.fluctuations.spanwise_values != 0.0)
                np.testing.assert_array_equal(a.fluid.fluctuations.spanwise_values, b.fluid.fluctuations.spanwise_values)
                np.testing.assert_array_equal(a.fluid.device_spanwise.numpy(), b.fluid.device_spanwise.numpy())


@pytest.mark.parametrize("kind", ["coupled", "dry", "walk", "spanwise"])
def test_capture_and_apply_continue_bit_identically(kind, device):
    scene = _scenes()[kind].replace(numerics={"device": device})
    straight = Simulation(scene)
    straight.run(steps=2600)
    first = Simulation(scene)
    first.run(steps=1130)  # mid fluid interval, mid output interval, mid chunk
    arrays, attrs = checkpoint.capture(first)
    second = Simulation(scene)
    checkpoint.apply(second, arrays, attrs)
    second.run(steps=1470)
    _same_run(straight, second)
    if scene.output.forces:
        np.testing.assert_array_equal(straight.take_force_sums(), second.take_force_sums())
    if scene.output.collisions:
        assert np.array_equal(straight.take_collision_events(), second.take_collision_events())


@pytest.mark.parametrize("kind", ["coupled", "dry"])
def test_resumed_store_equals_the_uninterrupted_store(kind, tmp_path, device):
    scene = _scenes()[kind].replace(numerics={"device": device})
    a = Simulation(scene)
    a.attach(ZarrWriter(tmp_path / "a.zarr"))
    a.run(steps=2600)
    a.close()
    b = Simulation(scene)
    b.attach(ZarrWriter(tmp_path / "b.zarr", checkpoint_wall_interval=None))
    b.run(steps=1130)
    b.run(steps=200)
    b.close()
    arrays, attrs = read_checkpoint(zarr.open_group(str(tmp_path / "b.zarr"), mode="r"))
    assert attrs["step"] == 1330  # the checkpoint at the end of the last run() call
    c = Simulation.from_checkpoint(tmp_path / "b.zarr")
    c.attach(ZarrWriter(tmp_path / "b.zarr", resume=True))
    c.run(steps=1270)
    c.close()
    sa, sb = open_store(tmp_path / "a.zarr"), open_store(tmp_path / "b.zarr")
    assert sa.output_count == sb.output_count
    for name in sa.arrays:
        if name.startswith("checkpoint"):
            continue
        np.testing.assert_array_equal(sa.read(name), sb.read(name), err_msg=name)
    _same_run(a, c)


def test_an_interrupted_checkpoint_leaves_the_previous_one(tmp_path, device):
    scene = _scenes()["dry"].replace(numerics={"device": device})
    sim = Simulation(scene)
    writer = ZarrWriter(tmp_path / "run.zarr", checkpoint_wall_interval=None)
    sim.attach(writer)
    sim.run(steps=400)
    root = zarr.open_group(str(tmp_path / "run.zarr"), mode="r+")
    good = latest_checkpoint(root)
    # a kill while the other slot is being written: a partial slot, the pointer not yet moved
    other = "checkpoint/b" if good == "checkpoint/a" else "checkpoint/a"
    if other in root:
        del root[other]
    partial = root.require_group(other)
    partial.create_array("positions", shape=(3, 2), dtype="f8")
    assert latest_checkpoint(root) == good
    arrays, attrs = read_checkpoint(root)
    assert attrs["step"] == 400
    resumed = Simulation.from_checkpoint(tmp_path / "run.zarr")
    np.testing.assert_array_equal(resumed.positions(), sim.positions())


def test_resume_refuses_a_store_of_another_scene(tmp_path, device):
    scene = _scenes()["dry"].replace(numerics={"device": device})
    sim = Simulation(scene)
    sim.attach(ZarrWriter(tmp_path / "run.zarr"))
    sim.run(steps=100)
    sim.close()
    other = Simulation(scene.replace(domain={"slope": 20.0}))
    with pytest.raises(ValueError, match="another scene"):
        other.attach(ZarrWriter(tmp_path / "run.zarr", resume=True))

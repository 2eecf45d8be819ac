"""Tests of warpflow.store.reader: opening, committed lengths, reading, what is missing and why."""

from __future__ import annotations

import numpy as np
import pytest
import zarr
from store_fakes import EVERY, FakeRun, expected_force, expected_positions, make_scene, write_fake

from warpflow.store import NotRecorded, RunStore, ZarrWriter, committed_length, open_store


def test_store_opens_as_soon_as_the_writer_is_open(tmp_path):
    run = FakeRun(make_scene())
    writer = ZarrWriter(tmp_path / "run.zarr")
    run.attach(writer)
    store = open_store(writer.path)
    assert store.output_count == 0
    assert store.read("particles/position").shape == (0, 6, 2)
    assert store.time.shape == (0,) and store.collision_count == 0


def test_open_store_checks_and_passes_a_run_store_through(tmp_path):
    _, writer = write_fake(tmp_path / "run.zarr", outputs=3)
    store = open_store(writer.path)
    assert isinstance(store, RunStore)
    assert open_store(store) is store
    with pytest.raises(FileNotFoundError):
        open_store(tmp_path / "nothing.zarr")
    zarr.open_group(str(tmp_path / "other.zarr"), mode="w", zarr_format=3)
    with pytest.raises(ValueError, match="not a warpflow store"):
        open_store(tmp_path / "other.zarr")


def test_properties(tmp_path):
    run, writer = write_fake(tmp_path / "run.zarr", outputs=3)
    store = open_store(writer.path)
    assert store.dt == run.dt and store.every_steps == EVERY
    assert store.bed_top == pytest.approx(run.scene.bed_top)
    assert store.surface == pytest.approx(run.scene.bed_top + 0.01)
    assert store.mobile_count == 6 and store.records_all_particles
    dry = open_store(write_fake(tmp_path / "dry.zarr", outputs=2, fluid=False)[1].path)
    assert np.isnan(dry.depth) and np.isnan(dry.surface)


def test_read_ranges_and_one_particle(tmp_path):
    _, writer = write_fake(tmp_path / "subset.zarr", outputs=6, recorded=[4, 1])
    store = open_store(writer.path)
    position = store.read("particles/position")
    np.testing.assert_array_equal(store.read("particles/position", 2, 4), position[2:4])
    np.testing.assert_array_equal(store.read("particles/position", 3, particle=1), position[3:, 1])
    np.testing.assert_array_equal(store.read("particles/position", particle=4)[0], expected_positions(EVERY, 6)[4])
    np.testing.assert_array_equal(store.read("forces/instantaneous", particle=1)[-1], expected_force(6 * EVERY, 6)[1])
    assert store.read("particles/position", 5, 2).shape == (0, 2, 2)
    assert store.read("particles/position", 5, 2, particle=1).shape == (0, 2)
    assert store.read("particles/position", 0, 100).shape[0] == 6  # cut to the committed length
    with pytest.raises(KeyError, match="not recorded"):
        store.read("particles/position", particle=0)


def test_not_recorded_says_what_records_it(tmp_path):
    _, writer = write_fake(tmp_path / "dry.zarr", outputs=3, fluid=False, forces=False, collisions=False)
    store = open_store(writer.path)
    assert store.has("particles") and store.has("particles/spin") and not store.has("forces")
    assert store.not_recorded("particles/position", "time") is None
    missing = store.not_recorded("particles", "forces/interval_sum", "profiles")
    assert isinstance(missing, NotRecorded) and isinstance(missing, KeyError)
    assert missing.name == "forces/interval_sum" and missing.advice == "not recorded: set output.forces = true"
    assert str(missing).endswith("not recorded: set output.forces = true")
    assert "[fluid]" in store.not_recorded("profiles").advice
    assert "output.collisions = true" in store.not_recorded("collisions/height").advice
    with pytest.raises(NotRecorded, match="output.forces = true"):
        store.require("forces/interval_sum")
    with pytest.raises(NotRecorded, match="not in the store"):
        store.read("no/such/array")


def test_committed_length():
    assert committed_length([]) == 0
    assert committed_length([np.zeros(5), np.zeros((3, 2)), np.zeros(4)]) == 3


def test_a_half_written_checkpoint_slot_is_left_out_of_the_store_and_rewritten(tmp_path):
    """A run killed while it wrote its free checkpoint slot leaves a folder that is no zarr node yet (what
    tests/test_kill_resume.py's kills produced): the store opens without zarr's "not recognized" warning and
    without checkpoint arrays, the complete slot still reads, and the next checkpoint replaces the folder."""
    import warnings

    from warpflow.store.checkpoints import read_checkpoint, write_checkpoint

    _, writer = write_fake(tmp_path / "run.zarr", outputs=3)
    root = zarr.open_group(str(writer.path), mode="r+", use_consolidated=False)  # as the writer opens it
    first = write_checkpoint(root, {"positions": np.arange(6.0).reshape(3, 2)}, {"step": 30})
    assert first == "checkpoint/a"
    orphan = writer.path / "checkpoint" / "b" / "reference_positions" / "c"
    orphan.mkdir(parents=True)  # the folder of an array whose metadata was never written
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        store = open_store(writer.path)
    assert store.output_count == 3
    assert not [name for name in store.arrays if name.startswith("checkpoint")]
    arrays, attrs = read_checkpoint(root)
    assert attrs["step"] == 30 and np.array_equal(arrays["positions"], np.arange(6.0).reshape(3, 2))
    assert write_checkpoint(root, {"positions": np.ones((3, 2))}, {"step": 40}) == "checkpoint/b"
    assert not (writer.path / "checkpoint" / "b" / "reference_positions").exists()
    arrays, attrs = read_checkpoint(root)
    assert attrs["step"] == 40 and np.array_equal(arrays["positions"], np.ones((3, 2)))

"""Tests of warpflow.store.writer: round trip, chunking, optional groups, paths, interrupted runs, a real dry run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import zarr
from store_fakes import (
    DT,
    EVERY,
    FakeRun,
    expected_events,
    expected_force,
    expected_force_sum,
    expected_positions,
    expected_profile,
    expected_images,
    expected_spins,
    expected_stress_sum,
    expected_velocities,
    make_scene,
    write_fake,
)

from warpflow.records import COLLISION_DTYPE, FORCE_SOURCES
from warpflow.scene import DomainSpec, NumericsSpec, OutputSpec, ParticleSpec, Scene
from warpflow.store import ZarrWriter, open_store
from warpflow.store import writer as writer_module
from warpflow.writers import Writer

# --------------------------------------------------------------------------- round trip


def test_writer_follows_the_protocol(tmp_path):
    writer = ZarrWriter(tmp_path / "run.zarr")
    assert isinstance(writer, Writer)
    assert not (tmp_path / "run.zarr").exists()  # nothing is created before open
    assert writer.every_steps is None
    writer.flush()  # harmless before open
    with pytest.raises(RuntimeError, match="not open"):
        writer.write(FakeRun(make_scene()))
    run = FakeRun(make_scene())
    run.attach(writer)
    assert (tmp_path / "run.zarr" / "zarr.json").exists()
    assert writer.every_steps == EVERY
    with pytest.raises(RuntimeError, match="already open"):
        writer.open(run)
    assert ZarrWriter(tmp_path / "b.zarr", every_steps=250).every_steps == 250


def test_round_trip_values(tmp_path):
    outputs = 20
    run, writer = write_fake(tmp_path / "run.zarr", outputs=outputs)
    store = open_store(writer.path)
    count = run.mobile_count
    steps = EVERY * np.arange(1, outputs + 1)
    assert store.output_count == outputs
    np.testing.assert_array_equal(store.step, steps)
    np.testing.assert_allclose(store.time, steps * DT, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(store.particle_index, np.arange(count))
    np.testing.assert_array_equal(store.read("particles/position"), [expected_positions(s, count) for s in steps])
    np.testing.assert_array_equal(store.read("particles/velocity"), [expected_velocities(s, count) for s in steps])
    np.testing.assert_array_equal(store.read("particles/spin"), [expected_spins(s, count) for s in steps])
    np.testing.assert_array_equal(store.read("particles/image"), [expected_images(s, count) for s in steps])
    np.testing.assert_array_equal(store.read("forces/instantaneous"), [expected_force(s, count) for s in steps])
    sums = [expected_force_sum(s - EVERY, s, count) for s in steps]
    np.testing.assert_allclose(store.read("forces/interval_sum"), sums, rtol=1e-13)
    np.testing.assert_array_equal(store.read("forces/interval_steps"), np.full(outputs, EVERY))
    np.testing.assert_array_equal(store.read("forces/contact_stress_sum"), [expected_stress_sum(s - EVERY, s, count) for s in steps])
    profiles = [expected_profile(s, run.scene) for s in steps]
    for name in ("U", "C", "nu_g", "u_p", "v_p", "tau_f", "tau_p"):
        np.testing.assert_array_equal(store.read(f"profiles/{name}"), [getattr(p, name) for p in profiles])
    np.testing.assert_array_equal(store.read("profiles/iterations"), [p.iterations for p in profiles])
    np.testing.assert_array_equal(store.read("profiles/update_time"), [p.time for p in profiles])
    np.testing.assert_array_equal(store.read("profiles/y"), profiles[0].y)
    np.testing.assert_array_equal(store.read("profiles/y_face"), profiles[0].y_face)
    events = np.concatenate([expected_events(s) for s in steps])
    assert store.collision_count == len(events) > 0
    for name in COLLISION_DTYPE.names:
        if name == "time":
            np.testing.assert_allclose(store.read("collisions/time"), events["step"] * DT, rtol=1e-15)
        else:
            np.testing.assert_array_equal(store.read(f"collisions/{name}"), events[name])
        assert store.read(f"collisions/{name}").dtype == COLLISION_DTYPE[name]


def test_attributes_and_dimensions(tmp_path):
    run, writer = write_fake(tmp_path / "run.zarr", outputs=3)
    root = zarr.open_group(str(writer.path), mode="r")
    attrs = root.attrs
    assert attrs["format"] == "warpflow-store/1"
    assert Scene.from_toml(attrs["scene_toml"]) == run.scene
    for key in ("warpflow_version", "warp_version", "zarr_version", "device", "precision", "units", "dt"):
        assert key in attrs, key
    assert attrs["units"]["length"] == "m"
    assert attrs["dt"] == DT
    assert attrs["device"] == "cpu"
    assert list(attrs["force_sources"]) == list(FORCE_SOURCES)
    arrays = [obj for _, obj in root.members(max_depth=None) if isinstance(obj, zarr.Array)]
    assert len(arrays) > 20
    for array in arrays:
        dims = array.metadata.dimension_names
        assert len(dims) == array.ndim, array.path
        assert "_ARRAY_DIMENSIONS" not in array.attrs
        assert "units" in array.attrs or array.dtype.kind in "TO"  # label arrays (str) carry no units
    assert root["forces/interval_sum"].attrs["dt"] == DT
    assert list(root["forces/instantaneous"].metadata.dimension_names) == ["time", "particle", "source", "component"]
    assert list(root["profiles/tau_f"].metadata.dimension_names) == ["time", "face"]
    meta = json.loads((writer.path / "particles" / "position" / "zarr.json").read_text())
    assert meta["zarr_format"] == 3


# --------------------------------------------------------------------------- chunks


@pytest.mark.parametrize("chunk", [1, 7, 64])
def test_chunk_shape_along_time(tmp_path, chunk):
    _, writer = write_fake(tmp_path / "run.zarr", outputs=20, chunk_outputs=chunk)
    root = zarr.open_group(str(writer.path), mode="r")
    assert root["particles/position"].chunks == (chunk, 6, 2)
    assert root["time"].chunks == (chunk,)
    chunk_files = sorted((writer.path / "time" / "c").iterdir())
    assert len(chunk_files) == -(-20 // chunk)


def test_chunking_does_not_change_values(tmp_path):
    stores = [open_store(write_fake(tmp_path / f"c{chunk}.zarr", outputs=20, chunk_outputs=chunk)[1].path) for chunk in (1, 7, 64)]
    names = sorted(stores[0].arrays)
    for other in stores[1:]:
        assert sorted(other.arrays) == names
        assert other.output_count == stores[0].output_count == 20
        for name in names:
            np.testing.assert_array_equal(other.read(name), stores[0].read(name), err_msg=name)


def test_collision_chunks(tmp_path):
    """Events spill over several small chunks and read back in order."""
    run = FakeRun(make_scene())
    writer = ZarrWriter(tmp_path / "run.zarr", collision_chunk_events=2)
    run.attach(writer)
    run.run(20 * EVERY)
    events = np.concatenate([expected_events(s) for s in EVERY * np.arange(1, 21)])
    store = open_store(writer.path)
    assert store.collision_count == writer.collisions_written == len(events)
    np.testing.assert_array_equal(store.read("collisions/height"), events["height"])
    with pytest.raises(ValueError, match="collision_chunk_events"):
        ZarrWriter(tmp_path / "x.zarr", collision_chunk_events=0)


def test_flush_then_continue(tmp_path):
    run = FakeRun(make_scene(chunk_outputs=7))
    writer = ZarrWriter(tmp_path / "run.zarr")
    run.attach(writer)
    run.run(3 * EVERY)
    assert open_store(writer.path).output_count == 3
    run.run(10 * EVERY)
    store = open_store(writer.path)
    assert store.output_count == 13
    np.testing.assert_array_equal(store.step, EVERY * np.arange(1, 14))
    np.testing.assert_array_equal(store.read("particles/spin"), [expected_spins(s, 6) for s in store.step])
    # the buffer is one chunk: memory does not grow with the run
    assert all(s.buffer.shape[0] == 7 for s in writer._series)
    writer.close()
    with pytest.raises(RuntimeError, match="closed"):
        writer.write(run)


# --------------------------------------------------------------------------- what is recorded


def test_subset_and_none(tmp_path):
    _, writer = write_fake(tmp_path / "subset.zarr", outputs=4, recorded=[4, 1])
    store = open_store(writer.path)
    np.testing.assert_array_equal(store.particle_index, [4, 1])
    np.testing.assert_array_equal(store.read("particles/position")[-1], expected_positions(4 * EVERY, 6)[[4, 1]])
    np.testing.assert_array_equal(store.read("forces/instantaneous")[0], expected_force(EVERY, 6)[[4, 1]])
    assert store.column(1) == 1
    with pytest.warns(UserWarning, match="no forces"):
        _, writer = write_fake(tmp_path / "none.zarr", outputs=4, recorded="none")
    store = open_store(writer.path)
    assert not any(name.startswith(("particles/", "forces/")) for name in store.arrays)
    assert store.output_count == 4
    with pytest.raises(KeyError, match="output.particles"):
        store.read("particles/position")


def test_optional_groups(tmp_path):
    _, writer = write_fake(tmp_path / "dry.zarr", outputs=3, fluid=False, forces=False, collisions=False)
    store = open_store(writer.path)
    assert not any(name.startswith(("profiles/", "forces/", "collisions/")) for name in store.arrays)
    with pytest.raises(KeyError, match="output.forces = true"):
        store.read("forces/interval_sum")
    # what is recorded follows the scene only: with collisions off no collision arrays, whatever the run has
    _, writer = write_fake(tmp_path / "nocoll.zarr", outputs=2, collisions=False)
    assert not any(name.startswith("collisions/") for name in open_store(writer.path).arrays)
    _, writer = write_fake(tmp_path / "noprof.zarr", outputs=2, profiles=False)
    assert not any(name.startswith("profiles/") for name in open_store(writer.path).arrays)


def test_profiles_before_the_first_fluid_update_are_fill_values(tmp_path):
    run = FakeRun(make_scene())
    writer = ZarrWriter(tmp_path / "run.zarr")
    run.attach(writer)
    run.step = EVERY
    writer.write(run)  # no fluid profile yet
    writer.flush()
    store = open_store(writer.path)
    assert np.all(np.isnan(store.read("profiles/U"))) and np.all(np.isnan(store.read("profiles/tau_p")))
    assert store.read("profiles/iterations")[0] == -1
    assert np.isnan(store.read("profiles/update_time")[0])


def test_path_checks(tmp_path):
    FakeRun(make_scene()).attach(ZarrWriter(tmp_path / "run.zarr"))
    with pytest.raises(FileExistsError, match="overwrite"):
        FakeRun(make_scene()).attach(ZarrWriter(tmp_path / "run.zarr"))
    FakeRun(make_scene()).attach(ZarrWriter(tmp_path / "run.zarr", overwrite=True))
    with pytest.raises(ValueError, match="needs a path"):
        FakeRun(make_scene()).attach(ZarrWriter())
    with pytest.raises(ValueError, match="index 9"):
        FakeRun(make_scene(recorded=[9])).attach(ZarrWriter(tmp_path / "bad.zarr"))
    assert not (tmp_path / "bad.zarr").exists()
    with pytest.raises(ValueError, match="every_steps"):
        ZarrWriter(tmp_path / "bad2.zarr", every_steps=0)


def test_overwrite_replaces_only_a_store(tmp_path):
    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not a warpflow store"):
        FakeRun(make_scene()).attach(ZarrWriter(folder, overwrite=True))
    assert (folder / "keep.txt").read_text() == "mine"
    link = tmp_path / "link.zarr"
    FakeRun(make_scene()).attach(ZarrWriter(tmp_path / "real.zarr"))
    link.symlink_to(tmp_path / "real.zarr")
    with pytest.raises(FileExistsError, match="not a warpflow store"):
        FakeRun(make_scene()).attach(ZarrWriter(link, overwrite=True))
    assert (tmp_path / "real.zarr" / "zarr.json").exists()


def test_a_store_is_a_warpflow_store_from_its_first_write(tmp_path, monkeypatch):
    """A run killed right after the root group is created leaves a store that --overwrite may replace: the root's
    zarr.json carries the format from its first write (not added by a second write, which a kill could miss)."""
    seen = []
    real_open_group = writer_module.zarr.open_group

    def open_group(path, *args, **kwargs):
        group = real_open_group(path, *args, **kwargs)
        if kwargs.get("mode") == "w":
            seen.append(writer_module.is_store(path))  # what a kill at this instant would leave
        return group

    monkeypatch.setattr(writer_module.zarr, "open_group", open_group)
    FakeRun(make_scene()).attach(ZarrWriter(tmp_path / "run.zarr"))
    assert seen == [True]


def test_scene_output_path_is_the_default(tmp_path):
    scene = make_scene().replace(output={"path": str(tmp_path / "from_scene.zarr")})
    writer = ZarrWriter()
    FakeRun(scene).attach(writer)
    assert writer.path == tmp_path / "from_scene.zarr" and (writer.path / "zarr.json").exists()


def test_profile_grid_taken_from_the_run(tmp_path):
    """A run's fluid grid unlike the scene's default (here 5 faces, 4 layers) is the one stored."""
    scene = make_scene()
    run = FakeRun(scene)
    y_face = scene.bed_top + np.linspace(0.0, 0.01, 5)
    run.grid = (0.5 * (y_face[1:] + y_face[:-1]), y_face)
    writer = ZarrWriter(tmp_path / "run.zarr")
    run.attach(writer)
    run.fluid_profile = SimpleNamespace(y=run.grid[0], y_face=y_face, U=np.ones(4), C=np.full(4, 0.2), nu_g=np.ones(4),
                                        u_p=np.ones(4), v_p=np.zeros(4), tau_f=np.ones(5), tau_p=np.zeros(5),
                                        iterations=2, time=np.nan)
    run.step = EVERY
    writer.write(run)
    writer.flush()
    store = open_store(writer.path)
    np.testing.assert_array_equal(store.read("profiles/y_face"), y_face)
    assert store.read("profiles/C").shape == (1, 4)
    assert store.read("profiles/tau_f").shape == (1, 5)
    assert np.isnan(store.read("profiles/update_time")[0])  # the fake profile has no time (NaN)


# --------------------------------------------------------------------------- interrupted runs


def test_failure_between_arrays_keeps_a_consistent_store(tmp_path, monkeypatch):
    """A flush that stops after the data arrays but before time: the store opens at the previous length."""
    run = FakeRun(make_scene(chunk_outputs=4))
    writer = ZarrWriter(tmp_path / "run.zarr")
    run.attach(writer)
    run.run(6 * EVERY)
    real = writer_module._write_rows

    def failing(array, start, rows):
        if array.path == "time":
            raise OSError("simulated kill")
        real(array, start, rows)

    monkeypatch.setattr(writer_module, "_write_rows", failing)
    with pytest.raises(OSError):
        run.run(3 * EVERY)
    store = open_store(writer.path)
    assert store.output_count == 6
    assert store.arrays["particles/position"].shape[0] == 8  # the completed chunk was written, not committed
    assert store.read("particles/position").shape[0] == 6
    np.testing.assert_array_equal(store.step, EVERY * np.arange(1, 7))


def test_background_and_synchronous_chunks_give_the_same_store(tmp_path):
    """Full chunks stored on the worker thread (the default) or in the run's thread: the same arrays and committed
    lengths, collisions included (chunks of 3 outputs and of 2 events, so that most stores go to the worker)."""
    stores = []
    for background in (True, False):
        run = FakeRun(make_scene(chunk_outputs=3))
        writer = ZarrWriter(tmp_path / f"background-{background}.zarr", collision_chunk_events=2, background=background)
        run.attach(writer)
        run.run(10 * EVERY)
        run.run(7 * EVERY)
        writer.close()
        stores.append(open_store(writer.path))
    a, b = stores
    assert a.output_count == b.output_count == 17 and a.collision_count == b.collision_count > 0
    assert sorted(a.arrays) == sorted(b.arrays)
    for name in a.arrays:
        np.testing.assert_array_equal(a.read(name), b.read(name), err_msg=name)


@pytest.mark.parametrize("device, background", [("cpu", False), ("cuda:0", True)])
def test_chunks_go_to_the_worker_by_default_on_cuda_only(tmp_path, device, background):
    run = FakeRun(make_scene())
    run.device = device
    writer = ZarrWriter(tmp_path / "run.zarr")
    run.attach(writer)
    assert writer.background is background and (writer._queue is not None) is background
    writer.close()


def test_a_chunk_that_fails_on_the_worker_stops_the_store_where_it_was(tmp_path, monkeypatch):
    """The worker's error reaches the run; no later chunk, and no partial chunk at the run's end, is written, so
    the store opens at what was committed before the failed chunk (never with its fill values)."""
    run = FakeRun(make_scene(chunk_outputs=2, collisions=False))
    writer = ZarrWriter(tmp_path / "run.zarr", background=True)
    run.attach(writer)
    run.run(2 * EVERY)
    real = writer_module._write_rows

    def failing(array, start, rows):
        if start == 2:
            raise OSError("disk full")
        real(array, start, rows)

    monkeypatch.setattr(writer_module, "_write_rows", failing)
    with pytest.raises((OSError, RuntimeError)):
        run.run(7 * EVERY)
    with pytest.raises(RuntimeError, match="earlier chunk could not be stored"):
        writer.flush()
    store = open_store(writer.path)
    assert store.output_count == 2
    assert max(store.arrays[name].shape[0] for name in ("time", "step", "particles/position")) == 2
    np.testing.assert_array_equal(store.step, EVERY * np.arange(1, 3))


def test_shape_grows_only_after_data(tmp_path, monkeypatch):
    """If the process dies after the chunk objects but before the shape update, the old shape stands."""
    run = FakeRun(make_scene(chunk_outputs=4, collisions=False))
    writer = ZarrWriter(tmp_path / "run.zarr")
    run.attach(writer)
    run.run(4 * EVERY)

    def dead(self, *args, **kwargs):
        raise OSError("simulated kill before the shape update")

    monkeypatch.setattr(zarr.Array, "resize", dead)
    with pytest.raises(OSError):
        run.run(2 * EVERY)
    assert (writer.path / "particles" / "position" / "c" / "1" / "0" / "0").exists()  # the new chunk is on disk
    store = open_store(writer.path)
    assert store.arrays["particles/position"].shape[0] == 4
    assert store.output_count == 4


CHILD = r"""
import sys
sys.path.insert(0, sys.argv[1])
from store_fakes import EVERY, FakeRun, make_scene
from warpflow.store import ZarrWriter
run = FakeRun(make_scene(chunk_outputs=4, particles=300))
writer = ZarrWriter(sys.argv[2])
run.attach(writer)
while True:
    run.run(6 * EVERY)  # flushes at the end
    print("flushed", writer.outputs_written, flush=True)
"""


def test_killed_run_keeps_flushed_outputs(tmp_path):
    path = tmp_path / "killed.zarr"
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    proc = subprocess.Popen([sys.executable, str(script), str(Path(__file__).parent), str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    flushed = []
    deadline = time.monotonic() + 40.0
    try:
        while len(flushed) < 3 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("flushed"):
                flushed.append(int(line.split()[1]))
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    assert len(flushed) == 3, proc.stderr.read()
    store = open_store(path)
    assert store.output_count >= flushed[-1]
    steps = EVERY * np.arange(1, store.output_count + 1)
    np.testing.assert_array_equal(store.step, steps)
    np.testing.assert_array_equal(store.read("particles/position"), [expected_positions(s, 300) for s in steps])
    np.testing.assert_array_equal(store.read("forces/instantaneous")[:, :5], [expected_force(s, 300)[:5] for s in steps])
    np.testing.assert_array_equal(store.read("profiles/U"), [expected_profile(s, store.scene).U for s in steps])
    for name in store.arrays:  # every stored chunk within the committed length decodes
        store.read(name)


# --------------------------------------------------------------------------- a real dry run


@pytest.mark.parametrize("background", [False, True], ids=["run-thread", "worker"])
def test_real_dry_simulation(tmp_path, background):
    from warpflow.simulation import Simulation

    scene = Scene(
        name="tiny dry",
        particles=ParticleSpec(placement="given", positions=[[0.003, 0.004], [0.008, 0.005], [0.012, 0.0045]],
                               velocities=[[0.1, 0.0], [0.0, 0.0], [-0.05, 0.02]]),
        domain=DomainSpec(length=0.02),
        numerics=NumericsSpec(time_step=2e-6, chunk_steps=10),
        output=OutputSpec(interval=2e-5, forces=True, chunk_outputs=4),
    )
    sim = Simulation(scene)
    writer = ZarrWriter(tmp_path / "dry.zarr", background=background)
    sim.attach(writer)
    v0 = sim.velocities()
    result = sim.run(steps=300)
    assert result.success
    assert writer.path in result.outputs
    store = open_store(writer.path)
    assert store.output_count == 31  # the initial state (t = 0) and 30 outputs
    np.testing.assert_array_equal(store.step, 10 * np.arange(0, 31))
    np.testing.assert_array_equal(store.read("particles/velocity")[0], v0)
    assert store.read("forces/interval_steps")[0] == 0
    np.testing.assert_allclose(store.read("particles/position")[-1], sim.positions(), rtol=0, atol=0)
    np.testing.assert_allclose(store.read("particles/velocity")[-1], sim.velocities(), rtol=0, atol=0)
    assert store.attrs["device"] == str(sim.model.device)
    assert store.read("forces/interval_steps").sum() == 300
    # momentum: dt times the forces summed over every substep is m (v_end - v_0) (symplectic Euler)
    impulse = store.read("forces/interval_sum").sum(axis=(0, 2)) * scene.numerics.time_step
    np.testing.assert_allclose(impulse / sim.model.mass, sim.velocities() - v0, rtol=1e-9, atol=1e-12)
    assert not any(name.startswith(("profiles/", "collisions/")) for name in store.arrays)

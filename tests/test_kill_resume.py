"""A `warpflow run` killed with SIGKILL at random instants: the store opens, `plot` works, `resume` ends bit-identical."""

import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from warpflow.presets import preset
from warpflow.store import is_store, open_store

DURATION = "0.06"
CHECKPOINT_EVERY = "0.005"


def _cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "warpflow", "-q", *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("kill")
    scene = preset("dry-chute").replace(domain={"length": 0.04}, output={"interval": 1e-3, "forces": True, "collisions": True})
    path = folder / "scene.toml"
    scene.save(path)
    return path


def _run_args(scene_file, out, *extra):
    return [sys.executable, "-m", "warpflow", "-q", "run", str(scene_file), "--duration", DURATION, "--out", str(out),
            "--no-figures", "--no-progress", "--checkpoint-every", CHECKPOINT_EVERY, *extra]


@pytest.fixture(scope="module")
def reference(scene_file):
    """The uninterrupted run, with the instant its store appeared and the total wall time."""
    out = scene_file.parent / "reference.zarr"
    started = time.perf_counter()
    process = subprocess.Popen(_run_args(scene_file, out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    appeared = None
    while process.poll() is None:
        if appeared is None and (out / "zarr.json").exists():
            appeared = time.perf_counter() - started
        time.sleep(0.01)
    assert process.returncode == 0, process.stderr.read()
    return out, appeared, time.perf_counter() - started


def _assert_same_store(a, b):
    sa, sb = open_store(a), open_store(b)
    assert sa.output_count == sb.output_count and sa.collision_count == sb.collision_count
    for name in sa.arrays:
        if not name.startswith("checkpoint"):
            np.testing.assert_array_equal(sa.read(name), sb.read(name), err_msg=name)


@pytest.mark.slow
def test_killed_runs_resume_bit_identically(scene_file, reference, tmp_path):
    ref, appeared, wall = reference
    rng = random.Random(20261215)
    # within the first second (before the store exists), just after the store appeared, and inside the run
    instants = [0.3, appeared + 0.05, rng.uniform(appeared + 0.25 * (wall - appeared), appeared + 0.8 * (wall - appeared))]
    cut_short = 0  # kills that left a store with fewer outputs than the full run
    full = open_store(ref).output_count
    for k, instant in enumerate(instants):
        out = tmp_path / f"killed-{k}.zarr"
        process = subprocess.Popen(_run_args(scene_file, out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(instant)
        if process.poll() is None:
            os.kill(process.pid, signal.SIGKILL)
        process.wait()
        if not is_store(out):
            # killed before the store existed: nothing to resume, nothing lost; run it again
            assert not out.exists() or not any(out.iterdir()) or not (out / "zarr.json").exists()
            again = _cli("run", str(scene_file), "--duration", DURATION, "--out", str(out), "--no-figures", "--no-progress",
                         "--checkpoint-every", CHECKPOINT_EVERY, *(["--overwrite"] if out.exists() else []))
            assert again.returncode == 0, again.stderr
        else:
            cut_short += open_store(out).output_count < full  # opens whatever instant the kill came at
            plotted = _cli("plot", str(out), "--out", str(tmp_path / f"figures-{k}"))
            assert plotted.returncode == 0, plotted.stderr
            resumed = _cli("resume", str(out))
            if resumed.returncode == 2 and "no checkpoint" in resumed.stderr:
                # killed between the store's creation and its first checkpoint (at t = 0): start again
                resumed = _cli("run", str(scene_file), "--duration", DURATION, "--out", str(out), "--no-figures",
                               "--no-progress", "--checkpoint-every", CHECKPOINT_EVERY, "--overwrite")
            assert resumed.returncode == 0, resumed.stderr
        _assert_same_store(ref, out)
    assert cut_short >= 1, "no kill landed inside the run: the instants are too early or too late for this machine"


def test_sigterm_stops_at_a_chunk_end_with_a_checkpoint_and_resume_goes_on(scene_file, reference, tmp_path):
    """A `warpflow run` sent SIGTERM (what a batch scheduler sends before its time limit) stops at the end of
    the chunk it arrived in with exit status 143, a one-line message, and a checkpoint at the stop (the
    store's latest checkpoint is at the time the message names); `warpflow resume` then ends bit-identical
    to the run never stopped."""
    import re

    from warpflow.simulation import Simulation

    ref, appeared, wall = reference
    out = tmp_path / "terminated.zarr"
    process = subprocess.Popen(_run_args(scene_file, out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    started = time.perf_counter()
    while not (out / "zarr.json").exists() and process.poll() is None:
        time.sleep(0.01)
    time.sleep(max(0.0, appeared + 0.4 * (wall - appeared) - (time.perf_counter() - started)))
    assert process.poll() is None, "the run ended before the signal: this machine is faster than the test assumes"
    os.kill(process.pid, signal.SIGTERM)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 143, err
    assert err.count("\n") == 1 and "terminated (SIGTERM) at t = " in err and "from a checkpoint at the stop" in err
    stopped_at = float(re.search(r"at t = (\S+) s;", err).group(1))
    assert 0.0 < stopped_at < float(DURATION)
    assert Simulation.from_checkpoint(out).time == pytest.approx(stopped_at, rel=1e-5)
    resumed = _cli("resume", str(out))
    assert resumed.returncode == 0, resumed.stderr
    _assert_same_store(ref, out)

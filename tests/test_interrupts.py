"""Ctrl-C between chunks (warpflow/interrupts.py): a run interrupted anywhere in a chunk goes on bit-identical.

A real SIGINT is sent from inside a chunk's bookkeeping, right after the substeps (before the step counter,
the rebuild flag, the fluid update and the writers: where an interrupt used to leave a state that a later
run() continued from wrongly); the run raises KeyboardInterrupt at the chunk's end, and running the remaining
substeps gives the numbers of a run never interrupted.  A second SIGINT stops at once and marks the object torn.
"""

import os
import signal

import numpy as np
import pytest

from warpflow.ensemble import Ensemble
from warpflow.scene import DomainSpec, FluidSpec, NumericsSpec, ParticleSpec, Scene
from warpflow.simulation import Simulation

# a wet layer released from its lattice: rebuilds every few chunks, a fluid update every 4 chunks
SCENE = Scene(domain=DomainSpec(length=0.05, slope=12.0), particles=ParticleSpec(concentration=0.35, depth=0.008),
              fluid=FluidSpec(depth=0.016, layer_count=16, update_interval=80), numerics=NumericsSpec(time_step=5e-6))
STEPS = 3000


def _interrupt_after_chunks(runner, every: int, signals: int = 1, signum=signal.SIGINT):
    """Wrap ``runner._run_chunk``: after every ``every``-th chunk's substeps, send ``signals`` of ``signum``."""
    original = runner._run_chunk
    calls = [0]

    def run_chunk(count):
        flags = original(count)
        calls[0] += 1
        if calls[0] % every == 0:
            for _ in range(signals):
                os.kill(os.getpid(), signum)
        return flags

    runner._run_chunk = run_chunk


def _run_through_interrupts(runner, steps):
    interrupted = 0
    start = runner.step
    while runner.step < start + steps:
        try:
            runner.run(steps=start + steps - runner.step)
        except KeyboardInterrupt:
            interrupted += 1
    return interrupted


def test_a_simulation_interrupted_after_any_chunk_goes_on_bit_identical(sigint_raises):
    plain = Simulation(SCENE)
    plain.run(steps=STEPS)
    interrupted = Simulation(SCENE)
    _interrupt_after_chunks(interrupted, every=7)
    count = _run_through_interrupts(interrupted, STEPS)
    assert count > 10 and interrupted.step == STEPS
    assert plain.counters["rebuilds"] >= 4 and interrupted.counters["rebuilds"] == plain.counters["rebuilds"]
    assert interrupted.counters["fluid_solves"] == plain.counters["fluid_solves"]
    for a, b in ((plain.positions(), interrupted.positions()), (plain.velocities(), interrupted.velocities()),
                 (plain.spins(), interrupted.spins()), (plain.fluid.velocity, interrupted.fluid.velocity)):
        np.testing.assert_array_equal(a, b)


def test_an_ensemble_interrupted_after_any_chunk_goes_on_bit_identical(sigint_raises):
    scenes = [SCENE, SCENE.replace(domain={"slope": 14.0}, numerics={"seed": 1})]
    plain = Ensemble(scenes)
    plain.run(steps=1500)
    interrupted = Ensemble(scenes)
    _interrupt_after_chunks(interrupted, every=5)
    assert _run_through_interrupts(interrupted, 1500) > 10
    for k in range(2):
        np.testing.assert_array_equal(plain[k].positions(), interrupted[k].positions())
        np.testing.assert_array_equal(plain[k].velocities(), interrupted[k].velocities())


def test_a_second_ctrl_c_stops_at_once_and_the_simulation_refuses_to_go_on(sigint_raises):
    sim = Simulation(SCENE)
    _interrupt_after_chunks(sim, every=3, signals=2)
    with pytest.raises(KeyboardInterrupt):
        sim.run(steps=STEPS)
    assert sim.step == 2 * 20  # raised inside the third chunk's bookkeeping, before its step counter moved
    with pytest.raises(RuntimeError, match="stopped mid-chunk by a second Ctrl-C"):
        sim.run(steps=10)


def test_sigint_has_its_default_handler_again_after_a_run(sigint_raises):
    sim = Simulation(SCENE)
    sim.run(steps=40)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_ignored_sigint_stays_ignored():
    """A program that ignores SIGINT (a background job of a shell) keeps it so: the run installs nothing."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        sim = Simulation(SCENE)
        _interrupt_after_chunks(sim, every=3)
        sim.run(steps=200)  # the signals are ignored: no KeyboardInterrupt
        assert sim.step == 200 and signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.fixture
def sigterm_default():
    """SIGTERM with its default action for the test (as a plain `python` or `warpflow` process has it)."""
    previous = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    yield
    signal.signal(signal.SIGTERM, previous)


def test_sigterm_is_held_to_the_chunk_end_and_the_run_goes_on_bit_identical(sigterm_default):
    """A SIGTERM (a batch scheduler's stop) lands like a first Ctrl-C: raised as Terminated (a
    KeyboardInterrupt) at the chunk's end, after which run() goes on to the numbers of a run never stopped;
    a second SIGTERM inside a chunk stops at once and tears the run; SIGTERM's default action is back after."""
    from warpflow.interrupts import Terminated

    plain = Simulation(SCENE)
    plain.run(steps=600)
    stopped = Simulation(SCENE)
    _interrupt_after_chunks(stopped, every=4, signum=signal.SIGTERM)
    with pytest.raises(Terminated):
        stopped.run(steps=600)
    assert stopped.step == 4 * 20 and not stopped.torn
    _run_through_interrupts(stopped, 600 - stopped.step)
    np.testing.assert_array_equal(plain.positions(), stopped.positions())
    np.testing.assert_array_equal(plain.fluid.velocity, stopped.fluid.velocity)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    torn = Simulation(SCENE)
    _interrupt_after_chunks(torn, every=2, signals=2, signum=signal.SIGTERM)
    with pytest.raises(Terminated):
        torn.run(steps=200)
    assert torn.torn and torn.step == 20
    with pytest.raises(RuntimeError, match="stopped mid-chunk"):
        torn.run(steps=10)


def test_a_stop_at_a_chunk_end_writes_a_checkpoint_there(tmp_path, sigint_raises, sigterm_default):
    """Ctrl-C or SIGTERM at a chunk's end writes a checkpoint of that state (the periodic ones are far
    apart here), so a run continued from the store's checkpoint loses nothing: ends as one never stopped."""
    from warpflow.store import ZarrWriter

    plain = Simulation(SCENE)
    plain.run(steps=STEPS)
    for signum in (signal.SIGINT, signal.SIGTERM):
        store = tmp_path / f"stopped-{signum}.zarr"
        sim = Simulation(SCENE)
        sim.attach(ZarrWriter(store, checkpoint_wall_interval=1e9))
        _interrupt_after_chunks(sim, every=9, signum=signum)
        with pytest.raises(KeyboardInterrupt):
            sim.run(steps=STEPS)
        stopped_at = sim.step
        assert stopped_at == 9 * 20
        for w in sim.writers:
            w.close()
        resumed = Simulation.from_checkpoint(store)
        assert resumed.step == stopped_at
        resumed.run(steps=STEPS - stopped_at)
        np.testing.assert_array_equal(plain.positions(), resumed.positions())
        np.testing.assert_array_equal(plain.velocities(), resumed.velocities())


def test_an_ensemble_stopped_at_a_chunk_end_checkpoints_every_scene(tmp_path, sigint_raises):
    """Each running scene's store gets a checkpoint of the chunk's end at a Ctrl-C; a scene continued alone
    from it ends as its uninterrupted single run."""
    from warpflow.store import ZarrWriter

    scenes = [SCENE, SCENE.replace(domain={"slope": 14.0}, numerics={"seed": 1})]
    ens = Ensemble(scenes)
    stores = [tmp_path / f"scene{k}.zarr" for k in range(2)]
    ens.attach_all([ZarrWriter(path, checkpoint_wall_interval=1e9) for path in stores])
    _interrupt_after_chunks(ens, every=6)
    with pytest.raises(KeyboardInterrupt):
        ens.run(steps=1000)
    assert ens.step == 6 * 20
    for run in ens.runs:
        for w in run.writers:
            w.close()
    for k, scene in enumerate(scenes):
        resumed = Simulation.from_checkpoint(stores[k])
        assert resumed.step == 6 * 20
        resumed.run(steps=1000 - resumed.step)
        alone = Simulation(scene)
        alone.run(steps=1000)
        np.testing.assert_array_equal(alone.positions(), resumed.positions())

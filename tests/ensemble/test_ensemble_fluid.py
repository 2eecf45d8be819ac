"""The fluid of an ensemble: one batched solve per update for all scenes, each scene's its single run's."""

import numpy as np
import pytest

import warpflow.coupling
import warpflow.ensemble.fluid as ensemble_fluid
from ensemble_scenes import three_scenes
from warpflow.ensemble import Ensemble
from warpflow.fluid.layers import velocity_scale_of
from warpflow.records import RunStatus
from warpflow.simulation import Simulation


def test_one_batched_solve_per_update(device, monkeypatch):
    """Every fluid update of the ensemble is one solve_fluid_batch of all running scenes, no scalar solve."""
    calls = []
    batch = ensemble_fluid.solve_fluid_batch

    def counting(problems, **kwargs):
        calls.append(len(problems))
        return batch(problems, **kwargs)

    def scalar(*args, **kwargs):
        raise AssertionError("the ensemble called the scalar solve")

    monkeypatch.setattr(ensemble_fluid, "solve_fluid_batch", counting)
    monkeypatch.setattr(warpflow.coupling, "solve_fluid", scalar)
    scenes = three_scenes(device)
    ens = Ensemble(scenes)
    ens.run(steps=3 * scenes[0].fluid.update_interval)
    assert calls == [3, 3, 3, 3]  # the first solve, then one per update interval
    assert all(run.counters["fluid_solves"] == 4 for run in ens.runs)
    assert all(run.fluid.timings["newton"] > 0.0 for run in ens.runs)


def test_a_scene_whose_fluid_fails_stops_alone(device):
    """A scene whose Newton solve fails (one step allowed, a tolerance it cannot reach) stops with its single
    run's status and message at the same step; the others are their single runs."""
    scenes = three_scenes(device)
    scenes[2] = scenes[2].replace(fluid={"max_iterations": 1, "tolerance": 1e-15})
    ens = Ensemble(scenes)
    results = ens.run(steps=2000, raise_on_failure=False)
    assert [r.status for r in results] == [RunStatus.FINISHED, RunStatus.FINISHED, RunStatus.FLUID_FAILED]
    for k, scene in enumerate(scenes):
        sim = Simulation(scene)
        single = sim.run(steps=2000, raise_on_failure=False)
        assert results[k].status is single.status and results[k].message == single.message
        assert results[k].steps == single.steps and results[k].fluid_solves == single.fluid_solves
        assert results[k].fluid_iterations == single.fluid_iterations
        np.testing.assert_array_equal(ens[k].positions(), sim.positions())
        if single.success:
            np.testing.assert_array_equal(ens[k].fluid.velocity, sim.fluid.velocity)
            assert ens[k].fluid.last.residual_history == sim.fluid.last.residual_history
    assert "max_iterations = 1" in results[2].message


def test_one_averaging_launch_and_one_upload_for_all_scenes(device, monkeypatch):
    """Every fluid update averages all scenes in one launch (no scene's own averager runs) and the scenes'
    U and C are views of two arrays (their kernel structs point into them, so nothing is rebuilt)."""
    from warpflow.fluid.layers import BatchedLayerAverager, LayerAverager

    def alone(*args, **kwargs):
        raise AssertionError("a scene's own averager ran")

    launches = []
    batched = BatchedLayerAverager.launch

    def counting(self, *args, **kwargs):
        launches.append(self.scene_count)
        return batched(self, *args, **kwargs)

    monkeypatch.setattr(LayerAverager, "launch", alone)
    monkeypatch.setattr(BatchedLayerAverager, "launch", counting)
    scenes = three_scenes(device)
    ens = Ensemble(scenes)
    ens.run(steps=2 * scenes[0].fluid.update_interval)
    assert launches == [3, 3, 3]
    fluid = ens.fluid
    for run, offset, struct in zip(ens.runs, fluid.layer_offset, ens._fluid_structs):
        size = np.dtype(ens.model.np_scalar).itemsize
        assert run.fluid.device_velocity.ptr == fluid.velocity.ptr + int(offset) * size
        assert run.fluid.device_concentration.ptr == fluid.concentration.ptr + int(offset) * size
        assert struct.velocity.ptr == run.fluid.device_velocity.ptr and struct.concentration.ptr == run.fluid.device_concentration.ptr
        np.testing.assert_array_equal(run.fluid.device_velocity.numpy(), run.fluid.velocity.astype(ens.model.np_scalar))
        np.testing.assert_array_equal(run.fluid.device_concentration.numpy(), run.fluid.last.C.astype(ens.model.np_scalar))


@pytest.mark.parametrize("precision, spanwise", [("float64", True), ("float32", False)])
def test_an_empty_scene_the_random_walk_and_float32_are_their_single_runs(device, precision, spanwise):
    """The batched averaging with an empty scene (no grains), the random walk (each scene's draws its own; in
    float64 with the spanwise w'), in either precision (the float32 grains are read by the kernel as they are,
    the single run averages their float64 copies)."""
    walk = {"turbulent_fluctuations": "random_walk", "fluctuation_lifetime": "local", "fluctuation_spanwise": spanwise}
    a, b, c = (s.replace(numerics={"precision": precision}, fluid=walk) for s in three_scenes(device))
    b = b.replace(particles={"placement": "given", "positions": []})
    scenes = [a, b, c]
    ens = Ensemble(scenes)
    assert ens[1].model.mobile_count == 0
    ens.run(steps=2000)
    for k, scene in enumerate(scenes):
        sim = Simulation(scene)
        sim.run(steps=2000)
        mine = ens[k]
        np.testing.assert_array_equal(mine.positions(), sim.positions())
        np.testing.assert_array_equal(mine.velocities(), sim.velocities())
        np.testing.assert_array_equal(mine.fluid.velocity, sim.fluid.velocity)
        for name in ("U", "C", "nu_g", "u_p", "v_p", "tau_f", "tau_p"):
            assert getattr(mine.fluid.last, name).tobytes() == getattr(sim.fluid.last, name).tobytes(), (k, name)
        assert mine.fluid.last.residual_history == sim.fluid.last.residual_history
        assert mine.fluid.device_velocity.numpy().tobytes() == sim.fluid.device_velocity.numpy().tobytes()
        assert mine.fluid.device_concentration.numpy().tobytes() == sim.fluid.device_concentration.numpy().tobytes()
        assert mine.counters["fluid_solves"] == sim.counters["fluid_solves"]
    assert ens[2].fluid.fluctuations.draws == sim.fluid.fluctuations.draws > 1
    np.testing.assert_array_equal(ens[2].fluid.fluctuations.values, sim.fluid.fluctuations.values)
    if spanwise:
        assert np.any(sim.fluid.fluctuations.spanwise_values != 0.0)
        np.testing.assert_array_equal(ens[2].fluid.fluctuations.spanwise_values, sim.fluid.fluctuations.spanwise_values)


def test_the_batched_update_equals_the_per_scene_update(device):
    """Ensemble._fluid_updates against its previous path (one averaging launch and two uploads per scene),
    update by update: scenes of speeds far apart (each its own fixed-point scale), then an update of some of
    the scenes only (the others' device U and C kept)."""
    scenes = three_scenes(device)
    new, old = Ensemble(scenes), Ensemble(scenes)
    for ens, per_scene in ((new, False), (old, True)):
        ens._fluid_updates(ens.runs, per_scene=per_scene)
        ens.run(steps=scenes[0].fluid.update_interval)
        velocities = ens.state.velocities.numpy().copy()
        for k, factor in enumerate((0.0, 16.0, 1.0 / 16.0)):
            part = ens.model.layout.mobile_slice(k)
            velocities[part] = factor * velocities[part] + [[0.3 * factor, 0.0]]
        ens.state.velocities.assign(velocities)
        ens._fluid_updates(ens.runs, per_scene=per_scene)
        if not per_scene:
            used = ens.fluid.averager._scales_used
            speeds = [np.sqrt(np.max(np.einsum("ij,ij->i", run.velocities(), run.velocities()))) for run in ens.runs]
            assert len(set(used)) == 3 and used == [velocity_scale_of(float(speed)) for speed in speeds]
        ens._fluid_updates(ens.runs[1:], per_scene=per_scene)
    for a, b in zip(new.runs, old.runs):
        for name in ("U", "C", "nu_g", "u_p", "v_p", "tau_f", "tau_p"):
            assert getattr(a.fluid.last, name).tobytes() == getattr(b.fluid.last, name).tobytes(), name
        assert a.fluid.device_velocity.numpy().tobytes() == b.fluid.device_velocity.numpy().tobytes()
        assert a.fluid.device_concentration.numpy().tobytes() == b.fluid.device_concentration.numpy().tobytes()
        assert a.counters == b.counters


@pytest.mark.parametrize("grain_pass", ["device", "newton"])
def test_the_grain_pass_on_the_device_keeps_each_scene_its_single_run(device, grain_pass, monkeypatch):
    """With the solve's grains on the device, and its Newton loop too ("newton", the default on CUDA; both forced
    here on the CPU device too), an ensemble scene is still its single run bit for bit: the random walk with w',
    an empty scene, both paths through DeviceBatchProblem (the single runs too: no scalar solve)."""
    import warpflow.fluid.device_grains as device_grains

    monkeypatch.setattr(device_grains, "GRAIN_PASS", grain_pass)
    built = []
    build = device_grains.DeviceBatchProblem.build.__func__

    def counting(cls, *args, **kwargs):
        built.append(len(args[0]))
        return build(cls, *args, **kwargs)

    monkeypatch.setattr(device_grains.DeviceBatchProblem, "build", classmethod(counting))
    walk = {"turbulent_fluctuations": "random_walk", "fluctuation_lifetime": "local", "fluctuation_spanwise": True}
    a, b, c = (s.replace(fluid=walk) for s in three_scenes(device))
    b = b.replace(particles={"placement": "given", "positions": []})
    scenes = [a, b, c]
    ens = Ensemble(scenes)
    ens.run(steps=1500)
    assert built and max(built) == 3
    for k, scene in enumerate(scenes):
        sim = Simulation(scene)
        sim.run(steps=1500)
        np.testing.assert_array_equal(ens[k].positions(), sim.positions())
        np.testing.assert_array_equal(ens[k].velocities(), sim.velocities())
        for name in ("U", "C", "tau_f", "tau_p"):
            assert getattr(ens[k].fluid.last, name).tobytes() == getattr(sim.fluid.last, name).tobytes(), (k, name)
        assert ens[k].fluid.last.residual_history == sim.fluid.last.residual_history
    assert min(built) == 1  # the single runs took the device path

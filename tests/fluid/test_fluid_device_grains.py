"""The fluid solve's grains on a Warp device (warpflow/fluid/device_grains.py) against the numpy host path.

Tolerances: the device's drag differs from numpy's by round-off only (the slip
speed ``sqrt(w^2 + v^2)`` against ``hypot``, sums in another association for
the two interpolation shares, multiply-adds contracted on CUDA), a few ulps
per grain, so the per-layer sums agree to 1e-12 of their largest magnitude
(well above 1e-15 x the ~100 grains a layer, well below any physical
difference), and the converged profiles to 1e-10 of max |U| (the Newton
tolerance 1e-10 of the residual scale bounds how far round-off can move a
converged iterate).  What must be exact: a scene's device result does not
depend on the other scenes of its batch, nor on the launch.
"""

import numpy as np
import pytest
import warp as wp
from fluid_cases import concentration_of, make_params, random_particles
from test_fluid_batched import OPTIONS, scene

import warpflow.fluid.device_grains as device_grains
from warpflow.derived import DRAG_LAWS
from warpflow.fluid.batch_problem import BatchProblem
from warpflow.fluid.batched import _validated, solve_fluid_batch
from warpflow.fluid.device_grains import DeviceBatchProblem, grain_device
from warpflow.fluid.drag import particle_drag
from warpflow.fluid.interpolation import interpolation_weights
from warpflow.fluid.solver import solve_fluid

from conftest import DEVICES, requires_cuda


def _problems(drag_law, above_surface, seed=0):
    rng = np.random.default_rng(seed + DRAG_LAWS.index(drag_law))
    sizes, counts = [1, 2, 3, 17, 40, 64], [0, 1, 30, 250, 600]
    return [scene(rng, counts[k % len(counts)], sizes[k % len(sizes)], drag_law, above_surface, "good", **options)
            for k, options in enumerate(OPTIONS)]


def _built(problems, device=None):
    columns = [list(c) for c in zip(*[item for item in _validated(problems)])][:6]
    if device is None:
        return BatchProblem.build(*columns)[0]
    return DeviceBatchProblem.build(*columns, device=device)[0]


def _close(a, b, rtol):
    scale = max(float(np.max(np.abs(a))) if a.size else 0.0, 1e-300)
    return float(np.max(np.abs(a - b))) / scale <= rtol if a.size else True


@pytest.mark.parametrize("above_surface", ["dry", "submerged"])
@pytest.mark.parametrize("drag_law", DRAG_LAWS)
def test_drag_and_bands_match_numpy(drag_law, above_surface):
    """D_j and both Jacobian bands of a batch that mixes every option, at a trial profile, within 1e-12."""
    problems = _problems(drag_law, above_surface)
    host, device = _built(problems), _built(problems, "cpu")
    np.testing.assert_array_equal(device.particle_count, host.particle_count)
    velocity = 0.6 * np.sqrt((host.layer["j"] + 0.5) / host.layer_count[host.lay_scene])
    for jacobian in (False, True):
        want, want_bands = host.drag(velocity, jacobian)
        got, got_bands = device.drag(velocity, jacobian)
        assert _close(want, got, 1e-12), (np.max(np.abs(want - got)), np.max(np.abs(want)))
        if jacobian:
            for a, b in zip(want_bands, got_bands):
                assert _close(a, b, 1e-12)
    if drag_law != "none":
        assert np.max(np.abs(want)) > 0.0  # grains felt the fluid


@pytest.mark.parametrize("drag_law", ["constant", "dallavalle_linear", "schiller_naumann"])
def test_solutions_match_the_host_solve(drag_law):
    """The converged profiles, stresses and Newton step counts of the host path, within the solver's tolerance."""
    problems = _problems(drag_law, "dry", seed=7)
    host, device = solve_fluid_batch(problems), solve_fluid_batch(problems, device="cpu")
    for a, b in zip(host, device):
        assert a.iterations == b.iterations and a.converged and b.converged
        for name in ("velocity", "fluid_stress", "particle_stress", "drag_reaction"):
            assert _close(getattr(a, name), getattr(b, name), 1e-10), name


def test_a_scene_does_not_depend_on_its_batch():
    """Each scene solved alone on the device is its slot of the batch, bit for bit; a sub-problem's drag is the
    root's on its layers, bit for bit."""
    problems = _problems("dallavalle_linear", "dry", seed=3)
    batch = solve_fluid_batch(problems, device="cpu")
    for k, problem in enumerate(problems):
        alone = solve_fluid_batch([problem], device="cpu")[0]
        assert np.array_equal(alone.velocity.view(np.uint64), batch[k].velocity.view(np.uint64)), k
        assert alone.residual_history == batch[k].residual_history
    root = _built(problems, "cpu")
    velocity = np.linspace(0.0, 0.5, root.lay_scene.size)
    reaction, (diagonal, off) = root.drag(velocity, True)
    scenes = np.array([1, 4, 5, 9])
    sub = root.take(scenes)
    got, (got_diagonal, got_off) = sub.drag(velocity[sub.layers], True)
    for a, b in ((reaction, got), (diagonal, got_diagonal), (off, got_off)):
        assert np.array_equal(a[sub.layers].view(np.uint64), b.view(np.uint64))


def test_momentum_is_handed_back_exactly():
    """Sum_j D_j dy L W = -sum of the grains' drag on the layers (the adjoint of the interpolation; the share of the
    bed wall dropped), one scene, to round-off."""
    params = make_params(layer_count=30, drag_law="constant", channel_width=0.01)
    rng = np.random.default_rng(11)
    y, u, v = random_particles(rng, 400, params, low=0.0, high=0.9)
    c = np.minimum(concentration_of(y, params), 0.6)
    velocity = 0.5 * np.sqrt((np.arange(30) + 0.5) / 30)
    problem = _built([(params, y, u, v, c, velocity)], "cpu")
    reaction, _ = problem.drag(velocity, False)
    from warpflow.fluid.drag import particle_drag

    force = particle_drag(y, u, v, velocity, c, params)[0]  # the independent per-grain reference
    j_lo, w_lo, _, w_hi = interpolation_weights(y, params.bed_y, params.layer_height, 30, "dry")
    handed = np.where(j_lo >= 0, w_lo, 0.0) + w_hi  # the share between the bed and y_0 goes to the bed wall
    total = reaction.sum() * params.layer_height * params.periodic_length * params.width
    assert (j_lo < 0).any() and abs(total + (handed * force).sum()) <= 1e-12 * np.abs(force).sum()


def test_the_pass_policy(monkeypatch):
    assert grain_device("cpu") is None  # the CPU keeps the host path by default
    monkeypatch.setattr(device_grains, "GRAIN_PASS", "device")
    assert grain_device("cpu") == wp.get_device("cpu")
    monkeypatch.setattr(device_grains, "GRAIN_PASS", "host")
    for device in DEVICES:
        assert grain_device(device) is None
    monkeypatch.setattr(device_grains, "GRAIN_PASS", "gpu")
    with pytest.raises(ValueError, match="GRAIN_PASS: None, 'host', 'device' or 'newton', got 'gpu'"):
        grain_device("cpu")


@requires_cuda
def test_cuda_matches_the_cpu_device():
    """The CUDA kernels' sums against the CPU device's, within 1e-12 (contracted multiply-adds)."""
    assert grain_device("cuda:0") is not None  # CUDA runs take this path by default
    problems = _problems("schiller_naumann", "dry", seed=5)
    cpu, cuda = _built(problems, "cpu"), _built(problems, "cuda:0")
    velocity = 0.6 * np.sqrt((cpu.layer["j"] + 0.5) / cpu.layer_count[cpu.lay_scene])
    want, want_bands = cpu.drag(velocity, True)
    got, got_bands = cuda.drag(velocity, True)
    assert _close(want, got, 1e-12)
    for a, b in zip(want_bands, got_bands):
        assert _close(a, b, 1e-12)
    again, _ = _built(problems, "cuda:0").drag(velocity, True)
    assert np.array_equal(again.view(np.uint64), got.view(np.uint64))  # no atomics: the same bits every launch


def test_the_scalar_solve_with_device_drag_is_the_batched_one():
    """solve_fluid(..., device=) (a single run's) gives each scene's batched device numbers bit for bit: every
    array, the step counts, residual histories and step lengths (what an ensemble's identity rests on)."""
    problems = _problems("schiller_naumann", "dry", seed=9)
    batch = solve_fluid_batch(problems, device="cpu")
    for k, (params, y, u, v, c, warm) in enumerate(problems):
        alone = solve_fluid(params, y, u, v, c, warm, device="cpu")
        for name in ("velocity", "fluid_stress", "particle_stress", "drag_reaction"):
            assert np.array_equal(getattr(alone, name).view(np.uint64), getattr(batch[k], name).view(np.uint64))
        for name in ("iterations", "residual_history", "step_lengths", "message"):
            assert getattr(alone, name) == getattr(batch[k], name), (k, name)


def test_reused_buffers_leave_nothing_behind():
    """A solve on buffers a batch of the same sizes used before (the pool: an ensemble's updates) gives the
    numbers of a fresh one: same problems, then other grains and C of the same sizes in between."""
    problems = _problems("constant", "dry", seed=13)
    device_grains._POOL.clear()
    first = solve_fluid_batch(problems, device="cpu")
    assert device_grains._POOL  # the buffers went back
    rng = np.random.default_rng(14)
    other = []
    for params, y, u, v, c, warm in problems:  # the same sizes, other values (more grains above the surface)
        y2 = params.bed_y + rng.uniform(-0.2, 1.3, y.size) * params.depth
        other.append((params, y2, u[::-1].copy(), -v, np.minimum(concentration_of(y2, params), 0.6), warm))
    between = solve_fluid_batch(other, device="cpu")
    again = solve_fluid_batch(problems, device="cpu")
    for a, b, c in zip(first, again, between):
        assert np.array_equal(a.velocity.view(np.uint64), b.velocity.view(np.uint64))
        assert a.residual_history == b.residual_history
    assert any(not np.array_equal(a.velocity, c.velocity) for a, c in zip(first, between))
    device_grains.clear_pool()
    assert not device_grains._POOL


def test_a_paper_scenes_update_and_the_benchmark():
    """benchmarks/fluid_device.py on a real update (two paper scenes, warm-started): the device pass's profiles
    within round-off of numpy's with the same Newton steps, and every part of an evaluation timed."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import fluid_device

    result = fluid_device.measure(2, "cpu", 1)
    assert result["same_steps"] and result["diff"] <= 1e-12 and result["newton"] >= 1.0
    assert result["grains"] > 1000 and result["calls"] >= 2
    parts = fluid_device.evaluation_parts(1, "cpu", repeats=2)
    assert set(parts) >= {"grain terms", "slot partials", "slot sums", "whole evaluation", "build (layers + setup)"}
    assert all(value > 0.0 for value in parts.values())

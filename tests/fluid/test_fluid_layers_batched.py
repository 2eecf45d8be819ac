"""One layer-averaging launch for B scenes (BatchedLayerAverager) equals each scene's own LayerAverager, bit for bit.

Scenes of different layer counts, diameters, beds, depths, periods and
channel widths; an empty scene; a scene left out of the launch; particles
below the bed, above the surface and with a non-finite height; float64 and
float32 particle arrays (the float32 ones compared with the scene's averager
on their exact float64 copies, what ``FluidCoupler.prepare`` averages).
"""

import numpy as np
import pytest
import warp as wp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from warpflow.fluid.layers import BatchedLayerAverager, LayerAverager, velocity_scale_of

wp.config.quiet = True

DEVICES = ["cpu"] + [str(device) for device in wp.get_cuda_devices()]

FIELDS = ("area", "concentration", "number_density", "mean_velocity_x", "mean_velocity_y", "mean_square_velocity_x",
          "mean_square_velocity_y")

#: (layer_count, diameter, periodic_length, bed_y, depth, width, particles)
SCENES = [
    (32, 2.18e-3, 0.06, 0.004, 0.02, None, 700),
    (1, 3.0e-3, 0.05, 0.0, 0.01, None, 40),
    (7, 1.5e-3, 0.03, -0.002, 0.008, 4.0e-3, 300),
    (20, 2.18e-3, 0.04, 0.003, 0.015, None, 0),  # empty
    (50, 1.0e-3, 0.02, 0.001, 0.012, 1.0e-3, 900),
]


@pytest.fixture(scope="module", params=DEVICES)
def device(request):
    return request.param


def _particles(rng, scenes):
    """Every scene's particles, scene by scene: heights from below the bed to above the surface."""
    positions, velocities = [], []
    for layers, diameter, length, bed_y, depth, width, count in scenes:
        x = rng.uniform(0.0, length, count)
        y = rng.uniform(bed_y - diameter, bed_y + depth + diameter, count)
        positions.append(np.column_stack((x, y)))
        velocities.append(rng.normal(0.0, 0.2, (count, 2)) + np.array([rng.uniform(0.0, 2.0), 0.0]))
    return np.concatenate(positions).reshape(-1, 2), np.concatenate(velocities).reshape(-1, 2)


def _averagers(scenes, device):
    return [LayerAverager(layers, diameter, length, bed_y, depth, device=device, width=width)
            for layers, diameter, length, bed_y, depth, width, _ in scenes]


def _scales(velocities, counts):
    out, start = [], 0
    for n in counts:
        part = velocities[start:start + n]
        speed = float(np.sqrt(np.max(np.einsum("ij,ij->i", part, part)))) if n else 0.0
        out.append(velocity_scale_of(speed))
        start += n
    return out


def _check(scenes, positions, velocities, scales, device, dtype=wp.vec2d):
    """The batched averages against each scene's averager on its own particles (float64 copies), field by field."""
    counts = [s[-1] for s in scenes]
    np_type = np.float32 if dtype == wp.vec2f else np.float64
    positions, velocities = positions.astype(np_type), velocities.astype(np_type)
    batched = BatchedLayerAverager(_averagers(scenes, device), counts)
    batched.launch(wp.array(positions, dtype=dtype, device=device), wp.array(velocities, dtype=dtype, device=device),
                   scales)
    together = batched.collect()
    start = 0
    for k, (n, scale, averager) in enumerate(zip(counts, scales, _averagers(scenes, device))):
        part = slice(start, start + n)
        start += n
        if scale is None:
            assert together[k] is None
            continue
        alone = averager.compute(positions[part].astype(np.float64), velocities[part].astype(np.float64), n,
                                 velocity_scale=scale)
        mine = together[k]
        assert mine.velocity_scale == alone.velocity_scale == scale
        for name in FIELDS:
            a, b = getattr(mine, name), getattr(alone, name)
            assert a.shape == b.shape == (averager.layer_count,) and a.dtype == b.dtype == np.float64, name
            assert a.tobytes() == b.tobytes(), (k, name)
            assert not a.flags.writeable
        layers, diameter, _, bed_y, depth = scenes[k][:5]
        y = positions[part, 1].astype(np.float64)
        inside = np.isfinite(y) & (y + diameter / 2 > bed_y) & (y - diameter / 2 < bed_y + depth)
        if inside.any():  # a disc that reaches into the layers leaves area there (the test sees something)
            assert mine.area.sum() > 0.0
    return together


@pytest.mark.parametrize("dtype", [wp.vec2d, wp.vec2f], ids=["float64", "float32"])
def test_batched_equals_each_scenes_averager(device, dtype):
    rng = np.random.default_rng(7)
    positions, velocities = _particles(rng, SCENES)
    positions[5, 1] = np.nan  # skipped by the kernel, in both
    counts = [s[-1] for s in SCENES]
    _check(SCENES, positions, velocities, _scales(velocities, counts), device, dtype)


def test_a_scene_left_out_is_not_averaged_and_leaves_the_others_alone(device):
    rng = np.random.default_rng(3)
    positions, velocities = _particles(rng, SCENES)
    counts = [s[-1] for s in SCENES]
    scales = _scales(velocities, counts)
    velocities[:counts[0]] = np.inf  # scene 0 left out: its (non-finite) grains are never read into the sums
    scales[0] = None
    scales[3] = 0.25  # any scale > 0 may be given (not only a power of two)
    together = _check(SCENES, positions, velocities, scales, device)
    assert together[0] is None


def test_one_scene_and_no_particles(device):
    rng = np.random.default_rng(5)
    one = SCENES[:1]
    positions, velocities = _particles(rng, one)
    _check(one, positions, velocities, _scales(velocities, [one[0][-1]]), device)
    empty = [SCENES[3], SCENES[3]]
    together = _check(empty, np.zeros((0, 2)), np.zeros((0, 2)), [velocity_scale_of(0.0)] * 2, device)
    assert all(not layers.area.any() for layers in together)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.integers(1, 12), st.integers(0, 60)), min_size=1, max_size=5), st.integers(0, 2**31 - 1))
def test_batched_equals_each_scene_for_random_batches(shapes, seed):
    rng = np.random.default_rng(seed)
    scenes = [(layers, float(rng.uniform(1e-3, 3e-3)), float(rng.uniform(0.01, 0.1)), float(rng.uniform(-0.01, 0.01)),
               float(rng.uniform(0.005, 0.02)), None, count) for layers, count in shapes]
    positions, velocities = _particles(rng, scenes)
    _check(scenes, positions, velocities, _scales(velocities, [s[-1] for s in scenes]), "cpu")


def test_bad_arguments(device):
    batched = BatchedLayerAverager(_averagers(SCENES[:2], device), [3, 2])
    good = wp.zeros(5, dtype=wp.vec2d, device=device)
    with pytest.raises(ValueError, match="velocity_scales\\[1\\]"):
        batched.launch(good, good, [1.0, float("nan")])
    with pytest.raises(ValueError, match="velocity_scales"):
        batched.launch(good, good, [1.0])
    with pytest.raises(ValueError, match="rows"):
        batched.launch(wp.zeros(4, dtype=wp.vec2d, device=device), good, [1.0, 1.0])
    with pytest.raises(ValueError, match="one dtype"):
        batched.launch(good, wp.zeros(5, dtype=wp.vec2f, device=device), [1.0, 1.0])
    with pytest.raises(ValueError, match="wp.vec2d or wp.vec2f"):
        batched.launch(np.zeros((5, 2)), good, [1.0, 1.0])
    with pytest.raises(ValueError, match="particle counts"):
        BatchedLayerAverager(_averagers(SCENES[:2], device), [3])
    with pytest.raises(ValueError, match=">= 0"):
        BatchedLayerAverager(_averagers(SCENES[:2], device), [3, -1])

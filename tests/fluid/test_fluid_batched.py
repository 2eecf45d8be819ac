"""The batched fluid solve (warpflow/fluid/batched.py) is each scene's solve_fluid, bit for bit.

Every array of every FluidSolution is compared bitwise (the uint64 view, so
that -0.0 and 0.0 differ), and the iteration counts, residual histories,
step lengths, messages and the exceptions (type and text) must be equal.
"""

import math

import numpy as np
import pytest
import scipy.linalg
from fluid_cases import concentration_of, make_params, random_particles
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from warpflow.derived import DRAG_LAWS
from warpflow.fluid.batched import solve_blocks, solve_fluid_batch
from warpflow.fluid.solver import FluidConvergenceError, solve_fluid

ARRAYS = ("velocity", "fluid_stress", "particle_stress", "drag_reaction", "wall_stress")
FIELDS = ("iterations", "residual_history", "step_lengths", "residual_scale", "converged", "message")

#: one scene per entry: every FluidParams option and closure that a batch may mix
OPTIONS = [
    dict(),
    dict(mixing_length="paper", fluid_fraction_in_stress=True, hindrance_exponent=3.0),
    dict(mixing_length="paper", bed_mixing_length="linear", gravity_option="paper"),
    dict(mixing_length="li_sawamoto", bed_mixing_length="linear"),
    dict(mixing_length="li_sawamoto", fluid_fraction_in_stress=True, max_volume_fraction=0.4, hindrance_exponent=1.5),
    dict(viscous_stress=True),
    dict(viscous_stress=True, fluid_fraction_in_stress=True, side_wall_friction="smooth", channel_width=0.01),
    dict(side_wall_friction="laminar", channel_width=0.004, hindrance_exponent=2),
    dict(side_wall_friction="smooth", fluid_fraction_in_stress=True, gravity_option="steady"),
    dict(side_wall_friction="yade_natural_log", fluid_fraction_in_stress=True, channel_width=0.0065),
    dict(drag_coefficient=1.0, roughness_height=1e-4, karman=0.41, k_f=0.2, slope_regularisation=1e-3),
    dict(density=1200.0, kinematic_viscosity=3e-6, gravity=9.0, added_mass_coefficient=0.3, tolerance=1e-8),
    dict(bed_y=0.01, slope=math.radians(8.0), diameter=3e-3, periodic_length=0.3),
]


def bits(a):
    return None if a is None else np.asarray(a).view(np.uint64)


def assert_scalar_identical(problems, batch, raise_on_failure=True):
    """Each entry of ``batch`` is what solve_fluid gives (or raises) for its problem alone."""
    assert len(batch) == len(problems)
    for k, (problem, got) in enumerate(zip(problems, batch)):
        try:
            want = solve_fluid(*problem, raise_on_failure=raise_on_failure)
        except (ValueError, FluidConvergenceError) as error:
            assert type(got) is type(error) and str(got) == str(error), (k, error, got)
            continue
        assert not isinstance(got, Exception), (k, got)
        for name in ARRAYS:
            a, b = getattr(want, name), getattr(got, name)
            assert (a is None) == (b is None), (k, name)
            if a is not None:
                assert a.shape == b.shape and np.array_equal(bits(a), bits(b)), (k, name, a, b)
                assert not b.flags.writeable
        for name in FIELDS:
            assert getattr(want, name) == getattr(got, name), (k, name, getattr(want, name), getattr(got, name))


def scene(rng, count, layers, drag_law="constant", above_surface="dry", warm="good", low=-0.1, high=1.1,
          speed=0.4, **options):
    params = make_params(layer_count=layers, drag_law=drag_law, above_surface=above_surface, **options)
    y, u, v = random_particles(rng, count, params, low=low, high=high, speed=speed)
    concentration = np.minimum(concentration_of(y, params), 0.6)
    initial = {"none": None, "zero": np.zeros(layers),
               "good": 0.5 * np.sqrt((np.arange(layers) + 0.5) / layers),
               "rough": rng.uniform(-1.0, 2.0, layers)}[warm]
    return params, y, u, v, concentration, initial


@pytest.mark.parametrize("above_surface", ["dry", "submerged"])
@pytest.mark.parametrize("drag_law", DRAG_LAWS)
def test_every_option_in_one_batch(drag_law, above_surface):
    """A batch of scenes that differ in every option, size and start: each is its own solve."""
    rng = np.random.default_rng(DRAG_LAWS.index(drag_law) + 10 * (above_surface == "dry"))
    sizes = [1, 2, 3, 17, 40, 64]
    counts = [0, 1, 30, 250, 600]
    warms = ["none", "zero", "good", "rough"]
    problems = [scene(rng, counts[k % len(counts)], sizes[k % len(sizes)], drag_law, above_surface,
                      warms[k % len(warms)], **options) for k, options in enumerate(OPTIONS)]
    batch = solve_fluid_batch(problems)
    assert_scalar_identical(problems, batch)
    assert sum(r.iterations for r in batch) > len(batch)  # Newton steps were taken


def test_poor_starts_bisect_and_still_match():
    """Grains at rest in the lower part from U = 0: the line search bisects (steps < 1), per scene."""
    rng = np.random.default_rng(3)
    problems = [scene(rng, 800, 25 + 5 * k, law, warm="zero", low=0.0, high=0.6, speed=0.0)
                for k, law in enumerate(["constant", "dallavalle", "schiller_naumann"] * 2)]
    batch = solve_fluid_batch(problems)
    assert_scalar_identical(problems, batch)
    assert any(min(r.step_lengths) < 1.0 for r in batch)
    assert len({r.iterations for r in batch}) > 1


@pytest.mark.parametrize("raise_on_failure", [True, False])
def test_a_failing_scene_fails_alone(raise_on_failure):
    """A scene that runs out of Newton steps gets solve_fluid's error (or its unconverged solution)."""
    rng = np.random.default_rng(5)
    good = [scene(rng, 300, 30), scene(rng, 200, 20, warm="zero", low=0.0, high=0.6, speed=0.0)]
    failing = scene(rng, 800, 30, warm="zero", low=0.0, high=0.6, speed=0.0, max_iterations=1, tolerance=1e-14)
    problems = [good[0], failing, good[1]]
    batch = solve_fluid_batch(problems, raise_on_failure=raise_on_failure, return_exceptions=True)
    assert_scalar_identical(problems, batch, raise_on_failure)
    if raise_on_failure:
        assert isinstance(batch[1], FluidConvergenceError)
        with pytest.raises(FluidConvergenceError, match="max_iterations = 1"):
            solve_fluid_batch(problems)
    else:
        assert not batch[1].converged and "max_iterations = 1" in batch[1].message
    assert batch[0].converged and batch[2].converged


def test_bad_inputs_fail_alone():
    """Non-finite grains, a bad warm start, C >= 1, a wrong params type: each scene's own ValueError."""
    rng = np.random.default_rng(6)
    base = scene(rng, 200, 20)
    params, y, u, v, c, warm = base
    nan_u = u.copy()
    nan_u[3] = np.nan
    bad_c = c.copy()
    bad_c[0] = 1.0
    problems = [
        base,
        (params, y, nan_u, v, c, warm),  # non-finite input
        (params, y, u, v, c, warm[:-1]),  # warm start of the wrong shape
        (params, y, u, v, c, np.full(20, np.inf)),  # non-finite warm start
        (params, y, u, v, c, np.full(20, 1e200)),  # finite warm start, non-finite residual
        (params, y, u, v, bad_c, warm),
        ("not params", y, u, v, c, warm),
        scene(rng, 100, 10, hindrance_exponent=2.0),
        base,
    ]
    batch = solve_fluid_batch(problems, return_exceptions=True)
    assert_scalar_identical(problems, batch)
    assert [isinstance(r, ValueError) for r in batch] == [False] + [True] * 6 + [False, False]
    with pytest.raises(ValueError, match="particle_u"):
        solve_fluid_batch(problems)


def test_no_driving_force_and_clear_water():
    """Slope 0 without grains is U = 0 without iterating; clear water is solved by the initial profile."""
    rng = np.random.default_rng(7)
    flat = make_params(layer_count=12, slope=0.0)
    problems = [(flat, [], [], [], np.zeros(12), None), (flat, [], [], [], np.zeros(12), np.ones(12)),
                (make_params(layer_count=30), [], [], [], np.zeros(30), None), scene(rng, 100, 15)]
    batch = solve_fluid_batch(problems)
    assert_scalar_identical(problems, batch)
    assert batch[0].message == batch[1].message == "no driving force: U = 0 exactly"


def test_source_and_order_independence():
    """A seventh item is the source term; the same scene gives the same bits in any batch."""
    rng = np.random.default_rng(8)
    problems = [scene(rng, 150 * k, 10 + 7 * k, law) for k, law in enumerate(DRAG_LAWS * 2)]
    problems[1] = problems[1] + (np.linspace(-50.0, 80.0, problems[1][0].layer_count),)
    forward = solve_fluid_batch(problems)
    assert_scalar_identical(problems, forward)
    backward = solve_fluid_batch(problems[::-1])[::-1]
    for a, b in zip(forward, backward):
        assert np.array_equal(bits(a.velocity), bits(b.velocity)) and a.residual_history == b.residual_history


def _random_blocks(rng, sizes):
    blocks = []
    for size in sizes:
        bands = rng.uniform(-1.0, 1.0, (3, size))
        bands[1] += np.where(rng.uniform(size=size) < 0.5, 2.5, -2.5) * rng.uniform(0.1, 1.0, size)
        bands[0, 0] = bands[2, -1] = 0.0
        blocks.append((bands, rng.uniform(-1.0, 1.0, size)))
    return blocks


def test_solve_blocks_is_each_block_alone():
    """One solve_banded over the block-diagonal system gives each block's own solve; a NaN block, a singular
    block and a block that overflows get their own error or result without touching the others."""
    rng = np.random.default_rng(9)
    sizes = [1, 5, 2, 40, 3, 1, 17, 8, 8, 30]
    blocks = _random_blocks(rng, sizes)
    blocks[2][0][1, 1] = np.nan  # non-finite entry
    blocks[4][0][:, :] = 0.0  # singular (zero pivot)
    blocks[6][1][:] = 1e308  # finite inputs, the solution overflows
    blocks[6][0][1, :] = 1e-10
    bands = np.concatenate([b for b, _ in blocks], axis=1)
    rhs = np.concatenate([r for _, r in blocks])
    starts = np.cumsum(sizes) - sizes
    x, errors = solve_blocks(bands, rhs, starts, sizes)
    for k, ((a, b), start, size) in enumerate(zip(blocks, starts, sizes)):
        try:
            want = scipy.linalg.solve_banded((1, 1), a, b)
        except (np.linalg.LinAlgError, ValueError) as error:
            assert type(errors[k]) is type(error) and str(errors[k]) == str(error)
            continue
        assert k not in errors
        assert np.array_equal(bits(want), bits(x[start:start + size])), k
    assert set(errors) == {2, 4}
    assert not np.all(np.isfinite(x[starts[6]:starts[6] + sizes[6]]))
    # a subset of the blocks, in place in the global arrays
    chosen = np.array([1, 3, 7, 9])
    x, errors = solve_blocks(bands, rhs, starts[chosen], np.array(sizes)[chosen])
    offset = 0
    for k in chosen:
        want = scipy.linalg.solve_banded((1, 1), *blocks[k])
        assert np.array_equal(bits(want), bits(x[offset:offset + sizes[k]]))
        offset += sizes[k]


def draw_problems(data) -> list:
    """Hypothesis: a random batch of 1-6 scenes (drag law, above_surface, options, hindrance, iteration limits,
    sizes, grain counts, starts, grain speeds)."""
    drag_law = data.draw(st.sampled_from(DRAG_LAWS))
    above_surface = data.draw(st.sampled_from(["dry", "submerged"]))
    seed = data.draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    problems = []
    for _ in range(data.draw(st.integers(1, 6))):
        options = dict(data.draw(st.sampled_from(OPTIONS)))
        options["hindrance_exponent"] = data.draw(st.sampled_from([0.0, 1.5, options.get("hindrance_exponent", 0.0)]))
        if data.draw(st.booleans()):
            options["max_iterations"] = data.draw(st.integers(1, 4))
        problems.append(scene(rng, data.draw(st.integers(0, 400)), data.draw(st.integers(1, 45)), drag_law,
                              above_surface, data.draw(st.sampled_from(["none", "zero", "good", "rough"])),
                              speed=data.draw(st.sampled_from([0.0, 0.4])), **options))
    return problems


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_random_batches(data):
    """Hypothesis: random batches of scenes (options, sizes, grains, starts) match their scalar solves."""
    problems = draw_problems(data)
    raise_on_failure = data.draw(st.booleans())
    batch = solve_fluid_batch(problems, raise_on_failure=raise_on_failure, return_exceptions=True)
    assert_scalar_identical(problems, batch, raise_on_failure)

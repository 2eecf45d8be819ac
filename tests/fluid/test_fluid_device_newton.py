"""The fluid solve with its Newton loop on a Warp device (warpflow/fluid/device_newton.py) against the host solve.

Tolerances: the device evaluates the host's algebra in the same association
but sums the grains' drag in another order, contracts multiply-adds on CUDA
and reduces R.delta in layer order (BLAS' dot blocks it), so an evaluation
differs by round-off (~1e-16 relative, measured); a converged profile then
differs by at most what the Newton tolerance lets move, bounded here by
1e-10 of max |U| (as the grain pass's tests).  The Newton step counts, the
accepted step lengths (binary fractions of the bisection) and the failure
words are exact; the numbers in the messages are those round-off numbers.
What must be exact: a scene alone and in any batch, on one device, and the
tridiagonal elimination's pivots and singular cases (LAPACK dgtsv's).
"""

import numpy as np
import pytest
import scipy.linalg
import warp as wp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from fluid_cases import make_params
from test_fluid_batched import OPTIONS, draw_problems, scene

import warpflow.fluid.device_grains as device_grains
import warpflow.fluid.device_newton as device_newton
from warpflow.derived import DRAG_LAWS
from warpflow.fluid.batched import solve_fluid_batch
from warpflow.fluid.solver import FluidConvergenceError, solve_fluid
from warpflow.kernels import fluid_residual as layout

from conftest import requires_cuda

ARRAYS = ("velocity", "fluid_stress", "particle_stress", "drag_reaction", "wall_stress")


@pytest.fixture
def newton(monkeypatch):
    """GRAIN_PASS = "newton": every solve given a device runs its Newton loop there (the CPU device included)."""
    monkeypatch.setattr(device_grains, "GRAIN_PASS", "newton")


def _words(message: str) -> str:
    """A message without its numbers (those differ by round-off between the paths)."""
    return "".join(ch for ch in message if not (ch.isdigit() or ch in ".e+-")).replace("  ", " ")


def _close(a, b, rtol=1e-10):
    if a is None or b is None:
        return a is None and b is None
    scale = max(float(np.max(np.abs(a))) if a.size else 0.0, 1e-300)
    return a.shape == b.shape and (not a.size or float(np.max(np.abs(a - b))) / scale <= rtol)


def assert_like_host(problems, got, raise_on_failure=True):
    """Each result is the host solve's (or its exception) up to round-off: arrays within 1e-10, the same Newton steps
    and step lengths, the same words."""
    for k, (problem, result) in enumerate(zip(problems, got)):
        try:
            want = solve_fluid(*problem, raise_on_failure=raise_on_failure)
        except (ValueError, FluidConvergenceError) as error:
            assert type(result) is type(error) and _words(str(result)) == _words(str(error)), (k, error, result)
            continue
        assert not isinstance(result, Exception), (k, result)
        for name in ARRAYS:
            assert _close(getattr(want, name), getattr(result, name)), (k, name)
            if getattr(result, name) is not None:
                assert not getattr(result, name).flags.writeable
        assert want.iterations == result.iterations and want.step_lengths == result.step_lengths, k
        assert want.converged == result.converged and _words(want.message) == _words(result.message), k
        assert len(want.residual_history) == len(result.residual_history)
        assert want.residual_scale == pytest.approx(result.residual_scale, rel=1e-14)


@pytest.mark.parametrize("above_surface", ["dry", "submerged"])
@pytest.mark.parametrize("drag_law", DRAG_LAWS)
def test_every_option_in_one_batch(drag_law, above_surface, newton):
    """Scenes that differ in every option (mixing lengths, viscous stress, the four side-wall laws), size (1 to 64
    layers), grain count and warm start, in one launch: each is the host solve."""
    rng = np.random.default_rng(DRAG_LAWS.index(drag_law) + 10 * (above_surface == "dry"))
    sizes, counts, warms = [1, 2, 3, 17, 40, 64], [0, 1, 30, 250, 600], ["none", "zero", "good", "rough"]
    problems = [scene(rng, counts[k % len(counts)], sizes[k % len(sizes)], drag_law, above_surface,
                      warms[k % len(warms)], **options) for k, options in enumerate(OPTIONS)]
    got = solve_fluid_batch(problems, device="cpu")
    assert_like_host(problems, got)
    assert sum(r.iterations for r in got) > len(got)


def test_poor_starts_bisect(newton):
    """Grains at rest in the lower part from U = 0: the line search bisects on the device as on the host."""
    rng = np.random.default_rng(3)
    problems = [scene(rng, 800, 25 + 5 * k, law, warm="zero", low=0.0, high=0.6, speed=0.0)
                for k, law in enumerate(["constant", "dallavalle", "schiller_naumann"] * 2)]
    got = solve_fluid_batch(problems, device="cpu")
    assert_like_host(problems, got)
    assert any(min(r.step_lengths) < 1.0 for r in got)


@pytest.mark.parametrize("raise_on_failure", [True, False])
def test_failures_and_bad_inputs(raise_on_failure, newton):
    """The iteration limit (error, or the unconverged iterate), a non-finite or misshapen warm start, a warm start
    with a non-finite residual, no driving force: each scene's own result, the others solved."""
    rng = np.random.default_rng(5)
    base = scene(rng, 300, 30)
    params, y, u, v, c, warm = base
    failing = scene(rng, 800, 30, warm="zero", low=0.0, high=0.6, speed=0.0, max_iterations=1, tolerance=1e-14)
    flat = make_params(layer_count=12, slope=0.0)
    problems = [base, failing, (params, y, u, v, c, warm[:-1]), (params, y, u, v, c, np.full(30, np.inf)),
                (params, y, u, v, c, np.full(30, 1e200)), (flat, [], [], [], np.zeros(12), np.ones(12)),
                (make_params(layer_count=30), [], [], [], np.zeros(30), None), base]
    got = solve_fluid_batch(problems, raise_on_failure=raise_on_failure, return_exceptions=True, device="cpu")
    assert_like_host(problems, got, raise_on_failure)
    assert [type(r).__name__ for r in got[2:5]] == ["ValueError"] * 3
    assert got[5].message == "no driving force: U = 0 exactly" and not got[5].velocity.any()
    if raise_on_failure:
        assert isinstance(got[1], FluidConvergenceError) and "max_iterations = 1" in str(got[1])
    else:
        assert not got[1].converged and "max_iterations = 1" in got[1].message


def test_a_scene_alone_is_its_slot_of_any_batch(newton):
    """solve_fluid(..., device=) of each scene (a single run's solve) is its slot of the batch bit for bit, in
    either order: every array, the residual history, the step lengths, the message."""
    rng = np.random.default_rng(9)
    problems = [scene(rng, [40, 300, 700][k % 3], 10 + 7 * k, "schiller_naumann", "dry",
                      ["good", "zero", "rough"][k % 3], **OPTIONS[k]) for k in range(7)]
    batch = solve_fluid_batch(problems, device="cpu")
    backwards = solve_fluid_batch(problems[::-1], device="cpu")[::-1]
    for k, problem in enumerate(problems):
        alone = solve_fluid(*problem, device="cpu")
        for other in (batch[k], backwards[k]):
            for name in ARRAYS:
                a, b = getattr(alone, name), getattr(other, name)
                assert (a is None) == (b is None) and (a is None or a.tobytes() == b.tobytes()), (k, name)
            for name in ("iterations", "residual_history", "step_lengths", "message"):
                assert getattr(alone, name) == getattr(other, name), (k, name)


def test_reused_state_leaves_nothing_behind(newton):
    """The pooled Newton state of a batch of the same sizes solved before (an ensemble's updates) gives the numbers
    of a fresh one."""
    rng = np.random.default_rng(13)
    problems = [scene(rng, 300, 20, warm="good"), scene(rng, 500, 25, warm="none", viscous_stress=True)]
    device_newton.clear_pool()
    first = solve_fluid_batch(problems, device="cpu")
    other = [scene(rng, 300, 20, warm="rough"), scene(rng, 500, 25, warm="zero", viscous_stress=True)]
    solve_fluid_batch(other, device="cpu")
    again = solve_fluid_batch(problems, device="cpu")
    assert device_newton._POOL
    for a, b in zip(first, again):
        assert a.velocity.tobytes() == b.velocity.tobytes() and a.residual_history == b.residual_history


@settings(max_examples=20, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_batches(newton, data):
    """Hypothesis: the batched host solve's random batches (options, hindrance, sizes, grain counts, starts,
    iteration limits; raise or not) give the host solve's results."""
    problems = draw_problems(data)
    raise_on_failure = data.draw(st.booleans())
    got = solve_fluid_batch(problems, raise_on_failure=raise_on_failure, return_exceptions=True, device="cpu")
    assert_like_host(problems, got, raise_on_failure)


def test_the_rounds_are_bounded(newton, monkeypatch):
    """The kernel's guard: a scene past its bound of rounds (here forced down to 4; by design it cannot be reached)
    ends with an error that says so, at its last iterate; the other scenes are solved."""
    rng = np.random.default_rng(41)
    problems = [scene(rng, 300, 20, warm="rough"), scene(rng, 300, 20, warm="good")]
    host = [solve_fluid(*p) for p in problems]
    assert all(h.iterations >= 1 for h in host) and device_newton.round_limit(problems[0][0]) == 3 + 50 * 201 + 1
    monkeypatch.setattr(device_newton, "round_limit", lambda params: 4 if params is problems[0][0] else 10_000)
    got = solve_fluid_batch(problems, return_exceptions=True, device="cpu")
    assert isinstance(got[0], FluidConvergenceError) and "ran past its bound of 4 rounds" in str(got[0])
    assert got[1].converged and got[1].iterations == host[1].iterations
    unraised = solve_fluid_batch(problems[:1], raise_on_failure=False, device="cpu")[0]
    assert not unraised.converged and np.all(np.isfinite(unraised.velocity))


@wp.kernel
def _wall_terms(velocity: wp.array(dtype=wp.float64), law: int, scene_f: wp.array2d(dtype=wp.float64),
                out: wp.array2d(dtype=wp.float64)):
    i = wp.tid()
    tau, slope = layout.wall_terms(velocity[i], law, 0, scene_f)
    out[0, i] = tau
    out[1, i] = slope


@pytest.mark.parametrize("law", ["laminar", "smooth", "yade_natural_log"])
def test_the_wall_laws_are_the_hosts(law):
    """kernels.fluid_residual.wall_terms against warpflow.fluid.walls.wall_shear_stress (tau_w and its derivative)
    over U of both signs from rest through the laminar-turbulent crossover and YADE's frozen range (Re < 5) to
    Re ~ 1e5, within 1e-13 (the same formulas; pow, log and the seven Newton steps of YADE's root may round
    differently in the compiled code)."""
    from warpflow.fluid.walls import DEAN_COEFFICIENT, wall_shear_stress

    width, density, nu = 0.0065, 1000.0, 1.0e-6
    speeds = np.concatenate([[0.0], np.geomspace(1e-7, 20.0, 400)])
    velocity = np.concatenate([-speeds[::-1], speeds])
    table = np.zeros((1, layout.SCENE_FLOATS))
    factor = 0.5 * DEAN_COEFFICIENT * density * (width / nu) ** -0.25
    table[0, layout.LAM_SLOPE] = 6.0 * density * nu / width
    table[0, layout.SMOOTH_FACTOR], table[0, layout.SMOOTH_SLOPE] = factor, 1.75 * factor
    table[0, layout.WIDTH_OVER_NU], table[0, layout.DENSITY] = width / nu, density
    out = wp.zeros((2, velocity.size), dtype=wp.float64, device="cpu")
    code = {"laminar": 1, "smooth": 2, "yade_natural_log": 3}[law]
    wp.launch(_wall_terms, dim=velocity.size, device="cpu", inputs=[
        wp.array(velocity, dtype=wp.float64, device="cpu"), code, wp.array(table, dtype=wp.float64, device="cpu"), out])
    tau, slope = out.numpy()
    want_tau, want_slope = wall_shear_stress(velocity, law, width, density, nu)
    for got, want in ((tau, want_tau), (slope, want_slope)):
        assert np.all(np.abs(got - want) <= 1e-13 * np.maximum(np.abs(want), 1e-300)), law
    reynolds = speeds * width / nu
    assert reynolds[1] < 5.0 < 894.0 < reynolds[-1]  # the frozen range and the crossover are inside


@wp.kernel
def _solve_systems(scene_i: wp.array2d(dtype=wp.int32), work: wp.array2d(dtype=wp.float64),
                   info: wp.array(dtype=wp.int32)):
    s = wp.tid()
    info[s] = layout.tridiagonal_solve(work, scene_i[s, 0], scene_i[s, 2])


def test_the_tridiagonal_solve_is_lapacks():
    """kernels.fluid_residual.tridiagonal_solve against scipy's dgtsv on symmetric systems that need row interchanges
    (weak diagonals), diagonally dominant ones, 1 to 3 unknowns and exactly singular ones: the same INFO, the
    solutions within 1e-12 of scipy's (the same elimination; the compiler may contract its multiply-adds)."""
    rng = np.random.default_rng(21)
    systems = []
    for size in (1, 2, 3, 5, 40, 200):
        for weak in (0.0, 3.0):
            off = rng.uniform(-2.0, 2.0, size - 1)
            diagonal = rng.uniform(-1.0, 1.0, size) * (weak or 1.0) + (0.0 if weak else 5.0 * np.sign(rng.normal()))
            systems.append((diagonal, off, rng.normal(size=size)))
    singular = np.array([1.0, 2.0, 1.0]), np.array([1.0, 1.0]), np.ones(3)  # det 0, the third pivot exactly 0: INFO 3
    zero_pivot = np.array([0.0, 2.0, 3.0]), np.array([0.0, 1.0]), np.ones(3)  # d_1 = dl_1 = 0: INFO 1
    systems += [singular, zero_pivot]
    sizes = np.array([d.size for d, _, _ in systems])
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    work = np.zeros((layout.LAYER_ROWS, sizes.sum()))
    for (d, off, rhs), start in zip(systems, offsets):
        work[layout.DIAG, start:start + d.size] = d
        work[layout.OFF, start:start + d.size - 1] = off
        work[layout.R, start:start + d.size] = -rhs
    table = np.zeros((len(systems), 3), dtype=np.int32)
    table[:, 0], table[:, 2] = offsets, sizes
    device_work = wp.array(work, dtype=wp.float64, device="cpu")
    info = wp.zeros(len(systems), dtype=wp.int32, device="cpu")
    wp.launch(_solve_systems, dim=len(systems), inputs=[wp.array(table, dtype=wp.int32, device="cpu"), device_work,
                                                        info], device="cpu")
    solved, info = device_work.numpy()[layout.DELTA], info.numpy()
    for k, ((d, off, rhs), start) in enumerate(zip(systems, offsets)):
        if d.size == 1:
            want, want_info = rhs / d, 0
        else:
            _, _, _, want, want_info = scipy.linalg.lapack.dgtsv(off, d, off, rhs)
        assert info[k] == want_info, k
        if want_info == 0:
            got = solved[start:start + d.size]
            assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want)), k
            with np.errstate(all="ignore"):
                banded = np.zeros((3, d.size))
                banded[0, 1:], banded[1], banded[2, :-1] = off, d, off
                assert np.allclose(got, scipy.linalg.solve_banded((1, 1), banded, rhs), rtol=1e-9)
    assert list(info[-2:]) == [3, 1]
    interchanged = [k for k, (d, off, _) in enumerate(systems) if d.size > 1 and np.any(np.abs(d[:-1]) < np.abs(off))]
    assert interchanged  # the pivoting branch ran


def test_the_pass_policy(monkeypatch):
    """None: the whole solve on a CUDA device, the host for a CPU run; "device": the grains only; "newton": both."""
    assert not device_grains.newton_on_device("cpu") and device_grains.grain_device("cpu") is None
    monkeypatch.setattr(device_grains, "GRAIN_PASS", "device")
    assert device_grains.grain_device("cpu") is not None and not device_grains.newton_on_device("cpu")
    monkeypatch.setattr(device_grains, "GRAIN_PASS", "newton")
    assert device_grains.grain_device("cpu") is not None and device_grains.newton_on_device("cpu")
    monkeypatch.setattr(device_grains, "GRAIN_PASS", "all")
    with pytest.raises(ValueError, match="GRAIN_PASS: None, 'host', 'device' or 'newton', got 'all'"):
        device_grains.newton_on_device("cpu")


@requires_cuda
def test_cuda_matches_the_cpu_device_and_its_own_batches():
    """On CUDA (the default there): the CPU device's numbers within 1e-12 with the same steps, and a scene alone
    is its slot of the batch bit for bit."""
    assert device_grains.newton_on_device("cuda:0")
    rng = np.random.default_rng(31)
    problems = [scene(rng, [40, 300, 700][k % 3], 10 + 7 * k, "dallavalle", "dry", ["good", "zero", "rough"][k % 3],
                      **OPTIONS[k]) for k in range(len(OPTIONS))]
    cuda = solve_fluid_batch(problems, device="cuda:0")
    device_grains.GRAIN_PASS = "newton"
    try:
        cpu = solve_fluid_batch(problems, device="cpu")
    finally:
        device_grains.GRAIN_PASS = None
    for k, (a, b) in enumerate(zip(cpu, cuda)):
        assert a.iterations == b.iterations and a.step_lengths == b.step_lengths, k
        for name in ARRAYS:
            assert _close(getattr(a, name), getattr(b, name), 1e-12), (k, name)
        alone = solve_fluid(*problems[k], device="cuda:0")
        assert alone.velocity.tobytes() == b.velocity.tobytes() and alone.residual_history == b.residual_history

"""The CPU team's native pieces (warpflow/kernels/team.py): the spin barrier and the shared counters under
stress, with more members than cores too (the yield path); the hand-over of chunks to parked members at any
host pause; a team that recovers from a member that cannot launch; the shares (warpflow/stepper.py CpuTeam)."""

import threading
import time

import numpy as np
import pytest
import warp as wp

from warpflow.kernels.team import STRIDE, shared_add, shared_min, team_barrier
from warpflow.model import init_warp
from warpflow.stepper import CpuTeam, _os_function

init_warp()


@wp.kernel(enable_backward=False)
def _phases(arrive: wp.array(dtype=wp.int64), data: wp.array(dtype=wp.int64), width: int, member: int, members: int,
            phases: int, yield_fn: wp.uint64, sleep_fn: wp.uint64, wrong: wp.array(dtype=wp.int64)):
    """Each phase: write my block with the phase number, barrier, check every member's block, barrier."""
    epoch = arrive[member * STRIDE]
    bad = wp.int64(0)
    for k in range(phases):
        for i in range(member * width, (member + 1) * width):
            data[i] = wp.int64(k)
        team_barrier(arrive, member, members, epoch + wp.int64(2 * k + 1), yield_fn, sleep_fn)
        for i in range(members * width):
            if data[i] != wp.int64(k):
                bad += wp.int64(1)
        team_barrier(arrive, member, members, epoch + wp.int64(2 * k + 2), yield_fn, sleep_fn)
    wrong[member] = wrong[member] + bad


@wp.kernel(enable_backward=False)
def _counters(counter: wp.array(dtype=wp.int32), low: wp.array(dtype=wp.int32), member: int, repeats: int):
    for k in range(repeats):
        shared_add(counter, 0, 1)
        shared_min(low, 0, 1000000000 - (k * 7 + member))


def _run_members(launches):
    threads = [threading.Thread(target=launch.launch) for launch in launches[1:]]
    for t in threads:
        t.start()
    launches[0].launch()
    for t in threads:
        t.join()


@pytest.mark.parametrize("members, phases", [(2, 20000), (3, 3000)])
def test_the_barrier_orders_every_members_writes_before_the_others_reads(members, phases):
    """2 members (one per core) and 3 (more than the 2 cores: members wait descheduled, the yield path);
    run twice, so that the second run starts from the arrival counts the first left."""
    width = 16  # 128 bytes a member: its writes share no cache line with the next member's
    arrive = wp.zeros(members * STRIDE, dtype=wp.int64, device="cpu")
    data = wp.zeros(members * width, dtype=wp.int64, device="cpu")
    wrong = wp.zeros(members, dtype=wp.int64, device="cpu")
    yield_fn, sleep_fn = wp.uint64(_os_function("sched_yield")), wp.uint64(_os_function("usleep"))
    launches = [wp.launch(_phases, dim=1, inputs=[arrive, data, width, m, members, phases, yield_fn, sleep_fn, wrong], device="cpu",
                          record_cmd=True)
                for m in range(members)]
    for run in range(2):
        _run_members(launches)
        assert wrong.numpy().tolist() == [0] * members
        assert arrive.numpy()[::STRIDE].tolist() == [2 * phases * (run + 1)] * members


def test_shared_counters_are_atomic_across_threads():
    members, repeats = 2, 200000
    counter = wp.zeros(1, dtype=wp.int32, device="cpu")
    low = wp.array([2**31 - 1], dtype=wp.int32, device="cpu")
    _run_members([wp.launch(_counters, dim=1, inputs=[counter, low, m, repeats], device="cpu", record_cmd=True) for m in range(members)])
    assert int(counter.numpy()[0]) == members * repeats  # a plain read-modify-write loses some of these
    assert int(low.numpy()[0]) == 1000000000 - ((repeats - 1) * 7 + members - 1)


class _Fails:
    def launch(self):
        raise RuntimeError("member cannot launch")


def _team_sim(threads, **numerics):
    from warpflow.scene import DomainSpec, NumericsSpec, ParticleSpec, Scene
    from warpflow.simulation import Simulation

    scene = Scene(domain=DomainSpec(length=0.1, slope=22.0), particles=ParticleSpec(concentration=0.35, depth=0.012),
                  numerics=NumericsSpec(time_step=5e-6, cpu_threads=threads, **numerics))
    return Simulation(scene)


def test_members_park_leave_and_are_recalled_between_chunks_at_any_pause():
    """Host pauses between chunks from none to longer than a member parks (it leaves and is launched again),
    recalls (invalidate) in between: every hand-over (claim against leave) ends in the same numbers."""
    from warpflow.kernels.team import LEFT, PARKED

    one, two = _team_sim(1), _team_sim(2)
    rng = np.random.default_rng(1)
    for k in range(120):
        for sim in (one, two):
            sim.run(steps=20)
        two.stepper.team._settle()  # member 1 parks right after the last barrier
        assert np.isin(two.stepper.team._states[1:], (PARKED, LEFT)).all()
        pause = rng.choice([0.0, 2e-4, 1e-3, 3e-3, 1e-2])
        time.sleep(pause)
        if k % 17 == 0:
            two.stepper.invalidate()
            assert (two.stepper.team._states[1:] == LEFT).all()
    np.testing.assert_array_equal(one.positions(), two.positions())
    np.testing.assert_array_equal(one.spins(), two.spins())


def test_a_ctrl_c_at_any_moment_lets_the_chunk_finish_and_never_hangs(sigint_raises):
    """KeyboardInterrupt at random moments of the team's chunks (in the host's hand-over too): every posted
    chunk is finished by every member once, then the interrupt propagates; the numbers stay one thread's."""
    import _thread

    from warpflow.kernels.team import DONE

    one, two = _team_sim(1), _team_sim(2)
    for sim in (one, two):
        sim.run(steps=40)
    rng = np.random.default_rng(0)
    for _ in range(60):
        timer = threading.Timer(float(rng.uniform(0.0, 0.003)), _thread.interrupt_main)
        try:
            timer.start()
            while True:
                two.stepper.run(two._buffers, 0, 20)
        except KeyboardInterrupt:
            pass
        timer.join()
    for _ in range(int(two.stepper.team._control[DONE]) - 2):  # the chunks after the two of the warm-up
        one.stepper.run(one._buffers, 0, 20)
    np.testing.assert_array_equal(one.positions(), two.positions())
    np.testing.assert_array_equal(one.spins(), two.spins())


class _InterruptedBefore:
    """A recorded post whose launch is interrupted before it posts."""

    def launch(self):
        raise KeyboardInterrupt


def test_an_interruption_before_the_post_leaves_the_next_interrupted_chunk_whole():
    """A Ctrl-C before a chunk is posted, then one after the next chunk is posted but before member 0 runs
    it: that chunk is still finished by every member (the team reads what was posted from its control line;
    a host count one ahead made it skip the chunk, and the members then waited for member 0 for ever)."""
    from warpflow.kernels.team import DONE

    one, two = _team_sim(1), _team_sim(2)
    for sim in (one, two):
        sim.run(steps=40)
    stepper, team = two.stepper, two.stepper.team
    real = stepper._graphs[(20, 0)]
    stepper._graphs[(20, 0)] = _InterruptedBefore()
    with pytest.raises(KeyboardInterrupt):
        stepper.run(two._buffers, 0, 20)
    stepper._graphs[(20, 0)] = real
    wake = team._wake
    calls = []

    def interrupted_wake(job, spare=False):
        wake(job, spare)
        if not calls:
            calls.append(1)
            raise KeyboardInterrupt

    team._wake = interrupted_wake
    with pytest.raises(KeyboardInterrupt):
        stepper.run(two._buffers, 0, 20)
    team._wake = wake
    done = threading.Event()
    runner = threading.Thread(target=lambda: (stepper.run(two._buffers, 0, 20), done.set()), daemon=True)
    runner.start()
    runner.join(timeout=30)
    assert done.is_set(), "the team hangs"
    assert int(team._control[DONE]) == 4  # the warm-up's two chunks, the interrupted one, the last
    for _ in range(2):
        one.stepper.run(one._buffers, 0, 20)
    np.testing.assert_array_equal(one.positions(), two.positions())


@pytest.mark.parametrize("failing", [0, 1])
def test_a_member_that_cannot_launch_lets_the_others_through_and_the_team_recovers(failing):
    sim = _team_sim(2)
    sim.run(steps=40)
    team = sim.stepper.team
    team.recall()  # member 1 back in its thread: the next chunk launches it from Python
    job = sim.stepper._graphs["team"]
    good = job[failing]
    job[failing] = _Fails()
    with pytest.raises(RuntimeError, match="member cannot launch"):
        sim.stepper.run(sim._buffers, 0, 20)  # does not hang: the failing member's line lets the others pass
    assert team.arrive.numpy().tolist() == [0] * (2 * STRIDE)
    job[failing] = good
    for _ in range(3):
        sim.stepper.run(sim._buffers, 0, 20)
    assert team.arrive.numpy()[::STRIDE].tolist() == [66, 66]  # 3 chunks: 2 marking barriers + 20 substeps each


def test_the_shares_follow_the_model_then_the_measured_times():
    team = CpuTeam(2, wp.get_device("cpu"), 1000)
    assert team.edges.numpy().tolist() == [0, 500, 1000]
    weight = np.ones(1000)
    weight[:500] = 3.0  # the first half costs three times as much
    team.share(weight)  # nothing measured yet: the model alone
    assert team.edges.numpy().tolist() == [0, 336, 1000]  # 1000 / 3 on a multiple of 8
    team.edges.numpy()[1] = 500
    # uniform model, but member 0's half took twice as long (the median: one preempted chunk does not count)
    team._samples.extend([np.array([2.0, 1.0]), np.array([2.0, 9.0]), np.array([2.1, 1.0])])
    team.share(np.ones(1000))
    assert team.edges.numpy().tolist() == [0, 440, 1000]  # halfway from 500 to the balance at 375
    assert len(team._samples) == 0  # each share starts a new measurement
    team._samples.append(np.array([1.0, 1.02]))  # within BALANCED: left as it is
    team.share(np.ones(1000))
    assert team.edges.numpy().tolist() == [0, 440, 1000]
    team.close()
    team.close()  # idempotent


def test_the_snippets_are_valid_cuda_code_too(tmp_path):
    """The team kernel is built only for the CPU, but its snippets keep CUDA branches: NVRTC compiles it
    (needs no GPU; skipped where Warp has no NVRTC)."""
    from warpflow.kernels.substep import make_step_kernel

    kernel = make_step_kernel(wp.float64, team=True, record_collisions=True, slot_major=True)
    try:
        out = wp.compile_aot_module(kernel.module, arch=90, module_dir=tmp_path, use_ptx=True)
    except Exception as error:  # noqa: BLE001 - no NVRTC in this Warp build
        pytest.skip(f"no CUDA compiler: {error}")
    assert out and all(p.suffix == ".ptx" for p in out)


@pytest.mark.parametrize("options", [
    dict(),
    dict(with_fluid=True, drag_law="dallavalle", hindrance=True, turbulent_fluctuations=True, record_forces=True),
    dict(with_fluid=True, drag_law="schiller_naumann", record_collisions=True, flat_wall=True,
         interpolated_contact_timing=True, side_wall_friction=True),
    dict(with_fluid=True, drag_law="dallavalle_linear", batched=True, turbulent_fluctuations=True, record_forces=True,
         record_collisions=True),
], ids=["dry", "wet-forces-walk", "schiller-naumann-collisions-flat-wall-side-walls", "dallavalle-linear-batched"])
def test_the_cuda_substep_kernels_compile(options, tmp_path):
    """The one-thread substep as CUDA builds it (slot-major history), compiled by NVRTC for sm_90 without a GPU:
    the CUDA kernels are not run on this machine, so at least they must compile (skipped without NVRTC)."""
    from warpflow.kernels.substep import make_step_kernel

    kernel = make_step_kernel(wp.float64, slot_major=True, **options)
    try:
        out = wp.compile_aot_module(kernel.module, arch=90, module_dir=tmp_path, use_ptx=True)
    except Exception as error:  # noqa: BLE001 - no NVRTC in this Warp build
        if "nvrtc" in str(error).lower() or "cuda" in str(error).lower() and "not" in str(error).lower():
            pytest.skip(f"no CUDA compiler: {error}")
        raise
    assert out and all(p.suffix == ".ptx" for p in out)

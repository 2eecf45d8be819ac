"""The stepper (warpflow/stepper.py): chunks of substeps as one captured graph per (count, parity), bit-reproducible,
and the CPU team (each member's chunk kernel over its range of particles, a native barrier between substeps),
bit-identical to one thread: dry and coupled, with and without force records, collision events, the flags of
an unstable run, any chunk length; on CUDA the block chunk of a small scene (and of an ensemble) against a launch per substep.
The barrier and the atomics themselves: tests/kernels/test_kernels_team.py."""

import numpy as np
import pytest
import warp as wp

from conftest import requires_cuda
from warpflow.scene import DomainSpec, FluidSpec, NumericsSpec, ParticleSpec, Scene
from warpflow.simulation import RunStatus, Simulation
from warpflow.stepper import BALANCE_EVERY


def test_repeat_runs_are_bit_identical(device):
    scene = Scene(domain=DomainSpec(length=0.05, slope=20.0), particles=ParticleSpec(concentration=0.3, depth=0.008))
    runs = []
    for _ in range(2):
        sim = Simulation(scene, device=device)
        sim.run(steps=1500)
        runs.append((sim.positions(), sim.velocities(), sim.spins()))
    for a, b in zip(*runs):
        assert np.array_equal(a, b)


def test_graph_chunks_match_single_steps(device):
    """One chunk of 20 captured substeps gives the same numbers as 20 chunks of one."""
    base = Scene(domain=DomainSpec(length=0.05, slope=20.0), particles=ParticleSpec(concentration=0.3, depth=0.008))
    out = []
    for chunk in (1, 20):
        scene = base.replace(numerics={"chunk_steps": chunk, "device": device})
        sim = Simulation(scene)
        sim.run(steps=400)
        out.append(sim.positions())
    # the rebuild points may differ by the soft threshold, which changes no force: same to rounding
    assert np.allclose(out[0], out[1], rtol=0, atol=1e-12)


TEAM = "numerics.cpu_threads is a team of CPU threads (one thread per substep on CUDA)"


def _team_run(scene, threads, steps, device):
    sim = Simulation(scene.replace(numerics={"cpu_threads": threads, "device": device}))
    assert (sim.stepper.team is not None) == (threads == 2)
    result = sim.run(steps=steps, raise_on_failure=False)
    out = {"positions": sim.positions(), "velocities": sim.velocities(), "spins": sim.spins(),
           "contact_count": sim.state.contact_count.numpy(), "history": sim.state.history.numpy(), "flags": sim.records.flags.numpy(),
           "images": sim.records.images.numpy(), "status": result.status, "message": result.message, "steps": result.steps,
           "rebuilds": sim.counters["rebuilds"], "contacts": sim.contacts()}
    if scene.output.forces:
        out["force_sums"] = sim.take_force_sums()
        out["stress_sums"] = sim.records.take_contact_stress_sums()
    if scene.output.collisions:
        out["events"] = sim.take_collision_events().tobytes()
    if scene.fluid is not None:
        out["fluid"] = sim.fluid.velocity
    return out, sim


def _assert_same(one, two):
    assert one.keys() == two.keys()
    for key in one:
        if isinstance(one[key], np.ndarray):
            assert np.array_equal(one[key], two[key]), key
        else:
            assert one[key] == two[key], key


# released from a lattice at dt = 5e-6 s: 5000 substeps give contacts, collisions and a dozen rebuilds
DRY = Scene(domain=DomainSpec(length=0.2, slope=22.0), particles=ParticleSpec(concentration=0.35, depth=0.012),
            numerics=NumericsSpec(time_step=5e-6))
WET = Scene(domain=DomainSpec(length=0.2, slope=12.0), particles=ParticleSpec(concentration=0.35, depth=0.01),
            fluid=FluidSpec(depth=0.02, layer_count=24, update_interval=40, hindrance_exponent=1.0), numerics=NumericsSpec(time_step=5e-6))


@pytest.mark.cpu_only(TEAM)
@pytest.mark.parametrize("scene", ["dry", "dry+forces", "wet", "wet+forces", "flat+collisions+forces", "wet+forces+side_walls"])
def test_two_cpu_threads_give_bit_identical_results(scene, device):
    """A team of two (each member's chunk kernel over its share of the particles, a native barrier
    between substeps) against one thread: state, history, flags, records, events, the fluid."""
    base = {"dry": DRY, "wet": WET, "flat": DRY.replace(domain={"length": 0.1}, bed={"placement": "flat"})}[scene.split("+")[0]]
    base = base.replace(output={"forces": "+forces" in scene, "collisions": "+collisions" in scene})
    if "+side_walls" in scene:
        base = base.replace(contact={"side_wall_friction_coefficient": 0.4, "side_wall_load_fraction": 0.08})
    assert len(base.particle_positions()) > 128
    one, _ = _team_run(base, 1, 5000, device)
    two, sim = _team_run(base, 2, 5000, device)
    _assert_same(one, two)
    assert one["rebuilds"] > 5 and one["contacts"] and sim.stepper._chunks > 5 * BALANCE_EVERY  # shares redrawn a few times
    edges = sim.stepper.team.edges.numpy()
    assert edges[0] == 0 and edges[-1] == sim.model.mobile_count and np.all(np.diff(edges) > 0) and edges[1] % 8 == 0
    if "+collisions" in scene:
        assert len(one["events"]) > 1000  # bytes: dozens of events


@pytest.mark.cpu_only(TEAM)
@pytest.mark.parametrize("chunk_steps", [1, 7, 500])
def test_a_team_matches_one_thread_at_any_chunk_length(chunk_steps, device):
    """One substep a chunk (a handoff per substep), odd chunks (the buffers' parity alternates) and
    long chunks (500 barriers in one launch)."""
    scene = DRY.replace(domain={"length": 0.1}, numerics={"chunk_steps": chunk_steps}, output={"forces": True})
    one, _ = _team_run(scene, 1, 3000, device)
    two, _ = _team_run(scene, 2, 3000, device)
    _assert_same(one, two)


@pytest.mark.cpu_only(TEAM)
def test_a_team_stops_an_unstable_run_with_the_same_diagnosis(device):
    """The flags (count, lowest particle, lowest step) are shared counters of the team: the same stop."""
    limit = Scene().contact_scales.stability_limit
    scene = Scene(domain=DomainSpec(length=0.03, slope=0.0), particles=ParticleSpec(concentration=0.55, depth=0.01),
                  numerics=NumericsSpec(time_step=0.9 * limit, chunk_steps=10))
    one, _ = _team_run(scene, 1, 200000, device)
    two, _ = _team_run(scene, 2, 200000, device)
    assert one["status"] is RunStatus.UNSTABLE
    one["positions"] = two["positions"] = None  # non-finite
    for key in ("velocities", "spins", "history"):
        one[key] = two[key] = None
    _assert_same(one, two)


@requires_cuda
@pytest.mark.parametrize("shape", [(1024, 1), (128, 0), (32, 0)], ids=["one-block", "blocks-of-128", "blocks-of-32"])
@pytest.mark.parametrize("scene", ["dry", "wet+forces", "flat+collisions+forces", "wet+side_walls"])
def test_block_chunks_match_a_launch_per_substep_on_cuda(scene, shape, monkeypatch):
    """CUDA, a scene of <= BLOCK_CHUNK_MAX_PARTICLES: all the chunk's substeps in one launch of resident blocks
    (one block: __syncthreads; several: the grid barrier) give the bits of one launch per substep: state,
    history, records, events."""
    import warpflow.stepper as stepper_module

    base = {"dry": DRY, "wet": WET, "flat": DRY.replace(bed={"placement": "flat"})}[scene.split("+")[0]]
    base = base.replace(domain={"length": 0.5}, output={"forces": "+forces" in scene, "collisions": "+collisions" in scene})
    if "+side_walls" in scene:
        base = base.replace(contact={"side_wall_friction_coefficient": 0.4, "side_wall_load_fraction": 0.08})
    monkeypatch.setattr(stepper_module, "BLOCK_CHUNK_MAX_PARTICLES", 1024)
    monkeypatch.setattr(stepper_module, "BLOCK_CHUNK_THREADS", shape[0])
    monkeypatch.setattr(stepper_module, "BLOCK_CHUNK_MAX_BLOCKS", shape[1])
    assert 700 < len(base.particle_positions()) <= stepper_module.BLOCK_CHUNK_MAX_PARTICLES
    block, sim = _team_run(base, 1, 4000, "cuda:0")
    assert sim.stepper.block_chunk and sim.stepper.block_threads % 32 == 0
    assert (sim.stepper.chunk_blocks == 1) == (shape[1] == 1) and sim.stepper.chunk_blocks <= sim.model.device.sm_count
    monkeypatch.setattr(stepper_module, "BLOCK_CHUNK_MAX_PARTICLES", 0)
    launches, sim = _team_run(base, 1, 4000, "cuda:0")
    assert not sim.stepper.block_chunk
    _assert_same(block, launches)
    assert block["rebuilds"] > 3
    if scene.startswith("wet"):  # the lattice still falls through the fluid after 4000 substeps: drag, no contacts
        assert np.any(block["fluid"] != 0.0) and np.abs(block["velocities"]).max() > 0.0
    else:
        assert block["contacts"]


@requires_cuda
@pytest.mark.parametrize("knob, value", [("LAUNCH_BLOCK_DIM", 32), ("CUDA_MAX_REGISTERS", 40)], ids=["block_dim", "register_cap"])
def test_the_launch_knobs_give_the_same_bits_on_cuda(knob, value, monkeypatch):
    """LAUNCH_BLOCK_DIM spreads a launch's threads over more or fewer blocks, CUDA_MAX_REGISTERS moves values
    between registers and spills: neither changes the arithmetic, so the same numbers."""
    import warpflow.stepper as stepper_module

    base = WET.replace(domain={"length": 0.5}, output={"forces": True})
    runs = []
    for setting in (0, value):
        monkeypatch.setattr(stepper_module, knob, setting)
        runs.append(_team_run(base, 1, 3000, "cuda:0")[0])
    _assert_same(*runs)


@requires_cuda
def test_an_ensembles_block_chunks_match_a_launch_per_substep_on_cuda(monkeypatch):
    """CUDA, three coupled scenes in one ensemble: the grid barrier's chunk gives the per-substep launches' bits."""
    import sys
    from pathlib import Path

    import warpflow.stepper as stepper_module
    from warpflow.ensemble import Ensemble

    sys.path.insert(0, str(Path(__file__).resolve().parent / "ensemble"))
    from ensemble_scenes import three_scenes

    states = []
    for limit in (100000, 0):
        monkeypatch.setattr(stepper_module, "BLOCK_CHUNK_MAX_PARTICLES", limit)
        monkeypatch.setattr(stepper_module, "BLOCK_CHUNK_THREADS", 64)
        ens = Ensemble(three_scenes("cuda:0"))
        assert ens.stepper.block_chunk == (limit > 0) and (limit == 0 or ens.stepper.chunk_blocks > 1)
        ens.run(steps=8000)
        states.append({k: getattr(ens.state, k).numpy() for k in ("positions", "velocities", "spins", "history", "contact_count")})
    for key in states[0]:
        np.testing.assert_array_equal(states[0][key], states[1][key])
    assert states[0]["contact_count"].sum() > 0


@pytest.mark.cpu_only(TEAM)
def test_a_team_hands_chunks_to_one_thread_and_back_with_the_same_bits(device, monkeypatch):
    """Every 4th chunk probes the other way, and (margin 1e9) each probe switches: team, one thread, team, ...
    The state, history, records and events stay those of one thread throughout."""
    import warpflow.stepper as stepper_module

    base = DRY.replace(domain={"length": 0.1}, bed={"placement": "flat"}, output={"forces": True, "collisions": True})
    one, _ = _team_run(base, 1, 3000, device)
    monkeypatch.setattr(stepper_module, "PROBE_EVERY", 4)
    monkeypatch.setattr(stepper_module, "SWITCH_MARGIN", 1e9)
    two, sim = _team_run(base, 2, 3000, device)
    _assert_same(one, two)
    assert sim.stepper.switches > 20 and sim.stepper._solo_kernel is not None


def test_the_probe_keeps_the_faster_way():
    """One thread takes over only when 10 % faster than the team (medians), and gives back only when the team is
    10 % faster than it."""
    from warpflow.stepper import solo_is_faster

    assert not solo_is_faster(False, [1.0, 1.0, 9.0], [0.95])
    assert solo_is_faster(False, [1.0, 1.0, 9.0], [0.85])
    assert solo_is_faster(True, [0.95], [1.0, 1.0, 0.1])
    assert not solo_is_faster(True, [0.85], [1.0, 1.0, 0.1])


@pytest.mark.parametrize("units, sm_count, threads, max_blocks, expected", [
    (1000, 132, 128, 0, (8, 128)),     # one particle a thread, 8 resident blocks
    (1000, 132, 128, 1, (1, 1024)),    # one block: up to 1024 threads
    (45469, 132, 128, 0, (132, 352)),  # an ensemble larger than the SMs x threads: more threads a block, a loop
    (10, 132, 128, 0, (1, 32)),        # at least a warp
    (200000, 4, 128, 0, (4, 1024)),    # capped at 1024 threads: each loops over its blocks
    (5, 0, 128, 0, (1, 32)),           # no SM count (the CPU): one block
])
def test_block_chunk_shape(units, sm_count, threads, max_blocks, expected):
    from warpflow.stepper import block_chunk_shape

    blocks, per_block = block_chunk_shape(units, sm_count, threads, max_blocks)
    assert (blocks, per_block) == expected
    assert blocks * per_block >= units or per_block == 1024 and blocks <= max(1, max_blocks or sm_count)


@pytest.mark.parametrize("device, scalar, mobile, setting, expected", [
    ("cuda", "float64", 1000, None, 0),          # one wave: uncapped (the cap loses 3-4 % there)
    ("cuda", "float64", 45469, None, 0),         # the 64-scene ensemble: still one wave of 132 x 512
    ("cuda", "float64", 132 * 512, None, 0),     # exactly the SMs' uncapped threads
    ("cuda", "float64", 132 * 512 + 1, None, 80),  # more than one wave: the cap
    ("cuda", "float64", 4_000_000, None, 80),
    ("cuda", "float32", 4_000_000, None, 0),     # float32 under a cap: not measured, left alone
    ("cuda", "float64", 4_000_000, 0, 0),        # 0: never
    ("cuda", "float64", 1000, 64, 64),           # N: always
    ("cpu", "float64", 4_000_000, 64, 0),        # the CPU has no registers to cap
])
@pytest.mark.parametrize("batched", [False, True], ids=["scene", "ensemble"])
def test_register_cap(device, scalar, mobile, setting, expected, batched, monkeypatch):
    """The CUDA register cap of the launch per substep: by default only where the uncapped launch needs more than
    one wave (warpflow.stepper.register_cap; the thresholds measured on an H100, benchmarks/RESULTS.md)."""
    from types import SimpleNamespace

    import warpflow.stepper as stepper_module

    monkeypatch.setattr(stepper_module, "CUDA_MAX_REGISTERS", setting)
    model = SimpleNamespace(device=SimpleNamespace(is_cuda=device == "cuda", sm_count=132 if device == "cuda" else 0),
                            scalar=getattr(wp, scalar), mobile_count=mobile)
    # an ensemble's batched kernel is capped only when asked to (CUDA_MAX_REGISTERS = N)
    assert stepper_module.register_cap(model, batched) == (expected if not batched or setting else 0)

"""The block chunk kernel (kernels/block.py) on the CPU: one thread (one block of block_dim = 1) runs every
particle of every substep of the chunk, the barrier a no-op, so the chunk's substep loop, its buffer parity and
its per-substep arguments are checked against one launch per substep, bit for bit, without a GPU (one scene and
a batched ensemble).  What only CUDA can check (the grid barrier between blocks) is tests/test_stepper.py's
CUDA case; that the barrier compiles for CUDA is checked here with NVRTC where Warp has it."""

import numpy as np
import pytest
import warp as wp

from warpflow.kernels.substep import make_step_kernel
from warpflow.scene import DomainSpec, FluidSpec, NumericsSpec, OutputSpec, ParticleSpec, Scene
from warpflow.simulation import Simulation

WET = Scene(domain=DomainSpec(length=0.1, slope=12.0), particles=ParticleSpec(concentration=0.35, depth=0.01),
            fluid=FluidSpec(depth=0.02, layer_count=24, update_interval=40, hindrance_exponent=1.0),
            numerics=NumericsSpec(time_step=5e-6, cpu_threads=1), output=OutputSpec(forces=True, collisions=True))


def _as_block_chunk(sim):
    stepper = sim.stepper
    stepper.kernel = make_step_kernel(**stepper._kernel_options, block_chunk=1)
    stepper.block_chunk, stepper.chunk_blocks, stepper.block_threads = True, 1, 1
    stepper._arrive = wp.zeros(1, dtype=wp.uint32, device=sim.model.device)
    stepper.invalidate()


@pytest.mark.parametrize("chunk_steps", [1, 7, 20])
def test_the_block_chunk_on_one_cpu_thread_is_a_launch_per_substep(chunk_steps):
    scene = WET.replace(numerics={"chunk_steps": chunk_steps})
    plain, block = Simulation(scene), Simulation(scene)
    _as_block_chunk(block)
    assert "dem_block_chunk" in block.stepper.kernel.key and "dem_block_chunk" not in plain.stepper.kernel.key
    for sim in (plain, block):
        sim.run(steps=2000)
    assert block.counters["rebuilds"] == plain.counters["rebuilds"] > 2
    for name in ("positions", "velocities", "spins"):
        np.testing.assert_array_equal(getattr(plain, name)(), getattr(block, name)())
    np.testing.assert_array_equal(plain.state.history.numpy(), block.state.history.numpy())
    np.testing.assert_array_equal(plain.take_force_sums(), block.take_force_sums())
    assert plain.take_collision_events().tobytes() == block.take_collision_events().tobytes()
    np.testing.assert_array_equal(plain.fluid.velocity, block.fluid.velocity)


def test_an_ensembles_block_chunk_on_one_cpu_thread_is_a_launch_per_substep():
    """Batched: the kernel walks the ensemble's block table (blocks of particles of one scene each) the same way."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ensemble"))
    from ensemble_scenes import three_scenes
    from warpflow.ensemble import Ensemble

    plain, block = Ensemble(three_scenes()), Ensemble(three_scenes())
    _as_block_chunk(block)
    assert "dem_block_chunk" in block.stepper.kernel.key
    for ens in (plain, block):
        ens.run(steps=8000)
    for name in ("positions", "velocities", "spins", "history"):
        np.testing.assert_array_equal(getattr(plain.state, name).numpy(), getattr(block.state, name).numpy())
    assert np.abs(block.state.velocities.numpy()).max() > 0.0 and block.state.contact_count.numpy().sum() > 0


def test_the_grid_barrier_compiles_for_cuda_with_nvrtc(nvrtc):
    """sm_90 code of the chunk kernel, one scene and a batched ensemble with every record (the barrier's native
    snippet is CUDA C++ that only a GPU run executes; this checks it compiles).  Skips where Warp has no NVRTC."""
    for options in (dict(slot_major=True), dict(slot_major=True, batched=True, with_fluid=True, drag_law="dallavalle_linear",
                                                  hindrance=True, record_forces=True, record_collisions=True)):
        kernel = make_step_kernel(wp.float64, block_chunk=128, **options)
        assert "dem_block_chunk" in kernel.key and nvrtc(kernel.module)

"""The one-block chunk kernel (kernels/block.py) on the CPU: one thread (block_dim = 1) runs every particle of
every substep of the chunk, the barrier a no-op, so the chunk's substep loop, its buffer parity and its
per-substep arguments are checked against one launch per substep, bit for bit, without a GPU.  What only
CUDA can check (__syncthreads between the threads of a block) is tests/test_stepper.py's CUDA case."""

import numpy as np
import pytest

from warpflow.kernels.substep import make_step_kernel
from warpflow.scene import DomainSpec, FluidSpec, NumericsSpec, OutputSpec, ParticleSpec, Scene
from warpflow.simulation import Simulation

WET = Scene(domain=DomainSpec(length=0.1, slope=12.0), particles=ParticleSpec(concentration=0.35, depth=0.01),
            fluid=FluidSpec(depth=0.02, layer_count=24, update_interval=40, hindrance_exponent=1.0),
            numerics=NumericsSpec(time_step=5e-6, cpu_threads=1), output=OutputSpec(forces=True, collisions=True))


def _as_one_block(sim):
    stepper = sim.stepper
    stepper.kernel = make_step_kernel(**stepper._kernel_options, one_block=True)
    stepper.one_block, stepper.block_threads = True, 1
    stepper.invalidate()


@pytest.mark.parametrize("chunk_steps", [1, 7, 20])
def test_the_one_block_chunk_on_one_cpu_thread_is_a_launch_per_substep(chunk_steps):
    scene = WET.replace(numerics={"chunk_steps": chunk_steps})
    plain, block = Simulation(scene), Simulation(scene)
    _as_one_block(block)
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

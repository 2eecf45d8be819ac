"""A small scene's chunk on CUDA in one launch: one thread block runs all K substeps, ``__syncthreads()`` between them.

A substep of a scene of ~1000 particles is one launch of ~1000 threads whose
time is the latency of each thread's chain of dependent loads (its
candidates, their states, its contact history), plus the launch itself.  Run
as one block of at most :data:`MAX_THREADS` threads on one SM, the chunk needs
one launch, and the block's particles stay in that SM's L1 cache from one
substep to the next.  Thread ``t`` updates particles ``t, t + T, ...``; a
``__syncthreads()`` after each substep makes every thread's writes of
substep k visible to the whole block before substep k + 1 reads them (the
state is double-buffered, as with one launch per substep).  Each particle's
substep is the same function of the same state as in the per-substep kernel,
so the result is bit-identical to it.

CUDA only: on the CPU Warp runs a launch on one thread, and the barrier
snippet is empty there (the CPU team of :mod:`warpflow.kernels.team` is the
CPU's many-thread chunk).
"""

import warp as wp

from .layout import make_buffer_pick

#: the most threads of the one block (the kernel is compiled with __launch_bounds__ of it)
MAX_THREADS = 1024

_SYNC = """
#if defined(__CUDA_ARCH__)
    __syncthreads();
#endif
    return 0;
"""


@wp.func_native(_SYNC)
def block_barrier(unused: int) -> int:
    """``__syncthreads()``: every thread of the block has arrived, and its global writes before it are visible
    to the block's threads after it (CUDA; nothing on the CPU)."""
    ...


def make_block_chunk_kernel(types, particle_substep):
    """The chunk kernel of one CUDA block around the fused substep's ``particle_substep``.

    Args:
        types: :func:`warpflow.kernels.substep.substep_types` of the precision.
        particle_substep: the ``wp.func`` of :func:`warpflow.kernels.substep.make_step_kernel`
            (one scene, not batched).

    Returns:
        The ``wp.kernel`` ``dem_block_chunk(buffer0, buffer1, lists, constants,
        fluid, records, scenes, parity, count, chunk_length)``, launched with
        ``dim = block_dim = T`` (T <= :data:`MAX_THREADS`, a multiple of 32): it
        runs ``count`` substeps from ``buffer[parity]``; the result is in
        ``buffer[(parity + count) % 2]``.
    """
    Buffers, Lists, Constants, Fluid, Records, Scenes = (
        types[k] for k in ("Buffers", "Lists", "Constants", "Fluid", "Records", "Scenes"))
    pick = make_buffer_pick(Buffers)

    @wp.kernel(enable_backward=False, module="unique", module_options={"optimization_level": 3},
               launch_bounds=MAX_THREADS)
    def dem_block_chunk(
        buffer0: Buffers,
        buffer1: Buffers,
        lists: Lists,
        c: Constants,
        fluid: Fluid,
        rec: Records,
        scenes: Scenes,
        parity: int,
        count: int,
        chunk_length: int,
    ):
        thread = wp.tid()
        threads = wp.block_dim()
        for k in range(count):
            src = pick((parity + k) % 2 == 1, buffer0, buffer1)
            dst = pick((parity + k) % 2 == 0, buffer0, buffer1)
            i = thread
            while i < c.mobile_count:
                particle_substep(i, src, dst, lists, c, fluid, rec, k, count - 1 - k, chunk_length)
                i += threads
            block_barrier(k)

    return dem_block_chunk

"""A small scene's chunk on CUDA in one launch: B resident blocks run all K substeps, a grid barrier between them.

A substep of a scene of ~1000 particles is one launch of ~1000 threads whose
time is the latency of each thread's chain of dependent loads (its
candidates, their states, its contact history), plus the launch itself.  The
chunk kernel runs every substep of a chunk in one launch of B blocks of T
threads (B at most the device's SM count, so every block is resident at once
and none waits for another to finish): thread ``t`` of the B T updates the
particle blocks ``t, t + B T, ...`` (one particle each on CUDA; a block of an
ensemble's block table with ``batched``), then waits at a grid barrier until
every thread has finished the substep, so that substep k + 1 reads every
write of substep k (the state is double-buffered, as with one launch per
substep).  Each particle's substep is the same function of the same state as
in the per-substep kernel, so the result is bit-identical to it.

The barrier (:func:`grid_barrier`) is the one of CUDA's cooperative groups,
written out: ``__syncthreads()``; thread 0 of each block fences its block's
writes (``__threadfence``) and adds to one counter, block 0 adding
``0x80000000 - (B - 1)`` and the others 1, so that the counter's top bit
flips exactly when all B have arrived (and the low bits are back where they
were: no reset between barriers or chunks); it spins on a volatile read of
the counter until the bit flips, fences again, and ``__syncthreads()`` lets
its block go on.  With B = 1 it is ``__syncthreads()`` alone (one block of up
to :data:`MAX_THREADS` threads, the sixth session's one-block chunk).

CUDA only: on the CPU Warp runs a launch on one thread, and the barrier
snippet is empty there (a launch of one thread runs every particle of each
substep in order; the CPU team of :mod:`warpflow.kernels.team` is the CPU's
many-thread chunk).
"""

import warp as wp

from .layout import make_buffer_pick

#: the most threads of a block (a kernel is compiled with __launch_bounds__ of its block size)
MAX_THREADS = 1024

_GRID_SYNC = """
#if defined(__CUDA_ARCH__)
    __syncthreads();
    if (gridDim.x > 1) {
        if (threadIdx.x == 0) {
            unsigned int* counter = (unsigned int*)arrive.data;
            const unsigned int add = blockIdx.x == 0 ? 0x80000000u - (gridDim.x - 1u) : 1u;
            __threadfence();
            const unsigned int old = atomicAdd(counter, add);
            while (((old ^ *((volatile unsigned int*)counter)) & 0x80000000u) == 0u) {
            }
            __threadfence();
        }
        __syncthreads();
    }
#endif
    return 0;
"""


@wp.func_native(_GRID_SYNC)
def grid_barrier(arrive: wp.array(dtype=wp.uint32)) -> int:
    """Every thread of the launch has arrived, and its global writes before it are visible to every thread
    after it (CUDA, all blocks resident; ``arrive[0]`` the launch's counter, zero once when made; nothing on
    the CPU)."""
    ...


def make_block_chunk_kernel(types, block_substep, max_threads: int = MAX_THREADS):
    """The chunk kernel of B resident CUDA blocks around the fused substep's ``block_substep``.

    Args:
        types: :func:`warpflow.kernels.substep.substep_types` of the precision.
        block_substep: the ``wp.func`` of :func:`warpflow.kernels.substep.make_step_kernel`
            (one scene or a batched ensemble).
        max_threads: the block size the kernel is compiled for (``__launch_bounds__``; at most
            :data:`MAX_THREADS`): the registers a thread may use.

    Returns:
        The ``wp.kernel`` ``dem_block_chunk(buffer0, buffer1, lists, constants,
        fluid, records, scenes, arrive, parity, count, chunk_length,
        block_count, threads)``, launched with ``dim = threads = B T`` and
        ``block_dim = T`` (T <= max_threads, B at most the SM count): it runs
        ``count`` substeps of the ``block_count`` particle blocks from
        ``buffer[parity]``; the result is in ``buffer[(parity + count) % 2]``.
    """
    Buffers, Lists, Constants, Fluid, Records, Scenes = (
        types[k] for k in ("Buffers", "Lists", "Constants", "Fluid", "Records", "Scenes"))
    pick = make_buffer_pick(Buffers)

    @wp.kernel(enable_backward=False, module="unique", module_options={"optimization_level": 3},
               launch_bounds=max_threads)
    def dem_block_chunk(
        buffer0: Buffers,
        buffer1: Buffers,
        lists: Lists,
        c: Constants,
        fluid: Fluid,
        rec: Records,
        scenes: Scenes,
        arrive: wp.array(dtype=wp.uint32),
        parity: int,
        count: int,
        chunk_length: int,
        block_count: int,
        threads: int,
    ):
        thread = wp.tid()
        for k in range(count):
            src = pick((parity + k) % 2 == 1, buffer0, buffer1)
            dst = pick((parity + k) % 2 == 0, buffer0, buffer1)
            block = thread
            while block < block_count:
                block_substep(block, src, dst, lists, c, fluid, rec, scenes, k, count - 1 - k, chunk_length)
                block += threads
            grid_barrier(arrive)

    return dem_block_chunk

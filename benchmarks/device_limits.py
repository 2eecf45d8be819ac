"""How close the DEM substep is to the device's limits: memory traffic at large sizes, launch latency at small ones.

    python benchmarks/device_limits.py [--device cpu|cuda] [--n N ...] [--precision float64|float32] [--steps K]

For each size of ``dem_throughput.py``'s dense layer the table gives

- the compulsory bytes per mobile particle-substep of the fused kernel
  (``kernels/substep.py``), from the run's own mean candidate count c and
  contact count Z: the particle's state read from ``src`` and written to
  ``dst`` (x, v, omega: 5 scalars each way), its contact count (read, write),
  its candidate count and row (4 + 4c), its reference position for the
  rebuild test (2 scalars), its old history slots read and its new ones
  written (Z slots each way, one ``ContactSlot`` of an int32 and two scalars,
  aligned); a partner's state is another particle's own and counted once (an
  ideal cache), so this is a lower bound of the traffic;
- the bandwidth bound: the device's measured copy bandwidth (``wp.copy`` of
  a 512 MiB array, read + write) over those bytes, in particle-steps/s;
- the launch floor: the time of one launch of a trivial kernel over the
  particles inside a captured graph of 20 (what a launch per substep costs
  before any work), and, on CUDA, the time of one grid barrier
  (``kernels/block.py``) between resident blocks of the block chunk's shape
  (``warpflow.stepper.block_chunk_shape``): the floor of a substep there;
- the measured rate (``dem_throughput.measure``, launch per substep unless
  ``--block-chunk`` says otherwise) and its share of the bandwidth bound, and
  the measured time of a substep against the launch floor.

The bytes model is of the dense dry layer (no fluid, no records); records,
drag and the fluid add their own arrays.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import warp as wp  # noqa: E402  (module level: the barrier kernel's annotations are evaluated in these globals)

from dem_throughput import add_block_chunk_arguments, apply_block_chunk, block_chunk_note, dense_layer, header, measure  # noqa: E402


def substep_bytes(scalar_bytes: int, candidates: float, contacts: float) -> float:
    """Compulsory bytes of one mobile particle's substep (the module docstring's list)."""
    slot = 8 + 2 * scalar_bytes if scalar_bytes == 8 else 4 + 2 * scalar_bytes
    state = 5 * scalar_bytes
    return 2 * state + 2 * 4 + 4 + 4 * candidates + 2 * scalar_bytes + 2 * slot * contacts


def copy_bandwidth(device, megabytes: int = 512, repeats: int = 5) -> float:
    """Bytes per second of ``wp.copy`` (read + write), the best of ``repeats``."""
    import warp as wp

    n = megabytes * 2**20 // 8
    a = wp.zeros(n, dtype=wp.float64, device=device)
    b = wp.zeros(n, dtype=wp.float64, device=device)
    wp.copy(b, a)
    wp.synchronize_device(device)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        wp.copy(b, a)
        wp.synchronize_device(device)
        best = min(best, time.perf_counter() - t0)
    return 2 * n * 8 / best


def launch_floor(device, threads: int, launches: int = 20, repeats: int = 200) -> float:
    """Seconds per launch of a trivial kernel over ``threads`` threads in a captured graph of ``launches``."""
    import warp as wp

    @wp.kernel(enable_backward=False, module="unique")
    def touch(a: wp.array(dtype=wp.float64)):
        i = wp.tid()
        a[i] = a[i] + wp.float64(1.0)

    a = wp.zeros(threads, dtype=wp.float64, device=device)
    with wp.ScopedDevice(device):
        wp.capture_begin()
        try:
            for _ in range(launches):
                wp.launch(touch, dim=threads, inputs=[a], device=device)
        finally:
            graph = wp.capture_end()
    wp.capture_launch(graph)
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(repeats):
        wp.capture_launch(graph)
    wp.synchronize_device(device)
    return (time.perf_counter() - t0) / (repeats * launches)


def barrier_time(device, units: int, count: int = 2000) -> tuple[float, str]:
    """Seconds per grid barrier of the block chunk's shape for ``units`` particles (CUDA), and that shape."""
    import warp as wp

    from warpflow.kernels.block import grid_barrier
    from warpflow.stepper import block_chunk_shape

    blocks, threads = block_chunk_shape(units, wp.get_device(device).sm_count)

    @wp.kernel(enable_backward=False, module="unique")
    def barriers(arrive: wp.array(dtype=wp.uint32), count: int):
        for _k in range(count):
            grid_barrier(arrive)

    arrive = wp.zeros(1, dtype=wp.uint32, device=device)
    wp.launch(barriers, dim=blocks * threads, block_dim=threads, inputs=[arrive, 10], device=device)
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    wp.launch(barriers, dim=blocks * threads, block_dim=threads, inputs=[arrive, count], device=device)
    wp.synchronize_device(device)
    return (time.perf_counter() - t0) / count, f"{blocks}x{threads}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--n", type=int, nargs="+", default=None, help="mobile particle counts")
    parser.add_argument("--precision", default="float64", choices=["float64", "float32"])
    parser.add_argument("--steps", type=int, default=None, help="timed substeps (default as dem_throughput.py)")
    add_block_chunk_arguments(parser)
    args = parser.parse_args(argv)
    stepper_module = apply_block_chunk(args)
    import warp as wp

    wp.config.quiet = True
    wp.init()
    device = wp.get_device(args.device)
    scalar_bytes = 8 if args.precision == "float64" else 4
    bandwidth = copy_bandwidth(device)
    sizes = args.n or ([1000, 10000, 100000] if not device.is_cuda else [1000, 10000, 100000, 4000000])
    print(header(args.device, args.precision) + f"  {block_chunk_note(stepper_module)}")
    print(f"copy bandwidth (read + write): {bandwidth / 1e9:.1f} GB/s")
    print("| mobile | candidates c | contacts Z | bytes / particle-step | bandwidth bound [p-steps/s] | measured [p-steps/s] "
          "| share of bound | launch floor [us] | barrier [us] (shape) | measured [us/substep] | launch |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for n in sizes:
        scene = dense_layer(n, precision=args.precision, device=args.device, cpu_threads=1 if not device.is_cuda else 0)
        target = 2e7 if not device.is_cuda else 4e8
        steps = args.steps or max(200, int(target / n))
        row = measure(scene, steps, args.device)
        mobile, c, z = row["mobile"], row["candidates"], row["contacts"]
        per = substep_bytes(scalar_bytes, c, z)
        bound = bandwidth / per
        floor = launch_floor(device, mobile)
        barrier = barrier_time(device, mobile) if device.is_cuda else (float("nan"), "-")
        print(f"| {mobile} | {c:.2f} | {z:.2f} | {per:.0f} | {bound:.3g} | {row['rate']:.3g} | {row['rate'] / bound:.2f} "
              f"| {floor * 1e6:.2f} | {barrier[0] * 1e6:.2f} ({barrier[1]}) | {row['us_per_step']:.2f} | {row['launch']} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

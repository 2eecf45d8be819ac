"""Where a sweep's batched ensemble spends its time, and what the chunk length buys (issue 12).

    python benchmarks/sweep_ensemble.py [--sweep paper-tau-sweep] [--duration S] [--chunk-steps 20 50 100]
                                        [--device cuda:0] [--no-stores] [--store-thread auto|on|off] [--profile FILE]

The sweep's points (:func:`warpflow.sweep.load_sweep`, each validated as the
sweep validates it) run as the GPU worker of ``warpflow sweep`` runs them:
one :class:`warpflow.ensemble.Ensemble` of all of them, one run store per
point (as the sweep writes them; ``--no-stores``: none), without dask (the
ensemble is the same; the cluster only hands it over).  For each
``numerics.chunk_steps`` (substeps between host checks; a sweep sets it for
every point with ``[set] "numerics.chunk_steps" = N``) it prints: the wall
time of ``--duration`` simulated seconds per point (after a warm-up ensemble
that compiles the kernels), the ensemble's DEM / fluid / output / rebuild
seconds, the chunks, the time per chunk outside the fluid and the
outputs (the DEM's device work and the host's checks), what the run's end costs
(the stores' flush and checkpoint, timed as a run of 0 substeps after), the
projected wall time of the sweep's own duration (the chunks scaled, the end once), and q* of the
first and last point (the chunk length changes when the candidate lists are
rebuilt, so the bits, not the physics).
"""

from __future__ import annotations

import argparse
import cProfile
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dem_throughput import add_block_chunk_arguments, apply_block_chunk, block_chunk_note  # noqa: E402


def _ensemble(scenes, steps: int, stores: Path | None, first: int, profiler=None, background=None):
    """An ensemble of ``scenes`` with a store each (or none) run ``first`` substeps (the stores' set-up, the first
    fluid solve and outputs), then ``steps`` more, timed; returns the ensemble, its timings of the timed part and
    the wall seconds."""
    from warpflow.ensemble import Ensemble
    from warpflow.store import ZarrWriter

    ens = Ensemble(scenes)
    writers = []
    if stores is not None:
        for k in range(len(scenes)):
            writers.append(ZarrWriter(stores / f"p{k:04d}.zarr", overwrite=True, background=background))
        ens.attach_all(writers)
    try:
        ens.run(steps=first, raise_on_failure=True)
        before = dict(ens.timings)
        if profiler:
            profiler.enable()
        t0 = time.perf_counter()
        ens.run(steps=steps, raise_on_failure=True)
        wall = time.perf_counter() - t0
        if profiler:
            profiler.disable()
        t0 = time.perf_counter()
        ens.run(steps=0, raise_on_failure=True)  # what every run() ends with: the stores' flush and checkpoint
        end = time.perf_counter() - t0
    finally:
        ens.close()
    return ens, {k: ens.timings[k] - before[k] for k in ens.timings}, wall, end


def _q_star(store: Path) -> float:
    from warpflow.sweep.runner import summarize

    return float(summarize(store)[0].get("q_star", math.nan))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", default="paper-tau-sweep")
    parser.add_argument("--duration", type=float, default=0.2, help="simulated seconds per point (default 0.2)")
    parser.add_argument("--chunk-steps", type=int, nargs="+", default=[20, 50, 100])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--no-stores", action="store_true")
    parser.add_argument("--store-thread", choices=["auto", "on", "off"], default="auto",
                        help="full chunks of the stores on a worker thread (ZarrWriter background; auto: on CUDA)")
    parser.add_argument("--profile", default=None, help="cProfile the last chunk length's run into this file")
    parser.add_argument("--no-slope", action="store_true",
                        help="skip the run of half the substeps (the slope projection: what grows with the duration, "
                             "a backlog of the stores' worker included, against what a run costs once)")
    add_block_chunk_arguments(parser)
    args = parser.parse_args(argv)
    background = {"auto": None, "on": True, "off": False}[args.store_thread]
    stepper_module = apply_block_chunk(args)

    import warp as wp

    from warpflow.log import init_warp
    from warpflow.sweep import load_sweep

    init_warp()
    spec = load_sweep(args.sweep)
    points = spec.points(args.device)
    base = [p.scene for p in points]
    dt = base[0].numerics.time_step
    steps = int(round(args.duration / dt))
    # untimed before the timed part: the stores' set-up, the first solve and outputs, one fluid interval
    first = base[0].fluid.update_interval if base[0].fluid is not None else args.chunk_steps[0]
    particles = sum(s.generated_particle_count() for s in base)
    print(f"sweep {spec.name}: {len(points)} points, {particles} particles, dt = {dt:g} s, {steps} substeps per point "
          f"({args.duration:g} s; the sweep's own {spec.duration:g} s), device {args.device} "
          f"({wp.get_device(args.device).name}), stores {'no' if args.no_stores else 'yes'}, {block_chunk_note(stepper_module)}", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for chunk in args.chunk_steps:
            scenes = [s.replace(numerics={"chunk_steps": chunk}) for s in base]
            _ensemble(scenes, 10 * chunk, None, chunk)  # compiles this variant's kernels and graphs
            stores = None if args.no_stores else Path(tmp) / f"c{chunk}"
            if stores is not None:
                stores.mkdir()
            profiler = cProfile.Profile() if args.profile and chunk == args.chunk_steps[-1] else None
            ens, t, wall, end = _ensemble(scenes, steps, stores, first, profiler, background)
            if profiler:
                profiler.dump_stats(args.profile)
            chunks = math.ceil(steps / chunk)
            loop = wall - end  # the chunks, without the run's end
            host = (loop - t["fluid"] - t["output"]) / chunks
            q = (_q_star(stores / "p0000.zarr"), _q_star(stores / f"p{len(scenes) - 1:04d}.zarr")) if stores else (math.nan, math.nan)
            slope = math.nan
            if not args.no_slope:  # the same run of half the substeps, fresh stores: the wall per substep
                half_stores = None if stores is None else Path(tmp) / f"c{chunk}-half"
                if half_stores is not None:
                    half_stores.mkdir()
                half = steps // 2
                _, _, half_wall, _ = _ensemble(scenes, half, half_stores, first, None, background)
                slope = (wall - half_wall) / (steps - half)
            total = int(round(spec.duration / dt))
            rows.append((chunk, wall, t["dem"], t["fluid"], t["output"], t["rebuild"], end, chunks, host * 1e3,
                         loop * spec.duration / args.duration + end, wall + slope * (total - steps), *q))
            print(f"chunk_steps {chunk}: {wall:.1f} s", flush=True)
    print()
    print("| chunk_steps | wall [s] | DEM [s] | fluid [s] | output [s] | rebuild [s] | run's end [s] | chunks "
          f"| ms per chunk (no fluid, output) | projected {spec.duration:g} s per point [min]: chunks scaled, end once "
          "| the same from the slope between a half and a full run [min] | q* first | q* last |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r[0]} | {r[1]:.2f} | {r[2]:.2f} | {r[3]:.2f} | {r[4]:.2f} | {r[5]:.2f} | {r[6]:.2f} | {r[7]} | "
              f"{r[8]:.3f} | {r[9] / 60:.1f} | {r[10] / 60:.1f} | {r[11]:.4g} | {r[12]:.4g} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

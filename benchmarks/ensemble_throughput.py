"""Ensemble throughput: B paper scenes in one batched ensemble against the same scenes one after another.

    python benchmarks/ensemble_throughput.py [--device cpu|cuda:0] [--scenes 1 4 16] [--preset paper|fast] [--steps K]

The B scenes are the paper's (``warpflow.presets.paper_scene``, or
``fast_paper_scene`` with ``--preset fast``) at tau* spread over 0.8-1.2
(so depth, length, layer and particle counts differ) with seeds 0..B-1,
forces, collisions and profiles recorded as the presets do.  Each mode runs
a warm-up (compilation, the first fluid solve, graph capture) and then
``--steps`` timed substeps; the rate is mobile particle-steps per wall second
summed over the scenes.  The table ends with the speed-up of the ensemble over
running the scenes one after another (wall time, and the ratio of this
process's CPU time, which a machine shared with other work disturbs less),
and whether the final states of the two modes are bit-identical (they must
be).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from dem_throughput import add_block_chunk_arguments, apply_block_chunk, block_chunk_note, header  # noqa: E402

from warpflow.ensemble import Ensemble  # noqa: E402
from warpflow.presets import fast_paper_scene, paper_scene  # noqa: E402
from warpflow.simulation import Simulation  # noqa: E402


def scenes_for(count: int, preset: str, device: str, cpu_threads: int):
    shields = np.linspace(0.8, 1.2, count) if count > 1 else np.array([1.0])
    make = fast_paper_scene if preset == "fast" else paper_scene
    out = []
    for k, tau in enumerate(shields):
        scene = make(float(round(tau, 3)))
        out.append(scene.replace(name=f"{scene.name}-s{k}", numerics={"device": device, "seed": k, "cpu_threads": cpu_threads}))
    return out


def _sync(device: str) -> None:
    import warp as wp

    wp.synchronize_device(device)


def sequential(scenes, steps: int, warmup: int, device: str) -> dict:
    wall, cpu, timings, finals = 0.0, 0.0, {"dem": 0.0, "fluid": 0.0, "rebuild": 0.0}, []
    for scene in scenes:
        sim = Simulation(scene)
        sim.run(steps=warmup)
        _sync(device)
        t0, c0 = time.perf_counter(), time.process_time()
        result = sim.run(steps=steps)
        _sync(device)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        for key in timings:
            timings[key] += result.timings[key]
        finals.append(sim.positions())
    return {"wall": wall, "cpu": cpu, "timings": timings, "finals": finals}


def batched(scenes, steps: int, warmup: int, device: str) -> dict:
    ens = Ensemble(scenes)
    ens.run(steps=warmup)
    _sync(device)
    t0, c0 = time.perf_counter(), time.process_time()
    results = ens.run(steps=steps)
    _sync(device)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    timings = {key: results[0].timings[key] for key in ("dem", "fluid", "rebuild")}
    return {"wall": wall, "cpu": cpu, "timings": timings, "finals": [run.positions() for run in ens.runs]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--scenes", type=int, nargs="+", default=[1, 4, 16], help="ensemble sizes B")
    parser.add_argument("--preset", choices=["paper", "fast"], default="paper", help="paper_scene or fast_paper_scene")
    parser.add_argument("--steps", type=int, default=None, help="timed substeps (default 3000 on CPU, 20000 on CUDA)")
    parser.add_argument("--warmup", type=int, default=None, help="warm-up substeps (default 10 %% of --steps)")
    parser.add_argument("--cpu-threads", type=int, default=0, help="numerics.cpu_threads of every scene (0: auto)")
    parser.add_argument("--no-sequential", action="store_true", help="time the ensemble only (no speed-up)")
    parser.add_argument("--grain-pass", choices=["auto", "host", "device", "newton"], default="auto",
                        help="where the fluid solve's grain pass runs (warpflow.fluid.device_grains.GRAIN_PASS; "
                             "auto: the grains and the Newton loop on the device of a CUDA run)")
    add_block_chunk_arguments(parser)
    args = parser.parse_args(argv)
    stepper_module = apply_block_chunk(args)
    import warpflow.fluid.device_grains as device_grains

    device_grains.GRAIN_PASS = None if args.grain_pass == "auto" else args.grain_pass
    import warp as wp

    wp.config.quiet = True
    steps = args.steps or (3000 if args.device == "cpu" else 20000)
    warmup = args.warmup if args.warmup is not None else max(100, steps // 10)
    print(header(args.device, "float64") + f"  preset: {args.preset}  steps: {steps} (+{warmup} warm-up)  grain pass: {args.grain_pass}  "
          f"{block_chunk_note(stepper_module)}")
    print(f"{'scenes':>6} {'particles':>9}  {'mode':<10} {'wall_s':>8} {'cpu_s':>7} {'particle_steps/s':>16} {'dem_s':>7} {'fluid_s':>7} "
          f"{'rebuild_s':>9} {'speed-up':>8} {'cpu_ratio':>9}  identical")
    for count in args.scenes:
        scenes = scenes_for(count, args.preset, args.device, args.cpu_threads)
        particles = sum(s.generated_particle_count() for s in scenes)
        rows = {}
        if not args.no_sequential:
            rows["sequential"] = sequential(scenes, steps, warmup, args.device)
        rows["ensemble"] = batched(scenes, steps, warmup, args.device)
        base = rows.get("sequential")
        for mode, row in rows.items():
            rate = particles * steps / row["wall"]
            t = row["timings"]
            speedup = f"{base['wall'] / row['wall']:8.2f}" if base is not None else f"{'-':>8}"
            cpu_ratio = f"{base['cpu'] / row['cpu']:9.2f}" if base is not None and row["cpu"] > 0 else f"{'-':>9}"
            same = "-"
            if mode == "ensemble" and base is not None:
                same = "yes" if all(np.array_equal(a, b) for a, b in zip(row["finals"], base["finals"])) else "NO"
            print(f"{count:>6} {particles:>9}  {mode:<10} {row['wall']:8.3f} {row['cpu']:7.3f} {rate:16.4g} {t['dem']:7.3f} "
                  f"{t['fluid']:7.3f} {t['rebuild']:9.3f} {speedup} {cpu_ratio}  {same}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

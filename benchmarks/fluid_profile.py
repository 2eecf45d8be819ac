"""Where an ensemble's fluid update spends its host time: cProfile of B paper scenes' updates on a device.

    python benchmarks/fluid_profile.py [--device cpu|cuda:0] [--scenes 64] [--updates 5] [--top 30]

The scenes and their grain velocities are those of ``fluid_batch.py``; two
updates warm up (compilation, the first solve), then ``--updates`` updates
of all scenes (``Ensemble._fluid_updates``) run under cProfile.  Prints the
wall time an update with and without the profiler, then the functions by
own time and by cumulative time (ms an update).  On CUDA every copy to the
host waits for the device, so the averaging kernel's time shows in the first
read after it.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from ensemble_throughput import scenes_for  # noqa: E402
from fluid_batch import _set_velocities  # noqa: E402

from warpflow.ensemble import Ensemble  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--scenes", type=int, default=64)
    parser.add_argument("--updates", type=int, default=5)
    parser.add_argument("--top", type=int, default=30)
    parser.add_argument("--grain-pass", choices=["auto", "host", "device", "newton"], default="auto",
                        help="warpflow.fluid.device_grains.GRAIN_PASS (auto: its default for the device)")
    args = parser.parse_args(argv)
    import warp as wp

    import warpflow.fluid.device_grains as device_grains

    device_grains.GRAIN_PASS = None if args.grain_pass == "auto" else args.grain_pass

    wp.config.quiet = True
    ens = Ensemble(scenes_for(args.scenes, "paper", args.device, 1))
    rng = np.random.default_rng(0)
    for _ in range(2):
        _set_velocities([ens], rng)
        ens._fluid_updates(ens.runs)
    plain = 0.0
    for _ in range(args.updates):
        _set_velocities([ens], rng)
        wp.synchronize_device(ens.model.device)
        t = time.perf_counter()
        ens._fluid_updates(ens.runs)
        plain += time.perf_counter() - t
    profile = cProfile.Profile()
    profiled = 0.0
    for _ in range(args.updates):
        _set_velocities([ens], rng)
        wp.synchronize_device(ens.model.device)
        t = time.perf_counter()
        profile.enable()
        ens._fluid_updates(ens.runs)
        profile.disable()
        profiled += time.perf_counter() - t
    print(f"# {args.scenes} paper scenes on {args.device} ({wp.get_device(args.device).name}), "
          f"{sum(r.model.mobile_count for r in ens.runs)} grains, {time.strftime('%Y-%m-%d')}: "
          f"{1e3 * plain / args.updates:.2f} ms an update ({1e3 * profiled / args.updates:.2f} ms under cProfile)")
    for order in ("tottime", "cumulative"):
        out = io.StringIO()
        stats = pstats.Stats(profile, stream=out)
        stats.sort_stats(order).print_stats(args.top)
        print(f"## by {order} (seconds over {args.updates} updates)")
        print("\n".join(line for line in out.getvalue().splitlines()[6:] if line.strip()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

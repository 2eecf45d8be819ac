"""The fluid solve of B scenes with its grains on the host (numpy) against on a Warp device (device_grains).

    python benchmarks/fluid_device.py [--device cpu|cuda:0] [--scenes 1 8 64] [--repeats R]

The B scenes and their update are those of ``fluid_batch.py`` (the paper's
scene at tau* 0.8-1.2, grains at a sheared profile plus noise, warm-started
from the previous profile).  One update's problems are captured, then solved
again R times each way: ``solve_fluid_batch(problems)`` (numpy) and
``solve_fluid_batch(problems, device=D)`` with ``GRAIN_PASS = "device"`` (the
grains' pass on D: one setup an update, one launch of a thread per layer an
evaluation) and with ``GRAIN_PASS = "newton"`` (the Newton loop on D too,
:mod:`warpflow.fluid.device_newton`), and for one scene
the scalar ``solve_fluid`` the single runs took before.  The device path is
split into its setup (upload, kernel, sort), its evaluations (upload of U,
launch, read of the per-layer sums; their count) and the host rest (the
per-layer residual, tridiagonal solves, line search, results).  "max rel dU"
is the largest difference of the two paths' profiles over max |U| (round-off
expected); "Newton" the equal step counts of both.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from ensemble_throughput import scenes_for  # noqa: E402
from fluid_batch import _instrumented, _set_velocities  # noqa: E402

import warpflow.fluid.device_grains as device_grains  # noqa: E402
from warpflow.ensemble import Ensemble  # noqa: E402
from warpflow.fluid.batched import solve_fluid_batch  # noqa: E402
from warpflow.fluid.solver import solve_fluid  # noqa: E402


def captured_problems(count: int, device: str) -> list:
    """One warm-started update's solve_fluid_batch arguments of ``count`` paper scenes (host path)."""
    device_grains.GRAIN_PASS = "host"
    try:
        ens = Ensemble(scenes_for(count, "paper", device, 1))
        rng = np.random.default_rng(count)
        _set_velocities([ens], rng)
        ens._fluid_updates(ens.runs)
        _set_velocities([ens], rng)
        out = {f"{c}_{k}_x": 0.0 for c in ("wall", "cpu") for k in ("solve", "launch")}
        with _instrumented(out, ens, "x") as problems:
            ens._fluid_updates(ens.runs)
    finally:
        device_grains.GRAIN_PASS = None
    return list(problems)


class _Split:
    """Time DeviceGrains' setup and evaluations inside a solve."""

    def __init__(self):
        self.setup = self.sums = 0.0
        self.calls = 0
        self._init, self._sums = device_grains.DeviceGrains.__init__, device_grains.DeviceGrains.slot_sums
        split = self

        def init(grains, *args):
            t = time.perf_counter()
            split._init(grains, *args)
            split.setup += time.perf_counter() - t

        def sums(grains, *args):
            t = time.perf_counter()
            result = split._sums(grains, *args)
            split.sums += time.perf_counter() - t
            split.calls += 1
            return result

        device_grains.DeviceGrains.__init__, device_grains.DeviceGrains.slot_sums = init, sums

    def close(self):
        device_grains.DeviceGrains.__init__, device_grains.DeviceGrains.slot_sums = self._init, self._sums


def _solved(problems, device, mode):
    """solve_fluid_batch of the problems with GRAIN_PASS = mode ("device": the grains on the device, "newton": the
    Newton loop too)."""
    device_grains.GRAIN_PASS = mode
    try:
        return solve_fluid_batch(problems, device=device)
    finally:
        device_grains.GRAIN_PASS = None


def measure(count: int, device: str, repeats: int) -> dict:
    problems = captured_problems(count, device)
    host = solve_fluid_batch(problems)
    scale = max(float(np.max(np.abs(h.velocity))) for h in host)
    out = {"scenes": count, "grains": sum(p[1].size for p in problems),
           "newton": float(np.mean([h.iterations for h in host]))}
    for mode in ("device", "newton"):
        solved = _solved(problems, device, mode)  # compiles
        out[f"diff_{mode}"] = max(float(np.max(np.abs(h.velocity - d.velocity))) for h, d in zip(host, solved)) / scale
        out[f"same_{mode}"] = all(h.iterations == d.iterations for h, d in zip(host, solved))
    out["diff"], out["same_steps"] = out["diff_device"], out["same_device"]
    t = time.perf_counter()
    for _ in range(repeats):
        solve_fluid_batch(problems)
    out["host"] = (time.perf_counter() - t) / repeats
    if count == 1:
        t = time.perf_counter()
        for _ in range(repeats):
            solve_fluid(*problems[0])
        out["scalar"] = (time.perf_counter() - t) / repeats
    split = _Split()
    try:
        t = time.perf_counter()
        for _ in range(repeats):
            _solved(problems, device, "device")
        out["device"] = (time.perf_counter() - t) / repeats
    finally:
        split.close()
    out["setup"], out["sums"], out["calls"] = split.setup / repeats, split.sums / repeats, split.calls / repeats
    out["rest"] = out["device"] - out["setup"] - out["sums"]
    t = time.perf_counter()
    for _ in range(repeats):
        _solved(problems, device, "newton")
    out["device_newton"] = (time.perf_counter() - t) / repeats
    return out


def evaluation_parts(count: int, device: str, repeats: int = 200) -> dict:
    """Microseconds of each part of one evaluation (DeviceGrains.slot_sums) of one update's problem, and of the
    setup (DeviceGrains of the same problem, buffers from the pool)."""
    import warp as wp

    problems = captured_problems(count, device)
    columns = [list(c) for c in zip(*[p + (None,) if len(p) == 6 else p for p in problems])]
    params, y, u, v, c, initial = columns[:6]
    problem, _ = device_grains.DeviceBatchProblem.build(params, y, u, v, c, [np.zeros(p.layer_count) for p in params],
                                                          device=device)
    grains = problem.grains
    velocity = np.zeros(grains.slots)
    grains.slot_sums(velocity, True)  # records the launches
    b = grains.buffers
    terms, (partials, sums) = grains._terms_launches[True, False], b.launches[True]
    parts = {
        "host write": lambda: b.host_velocity.numpy().__setitem__(slice(None), velocity),
        "copy in": lambda: wp.copy(b.velocity, b.host_velocity),
        "grain terms": terms.launch,
        "slot partials": partials.launch,
        "slot sums": sums.launch,
        "copy out": lambda: wp.copy(b.host_sums, b.sums),
        "synchronize": lambda: wp.synchronize_device(device),
    }
    out = {}
    for name, call in parts.items():
        wp.synchronize_device(device)
        t = time.perf_counter()
        for _ in range(repeats):
            call()
        if name != "synchronize":
            wp.synchronize_device(device)
        out[name] = 1e6 * (time.perf_counter() - t) / repeats
    t = time.perf_counter()
    for _ in range(repeats):
        grains.slot_sums(velocity, True)
    out["whole evaluation"] = 1e6 * (time.perf_counter() - t) / repeats
    problem.release()
    t = time.perf_counter()
    for _ in range(max(repeats // 10, 1)):
        again, _ = device_grains.DeviceBatchProblem.build(params, y, u, v, c,
                                                            [np.zeros(p.layer_count) for p in params], device=device)
        again.release()
    out["build (layers + setup)"] = 1e6 * (time.perf_counter() - t) / max(repeats // 10, 1)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--scenes", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--parts", action="store_true", help="also the microseconds of each part of an evaluation")
    args = parser.parse_args(argv)
    import subprocess

    import warp as wp

    wp.config.quiet = True
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip()
    print(f"# device {args.device} ({wp.get_device(args.device).name}), commit {commit}, {time.strftime('%Y-%m-%d')}; "
          f"ms per solve of all B scenes, mean of {args.repeats}")
    print("| B | grains | Newton | host numpy | scalar (B=1) | device grains | setup | evaluations | host rest | "
          "max rel dU | same steps | device Newton | max rel dU | same steps |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for count in args.scenes:
        r = measure(count, args.device, args.repeats)
        scalar = f"{1e3 * r['scalar']:.2f}" if "scalar" in r else "-"
        print(f"| {count} | {r['grains']} | {r['newton']:.2f} | {1e3 * r['host']:.2f} | {scalar} | {1e3 * r['device']:.2f} | "
              f"{1e3 * r['setup']:.2f} | {1e3 * r['sums']:.2f} ({r['calls']:.0f}) | {1e3 * r['rest']:.2f} | "
              f"{r['diff']:.1e} | {'yes' if r['same_steps'] else 'no'} | {1e3 * r['device_newton']:.2f} | "
              f"{r['diff_newton']:.1e} | {'yes' if r['same_newton'] else 'no'} |", flush=True)
    if args.parts:
        print("\nmicroseconds of each part of one evaluation (each timed alone, 200 times) and of a build")
        rows = {count: evaluation_parts(count, args.device) for count in args.scenes}
        print("| part | " + " | ".join(f"B = {count}" for count in rows) + " |")
        print("| --- |" + " --- |" * len(rows))
        for name in next(iter(rows.values())):
            print(f"| {name} | " + " | ".join(f"{r[name]:.1f}" for r in rows.values()) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

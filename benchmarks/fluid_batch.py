"""Host time of one fluid update of B scenes: B scalar updates against the ensemble's batched updates.

    python benchmarks/fluid_batch.py [--scenes 1 4 16 64] [--repeats R] [--preset paper|fast]

The B scenes are those of ``ensemble_throughput.py`` (the paper's scene at
tau* spread over 0.8-1.2, seeds 0..B-1), in three ensembles on the CPU.  Each
update starts from the same particle state in all three: the scenes' initial
placement with grain velocities of a sheared profile plus noise, redrawn
before every update (as the DEM changes them over an update interval), so
that every solve is warm-started from the previous profile and takes the
Newton steps of a running simulation (the table gives their mean).

- scalar: ``FluidCoupler.update`` of each scene in turn (B layer averages, B
  host reads, B ``solve_fluid``, B uploads);
- per-scene averaging: ``Ensemble._fluid_updates(per_scene=True)``, the
  previous batched path (one host read, B averager launches and one wait,
  one ``solve_fluid_batch``, 2B uploads);
- batched: ``Ensemble._fluid_updates`` (one host read, one averaging launch
  for all scenes, one ``solve_fluid_batch``, one upload of all U and one of
  all C: ``warpflow.ensemble.fluid``).

The whole update is timed and, inside the two ensemble paths, their
averaging launches (on the CPU device the kernel runs inside the launch, so
this is mostly the kernel's own time; on a GPU that part is device time) and
their solve; then the solve alone (``solve_fluid`` B times against one
``solve_fluid_batch``, again on the arguments of the batched update, with
its warm starts, so with its Newton steps); as wall time and as this
process's CPU time (which a machine shared with other work disturbs less),
per update of all B scenes.  "host rest" is an update less its averaging
launches and its solve: what is left of it on the host (the read, the
scales, the averages, the fluctuations, the uploads, the profiles).  The
last column checks that the three modes' profiles (U, C, tau_f, tau_p,
residual histories), the device arrays of U and C and the solves alone are
bit-identical.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from ensemble_throughput import scenes_for  # noqa: E402

import warpflow.ensemble.fluid as ensemble_fluid  # noqa: E402
from warpflow.ensemble import Ensemble  # noqa: E402
from warpflow.fluid.batched import solve_fluid_batch  # noqa: E402
from warpflow.fluid.solver import solve_fluid  # noqa: E402


def _set_velocities(ensembles, rng) -> None:
    """The same new grain velocities in every ensemble: u = 0.4 m/s x (height above the bed / depth) + noise."""
    first = ensembles[0]
    positions = first.state.positions.numpy()
    velocities = first.state.velocities.numpy().copy()
    for run in first.runs:
        part = run._mobile
        y = positions[part, 1]
        fluid = run.scene.fluid
        height = np.clip((y - run.scene.bed_top) / fluid.depth, 0.0, 1.2)
        velocities[part, 0] = 0.4 * height + 0.02 * rng.standard_normal(y.size)
        velocities[part, 1] = 0.01 * rng.standard_normal(y.size)
    for ens in ensembles:
        ens.state.velocities.assign(velocities)


def _clock():
    return time.perf_counter(), time.process_time()


def _profiles(ens):
    return [(run.fluid.last.U, run.fluid.last.C, run.fluid.last.tau_f, run.fluid.last.tau_p,
             run.fluid.last.residual_history) for run in ens.runs]


def _device_profiles(ens):
    return [(run.fluid.device_velocity.numpy().copy(), run.fluid.device_concentration.numpy().copy(),
             np.zeros(0), np.zeros(0), ()) for run in ens.runs]


def _same(a, b) -> bool:
    return all(np.array_equal(np.asarray(x).view(np.uint64), np.asarray(y).view(np.uint64))
               for pa, pb in zip(a, b) for x, y in zip(pa[:4], pb[:4])) and all(pa[4] == pb[4] for pa, pb in zip(a, b))


def _timed(out: dict, key: str, call):
    w, c = _clock()
    result = call()
    w1, c1 = _clock()
    out[f"wall_{key}"] += w1 - w
    out[f"cpu_{key}"] += c1 - c
    return result


@contextlib.contextmanager
def _instrumented(out: dict, ens, mode: str):
    """Time the averaging launches and the solve inside ``ens``'s update of ``mode`` (both clocks), as
    ``launch_<mode>`` and ``solve_<mode>``; yields the list that receives the solve's problems (their warm
    starts are the previous profiles, kept by the tuples)."""
    solve = ensemble_fluid.solve_fluid_batch
    averagers = [ens.fluid.averager] + [c.averager for c in ens.fluid.couplers]
    problems = []

    def solving(batch, **kwargs):
        problems.extend(batch)
        return _timed(out, f"solve_{mode}", lambda: solve(batch, **kwargs))

    def timing(launch):
        return lambda *a, **k: _timed(out, f"launch_{mode}", lambda: launch(*a, **k))

    for averager in averagers:
        averager.launch = timing(averager.launch)
    ensemble_fluid.solve_fluid_batch = solving
    try:
        yield problems
    finally:
        for averager in averagers:
            del averager.launch
        ensemble_fluid.solve_fluid_batch = solve


def measure(count: int, repeats: int, preset: str) -> dict:
    scenes = scenes_for(count, preset, "cpu", 1)
    scalar, previous, batched = Ensemble(scenes), Ensemble(scenes), Ensemble(scenes)
    ensembles = [scalar, previous, batched]
    rng = np.random.default_rng(count)
    _set_velocities(ensembles, rng)
    for run in scalar.runs:  # the cold first solve, and the averager kernels compiled
        run.fluid.update(run.state, run.time)
    previous._fluid_updates(previous.runs, per_scene=True)
    batched._fluid_updates(batched.runs)
    keys = ("scalar", "previous", "batched", "launch_previous", "launch_batched", "solve_previous", "solve_batched",
            "alone_scalar", "alone_batched")
    out = {f"{kind}_{k}": 0.0 for k in keys for kind in ("wall", "cpu")}
    iterations = 0
    identical = all(_same(_profiles(scalar), _profiles(e)) and _same(_device_profiles(scalar), _device_profiles(e))
                    for e in ensembles[1:])
    for _ in range(repeats):
        _set_velocities(ensembles, rng)

        def scalar_update():
            for run in scalar.runs:
                run.fluid.update(run.state, run.time)

        _timed(out, "scalar", scalar_update)
        with _instrumented(out, previous, "previous"):
            assert not _timed(out, "previous", lambda: previous._fluid_updates(previous.runs, per_scene=True))
        with _instrumented(out, batched, "batched") as problems:
            assert not _timed(out, "batched", lambda: batched._fluid_updates(batched.runs))
        identical = identical and all(_same(_profiles(scalar), _profiles(e)) and
                                      _same(_device_profiles(scalar), _device_profiles(e)) for e in ensembles[1:])
        iterations += sum(run.fluid.last.iterations for run in batched.runs)
        # the solve alone, again on the update's own arguments (the same warm starts, the same Newton steps)
        alone = _timed(out, "alone_scalar", lambda: [solve_fluid(*p) for p in problems])
        together = _timed(out, "alone_batched", lambda: solve_fluid_batch(problems))
        identical = identical and all(np.array_equal(a.velocity.view(np.uint64), b.velocity.view(np.uint64))
                                      and np.array_equal(a.velocity.view(np.uint64), run.fluid.last.U.view(np.uint64))
                                      and a.residual_history == b.residual_history == run.fluid.last.residual_history
                                      for a, b, run in zip(alone, together, batched.runs))
    out = {k: 1e3 * v / repeats for k, v in out.items()}  # ms per update of all B scenes
    for kind in ("wall", "cpu"):
        for mode in ("previous", "batched"):
            out[f"{kind}_rest_{mode}"] = out[f"{kind}_{mode}"] - out[f"{kind}_launch_{mode}"] - out[f"{kind}_solve_{mode}"]
    out["iterations"] = iterations / (repeats * count)
    out["particles"] = sum(run.model.mobile_count for run in batched.runs)
    out["identical"] = identical
    return out


def _pair(r: dict, key: str) -> str:
    return f"{r['wall_' + key]:.1f} / {r['cpu_' + key]:.1f}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, nargs="+", default=[1, 4, 16, 64])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--preset", choices=["paper", "fast"], default="paper")
    args = parser.parse_args(argv)
    from warpflow.log import init_warp

    init_warp()
    print(f"fluid update of B {args.preset} scenes on the CPU host, ms per update of all B scenes "
          f"(mean of {args.repeats}); wall / process CPU time")
    print("| B | grains | Newton steps/scene | update: B x scalar | update: per-scene averaging | update: batched "
          "| speed-up (batched against per-scene) | averaging launches: per-scene / batched "
          "| solve in the update | host rest: per-scene / batched | solve alone: B x scalar / batched | identical |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
    for count in args.scenes:
        r = measure(count, args.repeats, args.preset)
        print(f"| {count} | {r['particles']} | {r['iterations']:.2f} | {_pair(r, 'scalar')} | {_pair(r, 'previous')} "
              f"| {_pair(r, 'batched')} | {r['wall_previous'] / r['wall_batched']:.2f}x / "
              f"{r['cpu_previous'] / r['cpu_batched']:.2f}x | {_pair(r, 'launch_previous')} ; {_pair(r, 'launch_batched')} "
              f"| {_pair(r, 'solve_batched')} | {_pair(r, 'rest_previous')} ; {_pair(r, 'rest_batched')} "
              f"| {_pair(r, 'alone_scalar')} ; {_pair(r, 'alone_batched')} | {'yes' if r['identical'] else 'NO'} |",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

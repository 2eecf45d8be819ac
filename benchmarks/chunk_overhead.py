"""Host time per chunk: what the run loop costs beside the substeps, for scenes too small to hide it.

    python benchmarks/chunk_overhead.py [--device cpu|cuda] [--chunks K] [--scenes B]

A chunk is ``numerics.chunk_steps`` (20) substeps launched as one graph, then
the flags read back, the events taken, the fluid and the writers when due
(warpflow/simulation.py).  On a GPU a chunk of a small scene takes ~0.2-0.3 ms
of device time, so the host's share of it decides the speed.  The cases are
built so that the substeps cost little (a few particles) and each piece of the
loop is switched on in turn: a dry grain; the same with force and collision
records; the paper's coupled scene cut to L = 0.01 m (19 particles: the fluid
every 1000 substeps and an output every 1 ms into a zarr store); B copies of
that in one ensemble.  The rate is wall microseconds per chunk: after a
warm-up (compilation, the first fluid solve, graph capture), the difference
between a ``run()`` of ``--chunks`` chunks and one of twice as many, over
``--chunks`` (so that what a call costs once, its final flush and checkpoint,
cancels); for the ensemble also per chunk and scene.  The last line is
``host_us_per_chunk <value of the coupled scene>``.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from dem_throughput import header  # noqa: E402

from warpflow.presets import paper_scene  # noqa: E402
from warpflow.scene import BedSpec, DomainSpec, NumericsSpec, OutputSpec, ParticleSpec, Scene  # noqa: E402


def _dry(records: bool, device: str) -> Scene:
    return Scene(
        domain=DomainSpec(length=0.02, slope=0.0),
        particles=ParticleSpec(placement="given", positions=((0.01, 0.003),), velocities=((0.0, 0.0),)),
        bed=BedSpec(placement="flat"),
        numerics=NumericsSpec(time_step=1e-6, device=device),
        output=OutputSpec(forces=records, collisions=records),
    )


def _timed(run, chunks: int, chunk_steps: int) -> float:
    """Microseconds per chunk: the slope between a call of ``chunks`` chunks and one of twice as many (what a
    ``run()`` call costs once, its final flush and checkpoint, cancels)."""
    run(steps=2 * chunk_steps * 10)  # warm-up
    walls = []
    for k in (1, 2):
        t0 = time.perf_counter()
        run(steps=k * chunks * chunk_steps)
        walls.append(time.perf_counter() - t0)
    return (walls[1] - walls[0]) / chunks * 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--chunks", type=int, default=2000)
    parser.add_argument("--scenes", type=int, default=8, help="scenes of the ensemble case")
    args = parser.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    from warpflow.ensemble import Ensemble
    from warpflow.simulation import Simulation
    from warpflow.store import ZarrWriter

    folder = Path(tempfile.mkdtemp(prefix="warpflow-chunk-overhead-"))
    rows = []
    try:
        for name, scene in (("dry grain", _dry(False, args.device)), ("dry grain + records", _dry(True, args.device))):
            sim = Simulation(scene)
            rows.append((name, 1, len(scene.particle_positions()), _timed(sim.run, args.chunks, scene.numerics.chunk_steps)))
        coupled = paper_scene(1.0).replace(domain={"length": 0.01}, numerics={"device": args.device})
        sim = Simulation(coupled)
        sim.attach(ZarrWriter(str(folder / "coupled.zarr")))
        rows.append(("coupled + store", 1, sim.model.mobile_count, _timed(sim.run, args.chunks, coupled.numerics.chunk_steps)))
        sim.close()
        scenes = [coupled.replace(numerics={"seed": k}) for k in range(args.scenes)]
        ens = Ensemble(scenes)
        ens.attach_all([ZarrWriter(str(folder / f"e{k}.zarr")) for k in range(len(scenes))])
        rows.append(("ensemble + stores", len(scenes), ens.model.mobile_count, _timed(ens.run, args.chunks, coupled.numerics.chunk_steps)))
        ens.close()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    print(header(args.device, "float64") + f"  chunks: {args.chunks}  chunk_steps: 20")
    print(f"{'case':<22} {'scenes':>6} {'particles':>9} {'us/chunk':>9} {'us/chunk/scene':>15}")
    for name, count, particles, us in rows:
        print(f"{name:<22} {count:>6} {particles:>9} {us:>9.1f} {us / count:>15.1f}")
    print(f"host_us_per_chunk {rows[2][3]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

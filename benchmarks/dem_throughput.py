"""DEM throughput: mobile particle-steps per second of a dense dry layer.

    python benchmarks/dem_throughput.py [--device cpu|cuda] [--n N ...] [--steps K]
    python benchmarks/dem_throughput.py --lammps-data FILE [--rep R] [--dt S] [--steps K]

Default scene: a dense 2D layer (hexagonal packing with 0.05 % gaps, 20 rows)
over the glued rough bed, the paper's contact parameters, dt = 1e-6 s, slope
20 deg (it shears), float64.  With ``--lammps-data`` the run starts from a
LAMMPS data file (``../shared/bench/lammps/data/base_N1000.data``), replicated
R times along x, with LAMMPS's contact parameters (the same damping force
eta v: LAMMPS's gamma = eta / m_eff), slope 25 deg, and the rate is printed
the same way (mobile particles; LAMMPS counts bed atoms too, 6 % more).

Compilation and a warm-up of 200 substeps are excluded from the timing.  The
table's last line is ``particle_steps_per_s <value for the last size>``.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from warpflow.scene import BedSpec, ContactSpec, DomainSpec, NumericsSpec, ParticleSpec, Scene  # noqa: E402
from warpflow.simulation import Simulation  # noqa: E402
from warpflow.stepper import register_cap  # noqa: E402

D = 2.18e-3


def spatial_order(positions: np.ndarray, cell: float = 2 * D) -> np.ndarray:
    """Particle order by columns of width ``cell`` along x, by height inside a column (what a spatial sort of the
    engine would give at a rebuild; here only the initial order, to measure what such a sort could gain)."""
    return np.lexsort((positions[:, 1], np.floor(positions[:, 0] / cell)))


def dense_layer(count: int, slope: float = 20.0, base_count: int = 1000, order: str = "replicas", **numerics) -> Scene:
    """A settled dense layer of about ``count`` particles over the rough bed.

    A base block of ``base_count`` particles (C = 0.45 over 16 d, L = 60 d) is
    released over the bed and settled for 0.15 s at dt = 5e-6 s on the slope,
    then replicated along x, as the LAMMPS peer does.  ``order``: the particles numbered replica by replica
    ("replicas"), by :func:`spatial_order` ("columns"), or at random ("random", seed 0: the order of a long run
    whose grains have mixed along the period, which a spatial sort at rebuilds would undo).
    """
    base = Scene(
        name="dense-layer-base",
        domain=DomainSpec(length=60 * D, slope=slope),
        particles=ParticleSpec(concentration=0.45, depth=base_count * (math.pi / 6 * D**3) / (0.45 * 60 * D * D)),
        bed=BedSpec(spacing=1.0, jitter=0.1),
        numerics=NumericsSpec(time_step=5e-6, contact_timing=numerics.get("contact_timing", "interpolated")),
    )
    key = (slope, base_count, numerics.get("contact_timing", "interpolated"))
    if key not in _SETTLED:
        sim = Simulation(base, device=numerics.get("device", "cpu"))
        sim.run(duration=0.15)
        _SETTLED[key] = (sim.positions(), sim.velocities(), sim.spins(), base.bed_positions())
    pos, vel, spin, bed = _SETTLED[key]
    rep = max(1, int(round(count / len(pos))))
    length = base.domain.length
    shift = lambda a: np.concatenate([a + [r * length, 0.0] for r in range(rep)])  # noqa: E731
    positions, velocities, spins = shift(pos), np.tile(vel, (rep, 1)), np.tile(spin, rep)
    if order != "replicas":
        index = spatial_order(positions) if order == "columns" else np.random.default_rng(0).permutation(len(positions))
        positions, velocities, spins = positions[index], velocities[index], spins[index]
    return Scene(
        name=f"dense-layer-{len(pos) * rep}",
        domain=DomainSpec(length=rep * length, slope=slope),
        particles=ParticleSpec(placement="given", positions=tuple(map(tuple, positions)), velocities=tuple(map(tuple, velocities)),
                               angular_velocities=tuple(spins), overlap_tolerance=1e-3),
        bed=BedSpec(placement="given", positions=tuple(map(tuple, shift(bed)))),
        numerics=NumericsSpec(**numerics),
    )


_SETTLED: dict = {}


def read_lammps_data(path: Path):
    """Atoms (id, type, diameter, density, x, y) and velocities of a data file."""
    lines = path.read_text().splitlines()
    atoms, velocities, section = {}, {}, None
    box = {}
    for line in lines:
        text = line.split("#")[0].strip()
        if not text:
            if line.strip().startswith("Atoms"):
                section = "atoms"
            continue
        if text.endswith("xlo xhi") or " xlo xhi" in line:
            lo, hi = map(float, text.split()[:2])
            box["x"] = (lo, hi)
            continue
        if text.startswith("Atoms"):
            section = "atoms"
            continue
        if text.startswith("Velocities"):
            section = "velocities"
            continue
        parts = text.split()
        if section == "atoms" and len(parts) >= 7:
            atoms[int(parts[0])] = (int(parts[1]), float(parts[2]), float(parts[3]), float(parts[4]), float(parts[5]))
        elif section == "velocities" and len(parts) >= 7:
            velocities[int(parts[0])] = (float(parts[1]), float(parts[2]), float(parts[6]))
    return atoms, velocities, box["x"]


def lammps_scene(path: Path, rep: int, dt: float, **numerics) -> Scene:
    atoms, velocities, (xlo, xhi) = read_lammps_data(path)
    length0 = xhi - xlo
    mobile, mobile_v, mobile_w, bed = [], [], [], []
    for r in range(rep):
        for aid in sorted(atoms):
            kind, diameter, density, x, y = atoms[aid]
            x = (x - xlo) % length0 + r * length0
            if kind == 2:
                bed.append((x, y))
            else:
                vx, vy, wz = velocities.get(aid, (0.0, 0.0, 0.0))
                mobile.append((x, y))
                mobile_v.append((vx, vy))
                mobile_w.append(wz)
    return Scene(
        name=f"lammps-chute-rep{rep}",
        domain=DomainSpec(length=rep * length0, slope=25.0),
        contact=ContactSpec(normal_stiffness=2.0e4, tangential_stiffness=1.5e3, normal_damping=0.1, tangential_damping=0.01, friction_angle=25.0),
        particles=ParticleSpec(diameter=D, density=2650.0, placement="given", positions=tuple(mobile), velocities=tuple(mobile_v), angular_velocities=tuple(mobile_w), overlap_tolerance=0.01),
        bed=BedSpec(placement="given", positions=tuple(bed)),
        numerics=NumericsSpec(time_step=dt, **numerics),
    )


def add_block_chunk_arguments(parser) -> None:
    """The CUDA chunk-launch flags (warpflow.stepper.BLOCK_CHUNK_*), shared by the GPU benchmarks."""
    parser.add_argument("--block-chunk", type=int, default=None, metavar="N",
                        help="CUDA: run a chunk of a scene (or ensemble) of at most N mobile particles as one launch of "
                             "resident blocks, a grid barrier between substeps (warpflow.stepper.BLOCK_CHUNK_MAX_PARTICLES; "
                             "0: a launch per substep; default: the package's)")
    parser.add_argument("--block-threads", type=int, default=None, metavar="T",
                        help="threads per block of that launch (warpflow.stepper.BLOCK_CHUNK_THREADS)")
    parser.add_argument("--max-blocks", type=int, default=None, metavar="B",
                        help="its most blocks (warpflow.stepper.BLOCK_CHUNK_MAX_BLOCKS; 0: the SM count; 1: one block)")
    parser.add_argument("--launch-block-dim", type=int, default=None, metavar="T",
                        help="CUDA threads per block of a launch per substep (warpflow.stepper.LAUNCH_BLOCK_DIM; 0: Warp's 256)")
    parser.add_argument("--max-registers", type=int, default=None, metavar="R",
                        help="CUDA registers a thread of the launch-per-substep kernel (warpflow.stepper.CUDA_MAX_REGISTERS; "
                             "0: the compiler's choice; default: the package's rule, warpflow.stepper.register_cap)")


def apply_block_chunk(args):
    """Set the flags of :func:`add_block_chunk_arguments` on warpflow.stepper; returns that module."""
    import warpflow.stepper as stepper_module

    for flag, name in ((args.block_chunk, "BLOCK_CHUNK_MAX_PARTICLES"), (args.block_threads, "BLOCK_CHUNK_THREADS"),
                       (args.max_blocks, "BLOCK_CHUNK_MAX_BLOCKS"), (args.launch_block_dim, "LAUNCH_BLOCK_DIM"),
                       (args.max_registers, "CUDA_MAX_REGISTERS")):
        if flag is not None:
            setattr(stepper_module, name, flag)
    return stepper_module


def block_chunk_note(stepper_module) -> str:
    return (f"block chunk up to: {stepper_module.BLOCK_CHUNK_MAX_PARTICLES} particles ({stepper_module.BLOCK_CHUNK_THREADS} "
            f"threads a block, at most {stepper_module.BLOCK_CHUNK_MAX_BLOCKS or 'SM count'} blocks); "
            f"launch block_dim {stepper_module.LAUNCH_BLOCK_DIM or 256}, registers {'auto' if stepper_module.CUDA_MAX_REGISTERS is None else stepper_module.CUDA_MAX_REGISTERS or 'uncapped'}")


def measure(scene: Scene, steps: int, device: str, warmup: int = 200, check_stability: bool = True) -> dict:
    sim = Simulation(scene, device=device, check_stability=check_stability)
    sim.run(steps=warmup)  # compiles, fills the history
    import warp as wp

    wp.synchronize_device(sim.model.device)
    rebuilds0 = sim.counters["rebuilds"]
    t0 = time.perf_counter()
    sim.run(steps=steps)
    wp.synchronize_device(sim.model.device)
    wall = time.perf_counter() - t0
    n = sim.model.mobile_count
    contacts = sim.state.contact_count.numpy().mean() if n else 0.0
    return {
        "mobile": n,
        "bed": sim.model.bed_count,
        "steps": steps,
        "wall_s": wall,
        "rate": n * steps / wall,
        "rebuilds": sim.counters["rebuilds"] - rebuilds0,
        "contacts": contacts,
        "candidates": float(sim.neighbours.candidate_count.numpy()[:n].mean()) if n else 0.0,
        "mean_u": float(sim.velocities()[:, 0].mean()) if n else 0.0,
        "launch": (f"{sim.stepper.chunk_blocks}x{sim.stepper.block_threads}" if sim.stepper.block_chunk else
                   f"step r{register_cap(sim.model)}" if sim.model.device.is_cuda else "per step"),
        "us_per_step": 1e6 * wall / steps,
        # the end state's bits (positions, velocities, spins): equal digests, the same numbers bit for bit
        "digest": hashlib.sha1(b"".join(np.ascontiguousarray(a).tobytes() for a in (
            sim.state.positions.numpy(), sim.state.velocities.numpy(), sim.state.spins.numpy()))).hexdigest()[:10],
    }


def header(device: str, precision: str) -> str:
    import warp as wp

    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent).stdout.strip()
    except OSError:
        commit = "unknown"
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    name = device
    if device.startswith("cuda"):
        name = f"{device} ({wp.get_device(device).name})"
    return (
        f"# machine: {platform.node()} {cpu}, {__import__('os').cpu_count()} cpus\n"
        f"# device: {name}  precision: {precision}  warp: {wp.__version__}  commit: {commit}  date: {time.strftime('%Y-%m-%d')}"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--n", type=int, nargs="+", default=None, help="mobile particle counts")
    parser.add_argument("--steps", type=int, default=None, help="timed substeps (default: about 2e7 particle-steps on CPU, 4e8 on CUDA, at least 200)")
    parser.add_argument("--precision", default="float64", choices=["float64", "float32"])
    parser.add_argument("--chunk-steps", type=int, default=20)
    parser.add_argument("--cpu-threads", type=int, default=0, help="CPU threads per substep (0: every core from 4096 particles on)")
    parser.add_argument("--skin", type=float, default=0.2)
    parser.add_argument("--lammps-data", type=Path, default=None)
    parser.add_argument("--rep", type=int, nargs="+", default=[1], help="replications along x of the LAMMPS state")
    parser.add_argument("--dt", type=float, default=1e-6)
    parser.add_argument("--contact-timing", default="interpolated", choices=["interpolated", "step"],
                        help="numerics.contact_timing ('step' is the first session's engine)")
    parser.add_argument("--order", default="replicas", choices=["replicas", "columns", "random"],
                        help="the dense layer's particle numbering: replica by replica, by columns of 2 d (a spatial sort), "
                             "at random (a long run's mixed order)")
    parser.add_argument("--no-stability-check", action="store_true", help="compile out the instability check (to measure its cost)")
    add_block_chunk_arguments(parser)
    args = parser.parse_args(argv)
    stepper_module = apply_block_chunk(args)
    import warp as wp

    wp.config.quiet = True
    numerics = dict(device=args.device, precision=args.precision, chunk_steps=args.chunk_steps, skin=args.skin, cpu_threads=args.cpu_threads, contact_timing=args.contact_timing)
    if args.lammps_data is not None:
        cases = [(f"lammps x{r}", lammps_scene(args.lammps_data, r, args.dt, **numerics)) for r in args.rep]
    else:
        sizes = args.n or ([1000, 10000, 100000] if args.device == "cpu" else [1000, 10000, 100000, 1000000, 4000000])
        cases = [(f"dense {n}", dense_layer(n, time_step=args.dt, order=args.order, **numerics)) for n in sizes]
    print(header(args.device, args.precision) + f"  cpu_threads: {args.cpu_threads or 'auto'}  chunk_steps: {args.chunk_steps}  stability check: {'off' if args.no_stability_check else 'on'}"
          f"  {block_chunk_note(stepper_module)}")
    print(f"{'case':<16} {'mobile':>9} {'bed':>7} {'steps':>7} {'wall_s':>8} {'rebuilds':>8} {'Z':>5} {'<u> m/s':>8} {'particle_steps/s':>17} {'us/step':>8} {'launch':>9} {'digest':>10}")
    last = 0.0
    for name, scene in cases:
        n = len(scene.particle_positions())
        target = 2e7 if args.device == "cpu" else 4e8  # particle-steps per size (~1-2 s each)
        steps = args.steps or max(200, int(target / max(n, 1)))
        r = measure(scene, steps, args.device, check_stability=not args.no_stability_check)
        last = r["rate"]
        print(f"{name:<16} {r['mobile']:>9} {r['bed']:>7} {r['steps']:>7} {r['wall_s']:>8.3f} {r['rebuilds']:>8} {r['contacts']:>5.2f} {r['mean_u']:>8.3f} {r['rate']:>17.4g} {r['us_per_step']:>8.2f} {r['launch']:>9} {r['digest']:>10}", flush=True)
    print(f"particle_steps_per_s {last:.4g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""``warpflow run`` and ``warpflow resume``, registered on :mod:`warpflow.cli` by :func:`add_commands`.

Both run a scene into its store with checkpoints (``warpflow.runs``); ``resume``
continues a store from its last checkpoint, bit-identically.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from warpflow import cli  # the shared errors, argument types and scene loading (cli imports this module lazily)

__all__ = ["add_commands", "run", "resume", "execute"]


def checkpoint_flags(parser: argparse.ArgumentParser, seconds) -> None:
    from warpflow.store.writer import DEFAULT_CHECKPOINT_WALL_INTERVAL

    parser.add_argument("--checkpoint-every", type=seconds, default=None, metavar="S",
                        help="write a checkpoint every S simulated seconds (default: only by wall time, at the start and at the end)")
    parser.add_argument("--checkpoint-wall", type=seconds, default=DEFAULT_CHECKPOINT_WALL_INTERVAL, metavar="S",
                        help=f"write a checkpoint every S wall seconds (default {DEFAULT_CHECKPOINT_WALL_INTERVAL:g})")



def add_commands(sub, epilog: str, global_flags, *, seconds, device) -> None:
    """Register ``run`` and ``resume`` on the subparsers ``sub``."""
    run_parser = sub.add_parser("run", help="run a scene and write a zarr store and the figures", epilog=epilog)
    run_parser.add_argument("scene", help="preset name or TOML file")
    run_parser.add_argument("--duration", type=seconds, default=0.05, help="simulated seconds, > 0 (default 0.05)")
    run_parser.add_argument("--device", type=device, default=None, help="cpu, cuda or cuda:N (default: the scene's)")
    run_parser.add_argument("--out", default=None, help="store path (default: the scene's output.path, else runs/<scene>.zarr)")
    run_parser.add_argument("--overwrite", action="store_true", help="replace an existing warpflow store at --out (nothing else is ever replaced)")
    run_parser.add_argument("--no-figures", action="store_true", help="do not write the figures")
    run_parser.add_argument("--no-progress", action="store_true", help="no progress bar (on a terminal) or progress lines (elsewhere)")
    checkpoint_flags(run_parser, seconds)
    run_parser.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                     help="set a scene field (repeatable; the value a TOML literal), validated as in a scene file")
    global_flags(run_parser, defaults=False)
    run_parser.set_defaults(func=run)

    resume_parser = sub.add_parser("resume", help="continue a run from the last checkpoint of its store, in the same store", epilog=epilog)
    resume_parser.add_argument("store", help="a store written by warpflow run")
    resume_parser.add_argument("--duration", type=seconds, default=None,
                        help="simulated seconds from the checkpoint (default: up to where the interrupted run was going)")
    resume_parser.add_argument("--device", type=device, default=None, help="cpu, cuda or cuda:N (default: the store's; the same kind for bit-identity)")
    resume_parser.add_argument("--no-figures", action="store_true", help="do not write the figures")
    resume_parser.add_argument("--no-progress", action="store_true", help="no progress bar or progress lines")
    checkpoint_flags(resume_parser, seconds)
    global_flags(resume_parser, defaults=False)
    resume_parser.set_defaults(func=resume)


def run(args) -> int:
    from warpflow.simulation import Simulation
    from warpflow.store import ZarrWriter

    from warpflow.sweep.fields import apply_assignments

    log = cli._log()
    scene = cli._with_device(apply_assignments(cli.load_scene(args.scene), args.set), args.device)
    steps = cli._steps(scene, args.duration)
    if args.out:
        out = Path(args.out)
    elif scene.output.path:
        out = Path(scene.output.path)
    else:
        out = Path("runs") / f"{cli._safe_name(scene.name)}.zarr"
    refusal = cli.output_refusal(out, args.overwrite)
    if refusal:
        raise cli.CommandError(refusal)
    figures_dir = out.with_name(out.stem + "-figures")
    sim = Simulation(scene)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = ZarrWriter(out, overwrite=args.overwrite, checkpoint_interval=args.checkpoint_every,
                        checkpoint_wall_interval=args.checkpoint_wall)
    sim.plan(steps)  # the t = 0 checkpoint written at attach knows where the run is going
    sim.attach(writer)
    log.info(f"scene {scene.name}: {len(scene.particle_positions())} particles, {len(scene.bed_positions())} bed, "
             f"L = {scene.domain.length:.4g} m, slope {scene.domain.slope} deg, dt = {scene.numerics.time_step:g} s, "
             f"{'fluid depth %.4g m' % scene.fluid.depth if scene.fluid else 'dry'}; device {scene.numerics.device}; "
             f"{steps} substeps")
    return execute(sim, writer, steps, out, figures_dir, args)


def resume(args) -> int:
    from warpflow.simulation import Simulation
    from warpflow.store import ZarrWriter, is_store

    log = cli._log()
    out = Path(args.store)
    if not is_store(out):
        raise cli.CommandError(f"resume {out}: not a warpflow store (warpflow run writes one)")
    try:
        sim = Simulation.from_checkpoint(out, device=args.device)
    except FileNotFoundError as error:
        raise cli.CommandError(f"resume {out}: {error}; start it again with warpflow run ... --out {out} --overwrite") from None
    if args.duration is None:
        steps = max(0, sim.planned_end_step - sim.step)
    else:
        steps = cli._steps(sim.scene, args.duration)
    writer = ZarrWriter(out, resume=True, checkpoint_interval=args.checkpoint_every, checkpoint_wall_interval=args.checkpoint_wall)
    sim.attach(writer)
    log.info(f"resuming {out} at step {sim.step} (t = {sim.time:.6g} s): {steps} substeps to go")
    return execute(sim, writer, steps, out, out.with_name(out.stem + "-figures"), args)


def execute(sim, writer, steps: int, out: Path, figures_dir: Path, args) -> int:
    """Run ``steps`` substeps with ``writer`` attached; the messages and the exit status of ``run`` and ``resume``."""
    from warpflow.simulation import SimulationError

    log = cli._log()
    progress = not args.no_progress and log.isEnabledFor(logging.INFO)  # off with -q
    try:
        result = sim.run(steps=steps, progress=progress)
    except SimulationError as error:
        writer.close()
        print(f"warpflow: error: run stopped: {' '.join(str(error).split())}; the store {out} keeps everything written before the stop",
              file=sys.stderr)
        return cli.EXIT_STOPPED
    except (ValueError, MemoryError) as error:  # raised from inside the run (not a RunStatus): still a stop
        if args.debug:
            import traceback

            traceback.print_exc()
        writer.close()
        print(f"warpflow: error: run stopped at step {sim.step} (t = {sim.time:.6g} s): {cli._one_line(error).removeprefix('warpflow: error: ')}; "
              f"the store {out} keeps everything written before the stop", file=sys.stderr)
        return cli.EXIT_STOPPED
    except KeyboardInterrupt as interrupt:
        writer.close()
        terminated = cli._is_terminated(interrupt)
        where = ("its last checkpoint (stopped mid-chunk by a second signal)" if sim.torn
                 else "a checkpoint at the stop")
        print(f"warpflow: {'terminated (SIGTERM)' if terminated else 'interrupted'} at t = {sim.time:.6g} s; the store "
              f"{out} keeps everything written so far; warpflow resume {out} goes on from {where}", file=sys.stderr)
        return cli.EXIT_TERMINATED if terminated else cli.EXIT_INTERRUPTED
    writer.close()
    t = result.timings
    log.info(f"{result.message}: simulated {result.simulated_time:.4g} s in {result.wall_time:.1f} s wall "
             f"(dem {t['dem']:.1f} s, rebuild {t['rebuild']:.2f} s, fluid {t['fluid']:.2f} s, output {t['output']:.2f} s); "
             f"{result.rebuilds} rebuilds, {result.fluid_solves} fluid solves ({result.fluid_iterations} Newton iterations)")
    log.info(f"store: {out}")
    if not args.no_figures:
        from warpflow.figures import plot_all

        figures = plot_all(out, figures_dir)
        log.info(f"figures: {len(figures)} PNG in {figures_dir}")
    return cli.EXIT_OK



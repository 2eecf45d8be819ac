"""``warpflow sweep`` and ``warpflow plot-sweep``, registered on :mod:`warpflow.cli` by :func:`add_commands`.

::

    warpflow sweep SWEEP [--scheduler ADDRESS] [--device D] [--out STORE] [--workers N] [--dry-run]
    warpflow sweep --list
    warpflow plot-sweep SWEEP_STORE [--out DIR]

SWEEP is a preset sweep (``--list``) or a TOML sweep file (``docs/sweeps.md``).
Exit status as for ``warpflow run``: 2 refused before any compute (a bad
sweep file or point, an output that is not this sweep, ...: one line); 3 some
points failed (each recorded in the index with its message; the others ran).
"""

from __future__ import annotations

import sys
from pathlib import Path

from warpflow.argtypes import whole_number

__all__ = ["add_commands", "sweep_command", "plot_sweep_command", "list_sweeps"]


#: argparse type: a whole number of workers >= 1
_workers = whole_number(1, "a whole number of workers")


def add_commands(sub, epilog: str, flags, device) -> None:
    """Register ``sweep`` and ``plot-sweep`` on the CLI's subparsers ``sub``; ``flags(parser)`` adds the global
    flags, ``device`` is the CLI's argparse type of a device name."""
    sweep = sub.add_parser("sweep", help="run a sweep of a scene over axes of its fields on dask.distributed (docs/sweeps.md)",
                           epilog=epilog)
    sweep.add_argument("sweep", nargs="?", help="a sweep TOML file or a preset sweep (--list)")
    sweep.add_argument("--list", action="store_true", help="list the preset sweeps")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a running dask scheduler (default: a LocalCluster here)")
    sweep.add_argument("--device", type=device, default=None, help="cpu, cuda or cuda:N for every point (default: the scenes')")
    sweep.add_argument("--out", default=None, help="the sweep's zarr hierarchy (default runs/<name>.zarr; the same sweep's is continued)")
    sweep.add_argument("--workers", type=_workers, default=None, help="LocalCluster workers (default: one per core on the CPU, one on CUDA)")
    sweep.add_argument("--dry-run", action="store_true", help="validate every point and list them; run nothing")
    flags(sweep)
    sweep.set_defaults(func=sweep_command)

    plot = sub.add_parser("plot-sweep", help="Fig 5 over a sweep (q*, C, tau_f/tau_p against tau*) as PNG", epilog=epilog)
    plot.add_argument("store", metavar="SWEEP_STORE", help="a sweep's hierarchy (written by warpflow sweep)")
    plot.add_argument("--out", default=None, help="figure folder (default <store>-figures)")
    flags(plot)
    plot.set_defaults(func=plot_sweep_command)


def list_sweeps(stream=None) -> None:
    """Print the preset sweeps: name, points, base scene, duration, description."""
    from warpflow.sweep.spec import load_sweep, preset_sweeps

    stream = stream or sys.stdout
    for name in preset_sweeps():
        spec = load_sweep(name)
        shape = " x ".join(f"{d} {n}" for d, n in zip(spec.dims, spec.shape))
        print(f"{name:<18} {spec.size:>3} points ({shape})  scene {spec.scene}  {spec.duration:g} s each  {spec.description}",
              file=stream)


def sweep_command(args) -> int:
    """``warpflow sweep``: refuse a bad sweep or output in one line, else run it; 3 when some points failed."""
    from warpflow.cli import EXIT_OK, EXIT_STOPPED, CommandError
    from warpflow.log import get_logger
    from warpflow.sweep.hierarchy import out_refusal
    from warpflow.sweep.runner import plan, sweep

    if args.list:
        list_sweeps()
        return EXIT_OK
    if not args.sweep:
        raise CommandError("sweep: give SWEEP, a sweep TOML file or a preset sweep (warpflow sweep --list lists them)")
    spec, points = plan(args.sweep, args.device)
    out = Path(args.out) if args.out else Path("runs") / f"{spec.name}.zarr"
    if args.dry_run:
        for p in points:
            print(f"{p.id}  {p.label()}  {p.steps} substeps  {len(p.scene.particle_positions())} particles")
        print(f"{len(points)} points valid; would write {out}")
        return EXIT_OK
    refusal = out_refusal(out, spec)
    if refusal:
        raise CommandError(f"--out {refusal}")
    report = sweep(spec, out, device=args.device, scheduler=args.scheduler, workers=args.workers)
    log = get_logger("sweep")
    log.info(f"sweep {spec.name}: {report.done} done, {report.failed} failed, {report.skipped} already done, "
             f"in {report.wall_time:.1f} s on {report.workers} workers; {out}")
    if report.failed:
        first_id, label, message = report.failures[0]
        print(f"warpflow: error: {report.failed} of {report.points} points failed (each recorded in the index with its message; "
              f"run the sweep again to retry them); first: {first_id} ({label}): {' '.join(message.split())}", file=sys.stderr)
        return EXIT_STOPPED
    return EXIT_OK


def plot_sweep_command(args) -> int:
    """``warpflow plot-sweep``: the sweep figures of a sweep's hierarchy; prints their paths."""
    from warpflow.cli import EXIT_OK, CommandError
    from warpflow.sweep.figures import plot_sweep
    from warpflow.sweep.hierarchy import is_sweep

    store = Path(args.store)
    if not store.exists():
        raise CommandError(f"SWEEP_STORE {store}: no such sweep (a folder written by warpflow sweep)")
    if not is_sweep(store):
        raise CommandError(f"SWEEP_STORE {store}: not a warpflow sweep (a folder written by warpflow sweep)")
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not out.is_dir():
        raise CommandError(f"--out {out}: a file, not a folder")
    for path in plot_sweep(store, out):
        print(path)
    return EXIT_OK

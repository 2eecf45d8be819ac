"""``warpflow export`` and ``warpflow animate``, registered on :mod:`warpflow.cli` by :func:`add_commands`.

A user error is a ``ValueError`` (the CLI prints it as one ``warpflow: error:`` line, exit 2).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from warpflow.argtypes import whole_number

__all__ = ["add_commands", "export_command", "animate_command", "output_count", "window_length"]


#: argparse type: a whole number >= 1 (--every, --fps)
output_count = whole_number(1)


def window_length(text: str) -> float:
    """argparse type: a finite length > 0 [m] (--window)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a length in m > 0") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite length in m > 0")
    return value


def add_commands(sub, epilog: str, flags) -> None:
    """Register ``export`` and ``animate`` on the CLI's subparsers ``sub``; ``flags(parser)`` adds the global flags."""
    from warpflow.export import FORMATS

    export = sub.add_parser("export", epilog=epilog,
                            help="particle frames, bed and fluid profile for ParaView (vtu), OVITO/HOOMD (gsd), XYZ")
    export.add_argument("store")
    export.add_argument("--format", required=True, choices=FORMATS,
                        help="vtu (open run.pvd in ParaView), gsd (OVITO, HOOMD), xyz (extended XYZ: OVITO, ASE)")
    export.add_argument("--out", default=None, help="folder (default <store>-<format>)")
    export.add_argument("--every", type=output_count, default=1, help="every K-th output (default 1)")
    animate = sub.add_parser("animate", epilog=epilog,
                             help="an animation of the particles coloured by speed beside the fluid profile")
    animate.add_argument("store")
    animate.add_argument("--out", default=None,
                         help="FILE.mp4 (needs ffmpeg) or FILE.gif (default <store>.mp4 with ffmpeg, else .gif)")
    animate.add_argument("--every", type=output_count, default=None, help="every K-th output (default: at most 200 frames)")
    animate.add_argument("--fps", type=output_count, default=20, help="frames per second (default 20)")
    animate.add_argument("--window", type=window_length, default=None,
                         help="x window shown [m] (default 4 scene heights, at most L)")
    for parser, func in ((export, export_command), (animate, animate_command)):
        flags(parser)
        parser.set_defaults(func=func)


def _open(path: str):
    """The store at ``path``, or a ValueError saying why it is not one."""
    from warpflow.store import is_store, open_store

    store = Path(path)
    if not store.exists():
        raise ValueError(f"STORE {store}: no such store (a folder written by warpflow run)")
    if not is_store(store):
        raise ValueError(f"STORE {store}: not a warpflow store (a folder written by warpflow run)")
    opened = open_store(store)
    missing = opened.not_recorded("particles/position")
    if missing is not None:
        raise ValueError(f"STORE {store}: holds no particles ({missing.advice})")
    return opened


def export_command(args) -> int:
    """``warpflow export``: prints the files written, the one to open first."""
    from warpflow.export import export

    store = _open(args.store)
    try:
        files = export(store, args.format, args.out, every=args.every)
    except ImportError as error:  # meshio or gsd missing: the message says which extra installs it
        raise ValueError(str(error)) from None
    print(f"{files[0]}  ({len(files)} files in {files[0].parent})")
    return 0


def animate_command(args) -> int:
    """``warpflow animate``: prints the file written."""
    from warpflow.export import animate

    store = _open(args.store)
    print(animate(store, args.out, every=args.every, fps=args.fps, window=args.window))
    return 0

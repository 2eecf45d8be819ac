"""Command line: ``warpflow run | plot | scenes | accuracy``.

    warpflow [-q | -v] [--debug] [--version] COMMAND ...
    warpflow run SCENE [--duration S] [--device cpu|cuda|cuda:N] [--out STORE] [--overwrite] [--no-figures] [--no-progress]
                 [--set SECTION.FIELD=VALUE ...]
    warpflow plot STORE [--out DIR]
    warpflow summary STORE [--json]
    warpflow scenes [--export DIR]
    warpflow accuracy SCENE [--quick] [--device cpu|cuda] [--out DIR]
    warpflow sweep SWEEP [--scheduler ADDRESS] [--device D] [--out STORE] [--workers N] [--dry-run] | --list
    warpflow plot-sweep SWEEP_STORE [--out DIR]
    warpflow export STORE --format vtu|gsd|xyz [--out DIR] [--every K]
    warpflow animate STORE [--out FILE.mp4|FILE.gif] [--every K] [--fps N] [--window M]
    warpflow validate frey2014 [--run 6|14|20 ...] [--duration S] [--device D] [--out DIR] [--length L_OVER_D] [--seed N]
                      [--set SECTION.FIELD=VALUE ...]

SCENE is a preset name (``warpflow scenes`` lists them) or a TOML file.

Messages go to stderr through the ``warpflow`` logger (:mod:`warpflow.log`):
``-q`` warnings and errors only, default also information and the progress,
``-v`` also debug messages and Warp's own output.  Command output (the list
of ``scenes``, the figure paths of ``plot``) goes to stdout.

Exit status (:data:`EXIT_CODES`): 0 done; 2 refused, with one line
``warpflow: error: <what, the field or argument, the value, what is allowed>``
on stderr and nothing computed or written (a bad scene, argument, path or
device); 3 a run that started and stopped early (instability, contact-slot
overflow, fluid non-convergence), with the diagnosis on one line and the
store keeping everything written up to the stop; 130 interrupted (Ctrl-C),
143 terminated (SIGTERM), both at the end of a chunk with a checkpoint there.
``--debug`` adds the traceback to an error.
"""

from __future__ import annotations

import argparse
import errno
import math
import sys
import tomllib
from pathlib import Path

__all__ = ["main", "load_scene", "CommandError", "EXIT_CODES", "versions"]

EXIT_OK = 0
EXIT_REFUSED = 2
EXIT_STOPPED = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143

#: what each exit status of ``warpflow`` means
EXIT_CODES = {
    EXIT_OK: "done",
    EXIT_REFUSED: "refused before any compute: a bad scene, argument, path or device (one line on stderr)",
    EXIT_STOPPED: "a run stopped early (instability, overflow, fluid non-convergence); the store keeps what was written",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C); the store keeps what was written and a checkpoint at the stop",
    EXIT_TERMINATED: "terminated (SIGTERM, e.g. a batch scheduler); the store keeps what was written and a checkpoint at the stop",
}

#: largest run in substeps a --duration may ask for (2^53: exact as a float)
MAX_STEPS = 2**53


class CommandError(ValueError):
    """An error the user caused on the command line; its message is the whole ``warpflow: error:`` line."""


def _log():
    from warpflow.log import get_logger

    return get_logger()


# --------------------------------------------------------------------------- scenes


def load_scene(name: str):
    """A preset by name, or a validated scene from a TOML file.

    Raises:
        FileNotFoundError: a ``.toml`` name that does not exist.
        SceneError: neither a preset nor a file, not a TOML file, or a scene
            the loader refuses (the message starts with the file's path).
        OSError: the file exists but cannot be read.
    """
    from warpflow.presets import PRESETS, preset
    from warpflow.scene import Scene, SceneError

    if name in PRESETS:
        return preset(name)
    path = Path(name)
    if path.suffix != ".toml" and not path.exists():
        raise SceneError(f"scene {name!r}: neither a preset ({', '.join(PRESETS)}) nor a TOML file")
    if not path.exists():
        raise FileNotFoundError(errno.ENOENT, f"no such scene file (SCENE is a preset: {', '.join(PRESETS)}, or a TOML file)", str(path))
    if path.is_dir():
        raise SceneError(f"scene {name!r}: a folder, not a TOML scene file")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise SceneError(f"scene file {path}: not UTF-8 text (byte {error.start}); a scene is a TOML file") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise SceneError(f"scene file {path}: not valid TOML: {error}") from None
    try:
        return Scene.from_dict(data)
    except SceneError as error:
        raise SceneError(f"scene file {path}: {error}") from error


def _finite_positive(what: str):
    """argparse type: a finite number > 0 (``what`` names its unit)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: must be a number of {what}") from None
        if not math.isfinite(value) or value <= 0.0:
            raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number of {what} > 0")
        return value

    return parse


def _device_name(text: str) -> str:
    """argparse type: cpu, cuda or cuda:N."""
    if text == "cpu" or text == "cuda" or (text.startswith("cuda:") and text[5:].isdigit()):
        return text
    raise argparse.ArgumentTypeError(f"{text!r}: must be cpu, cuda or cuda:N")


def _with_device(scene, device: str | None):
    """The scene on ``device`` (the --device argument, else the scene's own), refused where the device does not exist."""
    if device:
        scene = scene.replace(numerics={"device": device})
    name = scene.numerics.device
    if name.startswith("cuda"):
        import warp as wp

        from warpflow.model import init_warp

        init_warp()
        where = "--device" if device else "numerics.device"
        count = wp.get_cuda_device_count()
        if count == 0:
            raise CommandError(f"{where} {name}: no CUDA device is available here (Warp sees only the CPU); use cpu")
        index = int(name[5:]) if name.startswith("cuda:") else 0
        if index >= count:
            raise CommandError(f"{where} {name}: this machine has {count} CUDA device{'s' if count > 1 else ''} "
                               f"(cuda:0{f' .. cuda:{count - 1}' if count > 1 else ''})")
        from warpflow.scene.memory import format_bytes

        needed, total = scene.memory_estimate(), wp.get_device(name).total_memory
        if total and needed > total:
            raise CommandError(f"scene size: about {format_bytes(needed)} of device memory needed but {name} has "
                               f"{format_bytes(total)}; reduce domain.length, particles.depth or particles.concentration")
    return scene


def _steps(scene, duration: float) -> int:
    """Substeps of ``duration``, refused when it is less than one substep or absurdly many."""
    dt = scene.numerics.time_step
    steps = duration / dt
    if not math.isfinite(steps) or steps > MAX_STEPS:
        raise CommandError(f"--duration {duration:g}: {steps:.3g} substeps of dt = {dt:g} s; at most 2^53 substeps")
    if round(steps) < 1:
        raise CommandError(f"--duration {duration:g}: less than one substep dt = {dt:g} s (numerics.time_step); "
                           f"must be at least {dt:g} s")
    return int(round(steps))


# --------------------------------------------------------------------------- commands


def _safe_name(name: str) -> str:
    """A scene name as one file-name component (no separators, no leading dots)."""
    import re

    safe = re.sub(r"[^A-Za-z0-9._+-]", "_", name).lstrip(".")
    return safe or "scene"


def output_refusal(out: Path, overwrite: bool) -> str | None:
    """Why ``out`` may not be written, or None: only a warpflow store is ever replaced, and only with --overwrite."""
    from warpflow.store import is_store

    if not (out.exists() or out.is_symlink()):
        return None
    if is_store(out):
        if overwrite:
            return None
        return (f"--out {out}: a warpflow store is already there; pass --overwrite to replace it, "
                f"or choose another --out")
    kind = "folder" if out.is_dir() else "file"
    return (f"--out {out}: a {kind} that is not a warpflow store is already there; warpflow never deletes it "
            f"(--overwrite replaces warpflow stores only); choose another --out")


def _plot(args) -> int:
    from warpflow.figures import plot_all

    from warpflow.store import is_store

    store = Path(args.store)
    if not store.exists():
        raise CommandError(f"STORE {store}: no such store (a folder written by warpflow run)")
    if not is_store(store):
        raise CommandError(f"STORE {store}: not a warpflow store (a folder written by warpflow run)")
    out = Path(args.out) if args.out else store.with_name(store.stem + "-figures")
    figures = plot_all(store, out)
    for f in figures:
        print(f)
    return EXIT_OK


def _summary(args) -> int:
    from warpflow.store import is_store

    store = Path(args.store)
    if not store.exists():
        raise CommandError(f"STORE {store}: no such store (a folder written by warpflow run)")
    if not is_store(store):
        raise CommandError(f"STORE {store}: not a warpflow store (a folder written by warpflow run)")
    from warpflow.analysis.summary import format_summary, summary

    result = summary(store)
    if args.json:
        import json

        print(json.dumps(result, indent=2, allow_nan=False))
    else:
        print(format_summary(result))
    return EXIT_OK


def _scenes(args) -> int:
    from warpflow.presets import PRESETS, preset

    if args.export:
        folder = Path(args.export)
        if folder.exists() and not folder.is_dir():
            raise CommandError(f"--export {folder}: a file, not a folder")
        clashes = [folder / f"{name}.toml" for name in PRESETS if (folder / f"{name}.toml").exists()]
        if clashes:
            raise CommandError(f"--export {folder}: {clashes[0]} exists; it is not replaced (choose another folder)")
    for name in PRESETS:
        scene = preset(name)
        fluid = f"fluid h = {scene.fluid.depth * 100:.3g} cm" if scene.fluid else "dry"
        print(f"{name:<14} {len(scene.particle_positions()):>5} particles  L = {scene.domain.length:.4g} m  slope {scene.domain.slope:g} deg  {fluid}")
        if args.export:
            Path(args.export).mkdir(parents=True, exist_ok=True)
            scene.save(Path(args.export) / f"{name}.toml")
    return EXIT_OK


def _accuracy(args) -> int:
    from warpflow.accuracy import accuracy_report

    scene = _with_device(load_scene(args.scene), args.device)
    scene = scene.replace(output={"forces": False, "collisions": False})
    out = Path(args.out) if args.out else Path("runs") / f"{_safe_name(scene.name)}-accuracy"
    if out.exists() and not out.is_dir():
        raise CommandError(f"--out {out}: a file, not a folder")
    accuracy_report(scene, quick=args.quick, out_dir=out, spin_up=args.spin_up, window=args.window)
    _log().info(f"wrote {out / 'accuracy.csv'} and {out / 'work_precision.png'}")
    return EXIT_OK


# --------------------------------------------------------------------------- parser


def versions() -> str:
    """``warpflow X (warp Y, numpy Z, zarr W, python V)``, from the installed distributions (nothing imported)."""
    import importlib.metadata
    import platform

    def version(distribution: str) -> str:
        try:
            return importlib.metadata.version(distribution)
        except importlib.metadata.PackageNotFoundError:
            return "not installed"

    return (f"warpflow {version('warpflow')} (warp {version('warp-lang')}, numpy {version('numpy')}, "
            f"zarr {version('zarr')}, python {platform.python_version()})")


class _VersionAction(argparse.Action):
    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings=option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(versions())
        parser.exit(0)


class _Parser(argparse.ArgumentParser):
    """argparse with its errors as the one ``warpflow: error:`` line (no usage block)."""

    def error(self, message: str):
        command = self.prog.removeprefix("warpflow").strip()
        self.exit(EXIT_REFUSED, f"warpflow: error: {command + ': ' if command else ''}{message} (see {self.prog} --help)\n")


_EPILOG = (
    "exit status: 0 done; 2 refused before any compute (a bad scene, argument, path or device: one line "
    "'warpflow: error: ...' on stderr); 3 a run stopped early (the diagnosis on one line; the store keeps "
    "everything written); 130 interrupted (Ctrl-C), 143 terminated (SIGTERM): a checkpoint at the stop, "
    "warpflow resume goes on. --debug adds the traceback."
)


def _global_flags(parser: argparse.ArgumentParser, defaults: bool) -> None:
    """-q, -v, --debug; on the subcommands too (``warpflow run X -v``), without overriding the main parser's."""
    d = (lambda value: value) if defaults else (lambda value: argparse.SUPPRESS)
    parser.add_argument("-q", "--quiet", action="store_true", default=d(False), help="warnings and errors only (no progress)")
    parser.add_argument("-v", "--verbose", action="store_true", default=d(False),
                        help="debug messages and Warp's own output (banner, module loads, CUDA driver)")
    parser.add_argument("--debug", action="store_true", default=d(False), help="show the traceback of an error")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="warpflow", description="DEM-flow coupled debris-flow simulation on Warp", epilog=_EPILOG)
    parser.add_argument("--version", action=_VersionAction, help="print the versions of warpflow, Warp, numpy, zarr and exit")
    _global_flags(parser, defaults=True)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    seconds = _finite_positive("seconds")

    from warpflow.run_commands import add_commands as add_run_commands  # run, resume

    add_run_commands(sub, _EPILOG, _global_flags, seconds=seconds, device=_device_name)

    plot = sub.add_parser("plot", help="write the paper's figures from a store", epilog=_EPILOG)
    plot.add_argument("store")
    plot.add_argument("--out", default=None, help="figure folder (default <store>-figures)")
    _global_flags(plot, defaults=False)
    plot.set_defaults(func=_plot)

    summary = sub.add_parser("summary", help="the run's results with their statistical errors (docs/summary.md)", epilog=_EPILOG)
    summary.add_argument("store")
    summary.add_argument("--json", action="store_true", help="one JSON object on stdout, for scripts (null where a value is missing)")
    _global_flags(summary, defaults=False)
    summary.set_defaults(func=_summary)

    scenes = sub.add_parser("scenes", help="list the preset scenes", epilog=_EPILOG)
    scenes.add_argument("--export", default=None, help="write each preset as TOML into this folder (existing files are never replaced)")
    _global_flags(scenes, defaults=False)
    scenes.set_defaults(func=_scenes)

    accuracy = sub.add_parser("accuracy", help="error against run time for dt, fluid update interval, layers, precision", epilog=_EPILOG)
    accuracy.add_argument("scene", help="preset name or TOML file")
    accuracy.add_argument("--quick", action="store_true", help="reduced ladder, a few minutes on CPU")
    accuracy.add_argument("--device", type=_device_name, default=None, help="cpu, cuda or cuda:N (default: the scene's)")
    accuracy.add_argument("--out", default=None, help="output folder (default runs/<scene>-accuracy)")
    accuracy.add_argument("--spin-up", type=seconds, default=None, help="spin-up before branching [s]")
    accuracy.add_argument("--window", type=seconds, default=None, help="averaging window of each rung [s]")
    _global_flags(accuracy, defaults=False)
    accuracy.set_defaults(func=_accuracy)

    from warpflow.sweep.commands import add_commands as add_sweep_commands  # sweep, plot-sweep

    add_sweep_commands(sub, _EPILOG, lambda parser: _global_flags(parser, defaults=False), device=_device_name)

    from warpflow.export.command import add_commands  # export, animate

    add_commands(sub, _EPILOG, lambda parser: _global_flags(parser, defaults=False))

    from warpflow.validation.command import add_validate_parser  # validate frey2014

    add_validate_parser(sub, seconds=seconds, device=_device_name, epilog=_EPILOG, global_flags=_global_flags)
    return parser


# --------------------------------------------------------------------------- errors


def _user_errors() -> tuple[type[BaseException], ...]:
    """What a user can cause, shown as one line: scene, argument, path, device and size errors."""
    from warpflow.scene import SceneError

    return (SceneError, CommandError, ValueError, OSError, MemoryError)


def _stopped_errors() -> tuple[type[BaseException], ...]:
    from warpflow.records import SimulationError

    return (SimulationError,)


def _one_line(error: BaseException) -> str:
    """The ``warpflow: error:`` line of an error."""
    if isinstance(error, OSError) and error.filename is not None:
        text = f"{error.filename}: {error.strerror or error}"
        if error.filename2 is not None:
            text += f" ({error.filename2})"
    elif isinstance(error, MemoryError):
        text = f"out of memory{': ' + str(error) if str(error) else ''} (the scene is too large for this machine)"
    else:
        text = str(error) or type(error).__name__
    return "warpflow: error: " + " ".join(text.split())


def _is_terminated(interrupt: BaseException) -> bool:
    from warpflow.interrupts import Terminated

    return isinstance(interrupt, Terminated)


def main(argv=None) -> int:
    """Run the command line; returns the exit status (:data:`EXIT_CODES`)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # --help, --version, or an argument error already printed
        return exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else EXIT_REFUSED)
    if args.quiet and args.verbose:
        print("warpflow: error: -q and -v exclude each other", file=sys.stderr)
        return EXIT_REFUSED
    from warpflow.log import configure

    configure(-1 if args.quiet else (1 if args.verbose else 0))
    try:
        return args.func(args)
    except KeyboardInterrupt as interrupt:
        if args.debug:
            import traceback

            traceback.print_exc()
        terminated = _is_terminated(interrupt)
        print(f"warpflow: {'terminated (SIGTERM)' if terminated else 'interrupted'}", file=sys.stderr)
        return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
    except _stopped_errors() as error:  # a run outside `run` (accuracy) that stopped early
        if args.debug:
            import traceback

            traceback.print_exc()
        print(f"warpflow: error: run stopped: {' '.join(str(error).split())}", file=sys.stderr)
        return EXIT_STOPPED
    except _user_errors() as error:
        if args.debug:
            import traceback

            traceback.print_exc()
        print(_one_line(error), file=sys.stderr)
        return EXIT_REFUSED


if __name__ == "__main__":
    raise SystemExit(main())

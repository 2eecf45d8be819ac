"""``warpflow validate frey2014 [--run 6|14|20 ...] [--duration S] [--device D] [--out DIR] [--realisations R] [--jobs N]
[--fresh] [--set F=V ...]``.

:func:`add_validate_parser` adds the subcommand to the ``warpflow`` parser;
:func:`validate_command` runs it (:func:`warpflow.validation.report.validate_frey2014`).
``--out`` is refused when it is a file, or a folder that holds anything but
the outputs of an earlier ``warpflow validate`` (those are replaced): nothing
warpflow did not write is ever replaced.  The runs an earlier validation into
the same folder finished with the same scene and settings are loaded, not run
again (``--fresh`` runs them): an interrupted validation resumes.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from warpflow.argtypes import whole_number

__all__ = ["add_validate_parser", "validate_command", "OUTPUT_NAMES", "output_refusal"]

#: the files ``warpflow validate frey2014`` writes into --out
OUTPUT_NAMES = ("validation.csv", "qs_star.csv", "summary.json", "frey2014_profiles.png", "frey2014_qs_star.png")
_MARK = "warpflow validate frey2014"


def _written_by_validate(path: Path, case: bool) -> bool:
    try:
        data = json.loads(path.read_text())
    except (ValueError, OSError):
        return False
    command = data.get("command") if case else data.get("settings", {}).get("command")
    return command == _MARK


def output_refusal(out: Path) -> str | None:
    """Why ``out`` may not be written, or None."""
    if not (out.exists() or out.is_symlink()):
        return None
    if not out.is_dir():
        return f"--out {out}: a file, not a folder"
    entries = {p.name for p in out.iterdir()}
    if not entries:
        return None
    from warpflow.validation.cases import CASE_NAME  # the per-case results kept as each case ends

    cases = {name for name in entries if CASE_NAME.fullmatch(name)}
    foreign = sorted(entries - set(OUTPUT_NAMES) - cases)
    # ours: its summary, or (a validation stopped before its end) one of its per-case results, says so
    ours = _written_by_validate(out / "summary.json", case=False)
    ours = ours or any(_written_by_validate(out / name, case=True) for name in sorted(cases))
    if foreign or not ours:
        what = f"holds {foreign[0]!r}" if foreign else "was not written by warpflow validate"
        return (f"--out {out}: a folder that {what}; warpflow replaces only the outputs of an earlier "
                f"'warpflow validate' ({', '.join(OUTPUT_NAMES)}, case-run<r>-seed<s>.json); choose another --out")
    return None


def add_validate_parser(sub, seconds, device, epilog: str, global_flags) -> None:
    """Add ``validate`` to the subparsers ``sub`` (``seconds``, ``device``: argparse types of the main CLI)."""
    from warpflow.validation.frey2014 import DEFAULT_LENGTH_DIAMETERS, RUNS
    from warpflow.validation.report import DEFAULT_DURATION

    validate = sub.add_parser("validate", help="validation against a measurement: frey2014 (docs/validation-frey2014.md)",
                              epilog=epilog)
    validate.add_argument("case", choices=("frey2014",), help="frey2014: Frey's (2014) one-grain-wide bedload flume")
    validate.add_argument("--run", type=int, action="append", choices=sorted(RUNS), default=None, metavar="6|14|20",
                          help="a run of Frey (2014) (repeatable; default 6, 14 and 20)")
    validate.add_argument("--duration", type=seconds, default=DEFAULT_DURATION,
                          help=f"simulated seconds per run, spin-up included (default {DEFAULT_DURATION:g})")
    validate.add_argument("--device", type=device, default=None, help="cpu, cuda or cuda:N (default cpu)")
    validate.add_argument("--out", default="runs/validate-frey2014", help="output folder (default runs/validate-frey2014)")
    validate.add_argument("--length", type=_length, default=DEFAULT_LENGTH_DIAMETERS, metavar="L_OVER_D",
                          help=f"periodic length in grain diameters (default {DEFAULT_LENGTH_DIAMETERS})")
    validate.add_argument("--seed", type=_seed, default=0, help="seed of the bed and of the initial lattice (default 0)")
    validate.add_argument("--realisations", type=_realisations, default=1, metavar="R",
                          help="realisations of every run, seeds SEED ... SEED + R - 1, reported as their mean with "
                               "the standard error between them (default 1: the error within the run)")
    validate.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                          help="change a field of every run's scene (repeatable; the value a TOML literal), "
                               "validated as in a scene file: e.g. fluid.side_wall_friction='\"smooth\"'")
    validate.add_argument("--jobs", type=_jobs, default=None, metavar="N",
                          help="runs at once, each in its own process (default: one per CPU core on the CPU, "
                               "one on a GPU); the numbers do not depend on it")
    validate.add_argument("--fresh", action="store_true",
                          help="run every run again, even one that an earlier validation into --out finished with "
                               "the same scene and settings (by default such a run is loaded, not run)")
    validate.add_argument("--no-progress", action="store_true", help="no progress bar (runs in parallel have none)")
    global_flags(validate, defaults=False)
    validate.set_defaults(func=validate_command)


#: argparse types of --length and --seed
_length = whole_number(20, "an integer number of grain diameters")
_seed = whole_number(0, "an integer")
_jobs = whole_number(1, "an integer number of runs at once")
_realisations = whole_number(1, "an integer number of seeds per run")


def validate_command(args) -> int:
    """Run ``warpflow validate``; returns the exit status (0)."""
    from warpflow.validation.report import validate_frey2014

    out = Path(args.out)
    refusal = output_refusal(out)
    if refusal:
        raise ValueError(refusal)
    if args.device and args.device.startswith("cuda"):
        import warp as wp

        from warpflow.model import init_warp

        init_warp()
        if wp.get_cuda_device_count() == 0:
            raise ValueError(f"--device {args.device}: no CUDA device is available here (Warp sees only the CPU); use cpu")
    runs = tuple(dict.fromkeys(args.run)) if args.run else (6, 14, 20)
    if not math.isfinite(args.duration):
        raise ValueError(f"--duration {args.duration!r}: must be a finite number of seconds > 0")
    quiet = getattr(args, "quiet", False)
    validate_frey2014(runs=runs, duration=args.duration, device=args.device, out=out, length=args.length,
                      seed=args.seed, progress=not (args.no_progress or quiet), command=_MARK, assignments=args.set,
                      jobs=args.jobs, resume=not args.fresh, realisations=args.realisations)
    return 0

"""``warpflow validate frey2014``: run the cases, write validation.csv, qs_star.csv, the figures and the table.

For each run: the scene of :func:`warpflow.validation.frey2014.frey2014_scene`
is run for ``duration`` simulated seconds from its initial lattice, sampled
every ``sample_interval`` at the run's measured heights
(:func:`~warpflow.validation.frey2014.measurement_heights`), averaged after
its spin-up (:func:`warpflow.validation.pipeline.averages`), and compared
with the measurement:

- ``validation.csv``: ``run, z_over_d, phi, u_p, phi_err, u_p_err`` (z above
  the channel bottom in d, phi over the channel width, u_p [m/s], standard
  errors of the time averages; u_p is empty where no grain came);
- ``qs_star.csv``: ``run, qs_star, qs_star_err``: Qs* = q / sqrt((rho_s/rho - 1)
  g d^3), q the mean transport per unit width of all the mobile grains
  (int phi u_p dz over every height);
- ``frey2014_profiles.png`` (phi(z) and u_p(z) per run, simulation with its
  error band against the measurement), ``frey2014_qs_star.png``;
- ``summary.json``: every number of the table, the settings and the timings;
- ``case-run<r>.json``: each run's full result, written as the run ends, with
  its scene and averaging settings: a validation interrupted and started again
  into the same folder loads the runs already done (the same numbers, bit for
  bit) and runs the others; a run with other settings is run again;
- a table on ``stream``: Qs* simulated and measured, the RMS differences of
  u_p and phi over the measured points, the targets, the wall time.

Targets (issue 11): Qs* within 20 % of the measured 0.066 (run 6) and 0.194
(run 20), RMS(u_p) < 0.05 m/s, RMS(phi) < 0.08.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from warpflow.validation import frey2014
from warpflow.validation.pipeline import CaseAverages, averages, run_case

__all__ = ["CaseResult", "TARGETS", "DEFAULT_DURATION", "DEFAULT_SAMPLE_INTERVAL", "DEFAULT_MINIMUM_START",
           "validate_frey2014", "default_jobs", "CASE_FILE", "case_key", "save_case", "load_case", "rms_errors", "write_outputs", "format_table"]

#: Targets of issue 11.
TARGETS = {"qs_star_relative": 0.20, "rms_u_p": 0.05, "rms_phi": 0.08}
#: simulated seconds per run (spin-up included), chosen from the measured statistical errors (docs/validation-frey2014.md)
DEFAULT_DURATION = 20.0
#: seconds between profile samples
DEFAULT_SAMPLE_INTERVAL = 0.01
#: the average starts no earlier than this [s] (the lattice falls and settles first)
DEFAULT_MINIMUM_START = 2.0


@dataclass(frozen=True)
class CaseResult:
    """One validated run: the averages at the reported heights, Qs*, errors against the measurement, timings."""

    run: int
    z_over_d: list
    phi: list
    phi_err: list
    u_p: list
    u_p_err: list
    qs_star: float
    qs_star_err: float
    qs_star_profile: float
    qs_star_measured: float | None
    rms_u_p: float | None
    rms_phi: float | None
    rms_points: int
    start_time: float
    averaged_time: float
    simulated_time: float
    wall_time: float
    length_diameters: int
    particles: int
    q_tau_int_samples: float
    timings: dict


def rms_errors(measured: frey2014.MeasuredProfile, phi: np.ndarray, u_p: np.ndarray) -> tuple[float, float, int]:
    """RMS differences of u_p [m/s] and phi over the measured points (u_p over the points where the simulation has
    grains; phi over all), and the count of u_p points."""
    phi_rms = float(np.sqrt(np.mean((np.asarray(phi) - measured.phi) ** 2)))
    valid = np.isfinite(u_p)
    u_rms = float(np.sqrt(np.mean((np.asarray(u_p)[valid] - measured.u_p[valid]) ** 2))) if valid.any() else math.nan
    return u_rms, phi_rms, int(valid.sum())


def _case(run: int, duration: float, length: int, seed: int, device: str | None, sample_interval: float,
          minimum_start: float, progress: bool, scene=None) -> CaseResult:
    scene = scene if scene is not None else frey2014.frey2014_scene(run, length, seed=seed, device=device or "cpu")
    z = frey2014.measurement_heights(run)
    done = run_case(scene, z * frey2014.DIAMETER, duration, sample_interval=sample_interval, device=device,
                    progress=progress)
    avg: CaseAverages = averages(done.sampler, minimum_start=min(minimum_start, 0.5 * duration))
    scale = frey2014.qs_star_scale()
    measured = frey2014.measured_profile(run)
    if measured is not None:
        rms_u, rms_phi, points = rms_errors(measured, avg.phi, avg.u_p)
    else:
        rms_u, rms_phi, points = None, None, 0
    return CaseResult(
        run=run, z_over_d=[float(v) for v in z], phi=avg.phi.tolist(), phi_err=avg.phi_err.tolist(),
        u_p=avg.u_p.tolist(), u_p_err=avg.u_p_err.tolist(), qs_star=avg.q / scale, qs_star_err=avg.q_err / scale,
        qs_star_profile=avg.q_profile / scale, qs_star_measured=frey2014.RUNS[run].qs_star,
        rms_u_p=rms_u, rms_phi=rms_phi, rms_points=points, start_time=avg.start_time,
        averaged_time=avg.averaged_time, simulated_time=done.simulated_time, wall_time=done.wall_time,
        length_diameters=int(round(scene.domain.length / frey2014.DIAMETER)), particles=scene.generated_particle_count(),
        q_tau_int_samples=avg.q_tau_int, timings={k: float(v) for k, v in done.timings.items()},
    )


def _case_in_process(run: int, duration: float, length: int, seed: int, device: str | None, sample_interval: float,
                     minimum_start: float, scene) -> CaseResult | str:
    """:func:`_case` in a worker process: its result, or the message of a run that stopped (a SimulationError's
    partial result holds device arrays and does not travel between processes)."""
    from warpflow.records import SimulationError

    try:
        return _case(run, duration, length, seed, device, sample_interval, minimum_start, False, scene=scene)
    except SimulationError as error:
        return str(error)


#: the file of one finished run in the output folder (kept as it finishes: an interrupted validation resumes)
CASE_FILE = "case-run{run}.json"


def case_key(scene, duration: float, sample_interval: float, minimum_start: float) -> dict:
    """What decides a case's numbers: its scene (TOML, ``numerics.device`` included) and the averaging settings."""
    return {"scene_toml": scene.to_toml(), "duration": float(duration), "sample_interval": float(sample_interval),
            "minimum_start": float(minimum_start)}


def save_case(out: Path, result: CaseResult, key: dict, command: str) -> Path:
    """Write a finished case's result beside the outputs (floats as repr: they load back bit for bit)."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / CASE_FILE.format(run=result.run)
    partial = path.with_name(path.name + ".partial")
    partial.write_text(json.dumps({"command": command, "key": key, "result": asdict(result)}, default=float))
    partial.replace(path)  # whole or absent, never half written
    return path


def load_case(out: Path, run: int, key: dict, command: str) -> CaseResult | None:
    """The result of ``run`` saved in ``out`` by an earlier call with the same ``key``, or None."""
    path = out / CASE_FILE.format(run=run)
    try:
        saved = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(saved, dict) or saved.get("command") != command or saved.get("key") != key:
        return None
    try:
        return CaseResult(**saved["result"])
    except (KeyError, TypeError):
        return None


def default_jobs(runs, device: str | None) -> int:
    """Runs at once by default: one per CPU core on the CPU (Warp runs a CPU scene on one thread), one on a GPU."""
    if device and device.startswith("cuda"):
        return 1
    return max(1, min(len(tuple(runs)), os.cpu_count() or 1))


def _run_cases(runs, scenes: dict, duration: float, length: int, seed: int, device: str | None,
               sample_interval: float, minimum_start: float, progress: bool, jobs: int, stream,
               finished=None) -> list[CaseResult]:
    """Each run's :class:`CaseResult`, in the order of ``runs``: one after another (``jobs`` = 1, with progress
    bars) or ``jobs`` at a time, each in its own process (the same numbers: a case shares nothing with another).
    ``finished(result)`` is called as each case ends (before the next is awaited)."""

    def report(result: CaseResult) -> None:
        if finished is not None:
            finished(result)
        print(f"frey2014 run {result.run}: Qs* = {result.qs_star:.4f} ± {result.qs_star_err:.4f} (averaged "
              f"{result.averaged_time:.1f} s from t = {result.start_time:.1f} s), wall {result.wall_time:.0f} s",
              file=stream, flush=True)

    if jobs <= 1 or len(runs) <= 1:
        results = []
        for run in runs:
            results.append(_case(run, duration, length, seed, device, sample_interval, minimum_start, progress,
                                 scene=scenes[run]))
            report(results[-1])
        return results
    from warpflow.records import SimulationError

    done: dict[int, CaseResult] = {}
    # spawn, not fork: a forked child would inherit the parent's Warp runtime and CUDA context
    with ProcessPoolExecutor(max_workers=min(jobs, len(runs)), mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(_case_in_process, run, duration, length, seed, device, sample_interval, minimum_start,
                               scenes[run]): run for run in runs}
        pending = set(futures)
        while pending:
            completed, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in completed:
                run = futures[future]
                outcome = future.result()  # an exception of the case is raised here, after the pool's shutdown
                if isinstance(outcome, str):
                    for other in pending:
                        other.cancel()
                    raise SimulationError(f"frey2014 run {run}: {outcome}", None)
                done[run] = outcome
                report(outcome)
    return [done[run] for run in runs]


def _number(value) -> str:
    return "" if value is None or not math.isfinite(value) else repr(float(value))


def write_outputs(results: list[CaseResult], out: Path, settings: dict) -> list[Path]:
    """validation.csv, qs_star.csv, summary.json and the figures in ``out``; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    path = out / "validation.csv"
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["run", "z_over_d", "phi", "u_p", "phi_err", "u_p_err"])
        for r in results:
            for row in zip(r.z_over_d, r.phi, r.u_p, r.phi_err, r.u_p_err):
                writer.writerow([r.run, f"{row[0]:.6f}"] + [_number(v) for v in row[1:]])
    written.append(path)
    path = out / "qs_star.csv"
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["run", "qs_star", "qs_star_err"])
        for r in results:
            writer.writerow([r.run, _number(r.qs_star), _number(r.qs_star_err)])
    written.append(path)
    path = out / "summary.json"
    path.write_text(json.dumps({"settings": settings, "targets": TARGETS, "results": [asdict(r) for r in results]},
                               indent=1, default=float))
    written.append(path)
    written += plot_results(results, out)
    return written


def plot_results(results: list[CaseResult], out: Path) -> list[Path]:
    """``frey2014_profiles.png`` and ``frey2014_qs_star.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    rows = len(results)
    fig, axes = plt.subplots(rows, 2, figsize=(9.0, 3.6 * rows), squeeze=False)
    for (ax_phi, ax_u), r in zip(axes, results):
        z = np.asarray(r.z_over_d)
        phi, phi_err = np.asarray(r.phi), np.asarray(r.phi_err)
        u, u_err = np.asarray(r.u_p, dtype=float), np.asarray(r.u_p_err, dtype=float)
        measured = frey2014.measured_profile(r.run)
        ax_phi.fill_betweenx(z, phi - 2 * phi_err, phi + 2 * phi_err, color="C0", alpha=0.3, lw=0)
        ax_phi.plot(phi, z, "C0-", lw=1.5, label="warpflow (±2 s.e.)")
        shown = np.where(u > 1e-5, u, np.nan)  # the log axis starts at 1e-5 m/s
        ax_u.fill_betweenx(z, np.maximum(u - 2 * u_err, 1e-7), u + 2 * u_err, color="C0", alpha=0.3, lw=0)
        ax_u.plot(shown, z, "C0-", lw=1.5, label="warpflow (±2 s.e.)")
        if not np.any(np.isfinite(shown)):
            ax_u.text(0.5, 0.5, "warpflow: no transport\n(u_p < 1e-5 m/s at every height)", transform=ax_u.transAxes,
                      ha="center", va="center", fontsize=8, color="C0")
        if measured is not None:
            ax_phi.plot(measured.phi, measured.z_over_d, "ko", ms=3, mfc="none", label="Frey (2014)")
            ax_u.plot(measured.u_p, measured.z_over_d, "ko", ms=3, mfc="none", label="Frey (2014)")
            title = (f"run {r.run}: RMS phi {r.rms_phi:.3f}" if r.rms_phi is not None else f"run {r.run}")
            ax_phi.set_title(title, fontsize=9)
            ax_u.set_title(f"run {r.run}: RMS u_p {r.rms_u_p:.3f} m/s" if r.rms_u_p is not None else "", fontsize=9)
        else:
            ax_phi.set_title(f"run {r.run} (prediction, no published profile)", fontsize=9)
        ax_phi.set_xlabel("phi (over the channel width)")
        ax_phi.set_ylabel("z / d")
        ax_phi.set_xlim(0.0, 0.7)
        ax_u.set_xscale("log")
        ax_u.set_xlim(1e-5, 1.0)
        ax_u.set_xlabel("u_p [m/s]")
        for ax in (ax_phi, ax_u):
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="lower left" if ax is ax_phi else "upper left")
    fig.tight_layout()
    profiles = out / "frey2014_profiles.png"
    fig.savefig(profiles, dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5.0, 4.0))
    xs = np.arange(len(results))
    ax.errorbar(xs, [r.qs_star for r in results], yerr=[2 * r.qs_star_err for r in results], fmt="C0s", capsize=4,
                label="warpflow (±2 s.e.)")
    for x, r in zip(xs, results):
        if r.qs_star_measured is not None:
            ax.plot([x], [r.qs_star_measured], "ko", mfc="none", ms=8, label="Frey (2014)" if x == xs[0] else None)
            ax.fill_between([x - 0.25, x + 0.25], 0.8 * r.qs_star_measured, 1.2 * r.qs_star_measured, color="0.8",
                            label="target ±20 %" if x == xs[0] else None)
    ax.set_xticks(xs, [f"run {r.run}" for r in results])
    ax.set_ylabel("Qs*")
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    bars = out / "frey2014_qs_star.png"
    fig.savefig(bars, dpi=120)
    plt.close(fig)
    return [profiles, bars]


def _verdict(ok: bool | None) -> str:
    return "" if ok is None else ("yes" if ok else "NO")


def format_table(results: list[CaseResult]) -> str:
    """The table of Qs* and the RMS profile errors against the targets."""
    lines = [
        "run | Qs* simulated    | Qs* measured | ratio | within 20 % | RMS u_p [m/s] (< 0.05) | RMS phi (< 0.08) | L/d | averaged [s] | wall [s]",
        "--- | ---------------- | ------------ | ----- | ----------- | ---------------------- | ---------------- | --- | ------------ | --------",
    ]
    for r in results:
        measured = r.qs_star_measured
        ratio = r.qs_star / measured if measured else None
        within = None if measured is None else abs(r.qs_star / measured - 1.0) <= TARGETS["qs_star_relative"]
        u_ok = None if r.rms_u_p is None else r.rms_u_p < TARGETS["rms_u_p"]
        phi_ok = None if r.rms_phi is None else r.rms_phi < TARGETS["rms_phi"]
        lines.append(
            f"{r.run:>3} | {r.qs_star:.4f} ± {r.qs_star_err:.4f} | "
            + (f"{measured:12.3f}" if measured is not None else f"{'(none)':>12}") + " | "
            + (f"{ratio:5.2f}" if ratio is not None else f"{'':5}") + f" | {_verdict(within):>11} | "
            + (f"{r.rms_u_p:.4f} {_verdict(u_ok):>3}" if r.rms_u_p is not None else "(prediction)").rjust(22) + " | "
            + (f"{r.rms_phi:.4f} {_verdict(phi_ok):>3}" if r.rms_phi is not None else "").rjust(16)
            + f" | {r.length_diameters:3d} | {r.averaged_time:12.1f} | {r.wall_time:8.0f}")
    return "\n".join(lines)


def validate_frey2014(runs=(6, 14, 20), duration: float = DEFAULT_DURATION, device: str | None = None,
                      out: str | Path = "runs/validate-frey2014", length: int = frey2014.DEFAULT_LENGTH_DIAMETERS,
                      seed: int = 0, sample_interval: float = DEFAULT_SAMPLE_INTERVAL,
                      minimum_start: float = DEFAULT_MINIMUM_START, progress: bool = False, stream=None,
                      command: str = "warpflow validate frey2014", assignments=None,
                      jobs: int | None = None, resume: bool = True) -> list[CaseResult]:
    """Run the validation (see the module docstring) and write its outputs into ``out``.

    Args:
        runs: Frey's runs among 6, 14, 20.
        duration: simulated seconds per run (spin-up included) [s].
        device: "cpu", "cuda" or "cuda:N" (default: the scene's, cpu).
        out: the output folder (created; files in it of the same names are replaced).
        length: L / d of the periodic channel.
        seed: seed of the bed and of the initial lattice.
        sample_interval: seconds between profile samples.
        minimum_start: the average starts no earlier than this [s].
        progress: show each run's progress bar.
        stream: where the table and the run lines go (default stdout).
        command: recorded in summary.json (``warpflow validate`` recognises its own outputs by it).
        assignments: ``SECTION.FIELD=VALUE`` changes (``--set``), the same for every run's scene,
            validated as in a scene file before any run starts; recorded in summary.json.
        jobs: runs at once, each in its own process (default :func:`default_jobs`: one per core on the CPU, one
            on a GPU); the numbers do not depend on it.
        resume: load a run that an earlier call finished into ``out`` with the same scene and settings
            (its ``case-run<r>.json``, written as each run ends) instead of running it again; False runs
            every run (and replaces those files).

    Returns:
        The :class:`CaseResult` of each run.
    """
    stream = sys.stdout if stream is None else stream
    runs = tuple(runs)
    for run in runs:
        frey2014.check_run(run)  # refuses an unknown run with its message, before any compute
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration = {duration!r}: must be a finite number of seconds > 0")
    jobs = default_jobs(runs, device) if jobs is None else jobs
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs = {jobs!r}: must be an integer >= 1 (runs at once)")
    out = Path(out)
    assignments = list(assignments or ())
    from warpflow.sweep.fields import apply_assignments

    # every run's scene with the changes, validated before any compute
    scenes = {run: apply_assignments(frey2014.frey2014_scene(run, length, seed=seed, device=device or "cpu"), assignments)
              for run in runs}
    started = time.perf_counter()
    keys = {run: case_key(scenes[run], duration, sample_interval, minimum_start) for run in runs}
    loaded = {}
    for run in runs:
        result = load_case(out, run, keys[run], command) if resume else None
        if result is not None:
            loaded[run] = result
            print(f"frey2014 run {run}: done before with the same scene and settings, loaded from "
                  f"{out / CASE_FILE.format(run=run)} (Qs* = {result.qs_star:.4f}; delete the file to run it again)",
                  file=stream, flush=True)
    todo = [run for run in runs if run not in loaded]
    fresh = _run_cases(todo, scenes, float(duration), length, seed, device, sample_interval, minimum_start, progress,
                       jobs, stream, finished=lambda r: save_case(out, r, keys[r.run], command))
    fresh = dict(zip(todo, fresh))
    results = [loaded[run] if run in loaded else fresh[run] for run in runs]
    settings = {"command": command, "runs": list(runs), "duration": duration, "device": device or "cpu", "length_diameters": length,
                "seed": seed, "sample_interval": sample_interval, "minimum_start": minimum_start,
                "set": assignments, "jobs": min(jobs, max(len(todo), 1)), "loaded": sorted(loaded),
                "total_wall_time": time.perf_counter() - started}
    written = write_outputs(results, out, settings)
    if assignments:
        print("scene changes (every run): " + ", ".join(assignments), file=stream)
    print(format_table(results), file=stream)
    print(f"total wall time {settings['total_wall_time']:.0f} s"
          + (f" (runs {', '.join(map(str, sorted(loaded)))} loaded)" if loaded else "") + "; wrote " + ", ".join(str(p) for p in written),
          file=stream, flush=True)
    return results

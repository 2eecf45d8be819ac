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
- ``case-run<r>-seed<s>.json``: each case's full result (a run in one
  realisation), written as the case ends, with its scene and averaging
  settings (:mod:`warpflow.validation.cases`): a validation interrupted and
  started again into the same folder loads the cases already done (the same
  numbers, bit for bit) and runs the others; a case with other settings is
  run again;
- with ``realisations`` R > 1 every run is run with R seeds and reported as
  their mean, with the standard error between realisations;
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
from dataclasses import asdict
from pathlib import Path

import numpy as np

from warpflow.validation import frey2014
from warpflow.validation.cases import CASE_FILE, CaseResult, case_key, combine_realisations, load_case, rms_errors, save_case
from warpflow.validation.pipeline import CaseAverages, averages, run_case

__all__ = ["CaseResult", "TARGETS", "DEFAULT_DURATION", "DEFAULT_SAMPLE_INTERVAL", "DEFAULT_MINIMUM_START",
           "validate_frey2014", "default_jobs", "rms_errors", "write_outputs", "format_table"]

#: Targets of issue 11.
TARGETS = {"qs_star_relative": 0.20, "rms_u_p": 0.05, "rms_phi": 0.08}
#: simulated seconds per run (spin-up included), chosen from the measured statistical errors (docs/validation-frey2014.md)
DEFAULT_DURATION = 20.0
#: seconds between profile samples
DEFAULT_SAMPLE_INTERVAL = 0.01
#: the average starts no earlier than this [s] (the lattice falls and settles first)
DEFAULT_MINIMUM_START = 2.0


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
        q_tau_int_samples=avg.q_tau_int, timings={k: float(v) for k, v in done.timings.items()}, seed=int(seed),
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


def default_jobs(cases, device: str | None) -> int:
    """Cases at once by default: one per CPU core on the CPU (Warp runs a CPU scene on one thread), one on a GPU."""
    if device and device.startswith("cuda"):
        return 1
    return max(1, min(len(tuple(cases)), os.cpu_count() or 1))


def _run_cases(cases, scenes: dict, duration: float, length: int, device: str | None, sample_interval: float,
               minimum_start: float, progress: bool, jobs: int, stream, finished=None) -> list[CaseResult]:
    """The :class:`CaseResult` of each (run, seed) of ``cases``, in their order: one after another (``jobs`` = 1,
    with progress bars) or ``jobs`` at a time, each in its own process (the same numbers: a case shares nothing with
    another).  ``finished(result)`` is called as each case ends (before the next is awaited)."""

    def report(result: CaseResult) -> None:
        if finished is not None:
            finished(result)
        print(f"frey2014 run {result.run} seed {result.seed}: Qs* = {result.qs_star:.4f} ± {result.qs_star_err:.4f} "
              f"(averaged {result.averaged_time:.1f} s from t = {result.start_time:.1f} s), wall {result.wall_time:.0f} s",
              file=stream, flush=True)

    if jobs <= 1 or len(cases) <= 1:
        results = []
        for run, seed in cases:
            results.append(_case(run, duration, length, seed, device, sample_interval, minimum_start, progress,
                                 scene=scenes[run, seed]))
            report(results[-1])
        return results
    from warpflow.records import SimulationError

    done: dict[tuple, CaseResult] = {}
    # spawn, not fork: a forked child would inherit the parent's Warp runtime and CUDA context
    with ProcessPoolExecutor(max_workers=min(jobs, len(cases)), mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(_case_in_process, run, duration, length, seed, device, sample_interval, minimum_start,
                               scenes[run, seed]): (run, seed) for run, seed in cases}
        pending = set(futures)
        while pending:
            completed, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in completed:
                run, seed = futures[future]
                outcome = future.result()  # an exception of the case is raised here, after the pool's shutdown
                if isinstance(outcome, str):
                    for other in pending:
                        other.cancel()
                    raise SimulationError(f"frey2014 run {run} seed {seed}: {outcome}", None)
                done[run, seed] = outcome
                report(outcome)
    return [done[case] for case in cases]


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
    shown_each = False
    for x, r in zip(xs, results):
        if len(r.qs_star_realisations) > 1:  # each realisation beside the mean
            ax.plot([x + 0.12] * len(r.qs_star_realisations), r.qs_star_realisations, "C0.", alpha=0.6,
                    label=None if shown_each else "each realisation")
            shown_each = True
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
    """The table of Qs* and the RMS profile errors against the targets (``seeds``: the realisations averaged; with
    more than one the ± is the standard error between them, else the error within the run)."""
    lines = [
        "run | Qs* simulated    | Qs* measured | ratio | within 20 % | RMS u_p [m/s] (< 0.05) | RMS phi (< 0.08) | L/d | seeds | averaged [s] | wall [s]",
        "--- | ---------------- | ------------ | ----- | ----------- | ---------------------- | ---------------- | --- | ----- | ------------ | --------",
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
            + f" | {r.length_diameters:3d} | {r.realisations:5d} | {r.averaged_time:12.1f} | {r.wall_time:8.0f}")
    return "\n".join(lines)


def validate_frey2014(runs=(6, 14, 20), duration: float = DEFAULT_DURATION, device: str | None = None,
                      out: str | Path = "runs/validate-frey2014", length: int = frey2014.DEFAULT_LENGTH_DIAMETERS,
                      seed: int = 0, sample_interval: float = DEFAULT_SAMPLE_INTERVAL,
                      minimum_start: float = DEFAULT_MINIMUM_START, progress: bool = False, stream=None,
                      command: str = "warpflow validate frey2014", assignments=None,
                      jobs: int | None = None, resume: bool = True, realisations: int = 1) -> list[CaseResult]:
    """Run the validation (see the module docstring) and write its outputs into ``out``.

    Args:
        runs: Frey's runs among 6, 14, 20.
        duration: simulated seconds per run (spin-up included) [s].
        device: "cpu", "cuda" or "cuda:N" (default: the scene's, cpu).
        out: the output folder (created; files in it of the same names are replaced).
        length: L / d of the periodic channel.
        seed: seed of the bed and of the initial lattice (of the first realisation).
        realisations: realisations of every run, seeds ``seed`` ... ``seed + realisations - 1``, combined
            (:func:`~warpflow.validation.cases.combine_realisations`: mean profiles and Qs*, errors between
            realisations; summary.json keeps each one's result).
        sample_interval: seconds between profile samples.
        minimum_start: the average starts no earlier than this [s].
        progress: show each run's progress bar.
        stream: where the table and the run lines go (default stdout).
        command: recorded in summary.json (``warpflow validate`` recognises its own outputs by it).
        assignments: ``SECTION.FIELD=VALUE`` changes (``--set``), the same for every run's scene,
            validated as in a scene file before any run starts; recorded in summary.json.
        jobs: cases (run, seed) at once, each in its own process (default :func:`default_jobs`: one per core on
            the CPU, one on a GPU); the numbers do not depend on it.
        resume: load a case that an earlier call finished into ``out`` with the same scene and settings
            (its ``case-run<r>-seed<s>.json``, written as each case ends) instead of running it again; False
            runs every case (and replaces those files).

    Returns:
        The :class:`CaseResult` of each run (its realisations combined).
    """
    stream = sys.stdout if stream is None else stream
    runs = tuple(runs)
    for run in runs:
        frey2014.check_run(run)  # refuses an unknown run with its message, before any compute
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration = {duration!r}: must be a finite number of seconds > 0")
    if isinstance(realisations, bool) or not isinstance(realisations, int) or realisations < 1:
        raise ValueError(f"realisations = {realisations!r}: must be an integer >= 1 (seeds per run)")
    cases = [(run, seed + k) for run in runs for k in range(realisations)]
    jobs = default_jobs(cases, device) if jobs is None else jobs
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs = {jobs!r}: must be an integer >= 1 (runs at once)")
    out = Path(out)
    assignments = list(assignments or ())
    from warpflow.sweep.fields import apply_assignments

    # every case's scene with the changes, validated before any compute
    scenes = {(run, s): apply_assignments(frey2014.frey2014_scene(run, length, seed=s, device=device or "cpu"), assignments)
              for run, s in cases}
    started = time.perf_counter()
    keys = {case: case_key(scenes[case], duration, sample_interval, minimum_start) for case in cases}
    loaded = {}
    for run, s in cases:
        result = load_case(out, run, s, keys[run, s], command) if resume else None
        if result is not None:
            loaded[run, s] = result
            print(f"frey2014 run {run} seed {s}: done before with the same scene and settings, loaded from "
                  f"{out / CASE_FILE.format(run=run, seed=s)} (Qs* = {result.qs_star:.4f}; delete the file to run it "
                  f"again)", file=stream, flush=True)
    todo = [case for case in cases if case not in loaded]
    fresh = _run_cases(todo, scenes, float(duration), length, device, sample_interval, minimum_start, progress, jobs,
                       stream, finished=lambda r: save_case(out, r, keys[r.run, r.seed], command))
    done = {**loaded, **dict(zip(todo, fresh))}
    each = {run: [done[run, s] for r, s in cases if r == run] for run in runs}
    results = [combine_realisations(each[run]) for run in runs]
    settings = {"command": command, "runs": list(runs), "duration": duration, "device": device or "cpu", "length_diameters": length,
                "seed": seed, "realisations": realisations, "sample_interval": sample_interval,
                "minimum_start": minimum_start, "set": assignments, "jobs": min(jobs, max(len(todo), 1)),
                "loaded": [list(case) for case in cases if case in loaded],
                "total_wall_time": time.perf_counter() - started}
    if realisations > 1:
        settings["each_realisation"] = [asdict(done[case]) for case in cases]
    written = write_outputs(results, out, settings)
    if assignments:
        print("scene changes (every run): " + ", ".join(assignments), file=stream)
    print(format_table(results), file=stream)
    print(f"total wall time {settings['total_wall_time']:.0f} s"
          + (f" ({len(loaded)} of {len(cases)} cases loaded)" if loaded else "") + "; wrote " + ", ".join(str(p) for p in written),
          file=stream, flush=True)
    return results

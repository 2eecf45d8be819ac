"""One validated run of one realisation (:class:`CaseResult`), kept on disk as it ends, and realisations combined.

A case is (run, seed): Frey's run with the bed and the initial lattice of one
seed.  Its result goes into ``case-run<r>-seed<s>.json`` in the output folder
with what decides its numbers (:func:`case_key`: the scene's TOML and the
averaging settings), so that a validation stopped and started again loads
the cases already done (:func:`load_case`, bit for bit: floats are written
as ``repr``).  Realisations of one run are combined by
:func:`combine_realisations`: the mean profiles and Qs*, with the standard
error of the mean between realisations (which holds the within-run noise and
the spread between beds; near the threshold of motion the spread dominates,
docs/validation-frey2014.md).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from warpflow.validation import frey2014

__all__ = ["CaseResult", "CASE_FILE", "CASE_NAME", "case_key", "save_case", "load_case", "combine_realisations", "rms_errors"]

#: the file of one finished case in the output folder (kept as it ends: an interrupted validation resumes)
CASE_FILE = "case-run{run}-seed{seed}.json"
#: the names CASE_FILE gives, over Frey's runs and any seed
CASE_NAME = re.compile(re.escape(CASE_FILE).replace(r"\{run\}", "(" + "|".join(map(str, sorted(frey2014.RUNS))) + ")")
                       .replace(r"\{seed\}", "[0-9]+"))


@dataclass(frozen=True)
class CaseResult:
    """One validated run: the averages at the reported heights, Qs*, errors against the measurement, timings.

    ``seed`` is the realisation's seed; a combination of R realisations (:func:`combine_realisations`) has
    ``realisations = R``, the first seed, errors between realisations and ``qs_star_realisations`` (each one's Qs*).
    """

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
    seed: int = 0
    realisations: int = 1
    qs_star_realisations: list = ()


def rms_errors(measured: frey2014.MeasuredProfile, phi: np.ndarray, u_p: np.ndarray) -> tuple[float, float, int]:
    """RMS differences of u_p [m/s] and phi over the measured points (u_p over the points where the simulation has
    grains; phi over all), and the count of u_p points."""
    phi_rms = float(np.sqrt(np.mean((np.asarray(phi) - measured.phi) ** 2)))
    valid = np.isfinite(u_p)
    u_rms = float(np.sqrt(np.mean((np.asarray(u_p)[valid] - measured.u_p[valid]) ** 2))) if valid.any() else math.nan
    return u_rms, phi_rms, int(valid.sum())


def case_key(scene, duration: float, sample_interval: float, minimum_start: float) -> dict:
    """What decides a case's numbers: its scene (TOML: ``numerics.device`` and the seed included) and the averaging
    settings."""
    return {"scene_toml": scene.to_toml(), "duration": float(duration), "sample_interval": float(sample_interval),
            "minimum_start": float(minimum_start)}


def save_case(out: Path, result: CaseResult, key: dict, command: str) -> Path:
    """Write a finished case's result beside the outputs (floats as repr: they load back bit for bit)."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / CASE_FILE.format(run=result.run, seed=result.seed)
    partial = path.with_name(path.name + ".partial")
    partial.write_text(json.dumps({"command": command, "key": key, "result": asdict(result)}, default=float))
    partial.replace(path)  # whole or absent, never half written
    return path


def load_case(out: Path, run: int, seed: int, key: dict, command: str) -> CaseResult | None:
    """The result of (``run``, ``seed``) saved in ``out`` by an earlier call with the same ``key``, or None."""
    path = out / CASE_FILE.format(run=run, seed=seed)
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


def _mean_and_error(values: np.ndarray, within: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per height, the mean over realisations (rows) of the finite values, and its standard error between them
    (std with ddof = 1 over sqrt(R)); where only one realisation has a value, its own within-run error."""
    finite = np.isfinite(values)
    count = finite.sum(axis=0)
    total = np.where(finite, values, 0.0).sum(axis=0)
    mean = np.divide(total, count, out=np.full(values.shape[1], np.nan), where=count > 0)
    spread = np.where(finite, (values - mean) ** 2, 0.0).sum(axis=0)
    error = np.sqrt(np.divide(spread, count * (count - 1.0), out=np.full(values.shape[1], np.nan), where=count > 1))
    single = count == 1
    if single.any():
        error[single] = np.where(finite, within, 0.0).sum(axis=0)[single]
    return mean, error


def combine_realisations(cases: list[CaseResult]) -> CaseResult:
    """The realisations of one run as one result: mean profiles, mean Qs*, errors between realisations, the RMS
    differences of the mean profiles, the wall times summed; one case is returned as it is."""
    if len(cases) == 1:
        return cases[0]
    runs = {c.run for c in cases}
    if len(runs) != 1:
        raise ValueError(f"combine_realisations: cases of runs {sorted(runs)}; give the realisations of one run")
    first = cases[0]
    phi, phi_err = _mean_and_error(np.array([c.phi for c in cases], dtype=float),
                                   np.array([c.phi_err for c in cases], dtype=float))
    u_p, u_p_err = _mean_and_error(np.array([c.u_p for c in cases], dtype=float),
                                   np.array([c.u_p_err for c in cases], dtype=float))
    qs = np.array([c.qs_star for c in cases])
    measured = frey2014.measured_profile(first.run)
    if measured is not None:
        rms_u, rms_phi, points = rms_errors(measured, phi, u_p)
    else:
        rms_u, rms_phi, points = None, None, 0
    timings = {k: float(sum(c.timings.get(k, 0.0) for c in cases)) for k in first.timings}
    return replace(
        first, phi=phi.tolist(), phi_err=phi_err.tolist(), u_p=u_p.tolist(), u_p_err=u_p_err.tolist(),
        qs_star=float(qs.mean()), qs_star_err=float(qs.std(ddof=1) / math.sqrt(len(qs))),
        qs_star_profile=float(np.mean([c.qs_star_profile for c in cases])), rms_u_p=rms_u, rms_phi=rms_phi,
        rms_points=points, start_time=max(c.start_time for c in cases),
        averaged_time=float(np.mean([c.averaged_time for c in cases])),
        wall_time=float(sum(c.wall_time for c in cases)), timings=timings, realisations=len(cases),
        qs_star_realisations=[float(v) for v in qs],
    )

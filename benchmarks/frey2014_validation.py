"""Which model choices matter for the Frey (2014) validation: Qs* and the profile errors of scene variants.

    python benchmarks/frey2014_validation.py [--variant NAME ...] [--run 6 20] [--duration S] [--length L_OVER_D]
                                             [--device cpu|cuda] [--jobs N] [--out DIR]

Each variant is the validation scene (:func:`warpflow.validation.frey2014.frey2014_scene`)
with some fields replaced (:data:`VARIANTS`); each (variant, run) is run in its
own process (``--jobs`` at a time) through the validation pipeline
(:mod:`warpflow.validation.report`), and one CSV row is written per case:
variant, run, L/d, device, Qs* and its standard error, Qs* over the measured
points, the RMS differences of u_p and phi, where the average started, how
long it averaged, the wall time.  ``--out`` gets ``variants.csv`` and one
``<variant>-run<r>.json`` per case (the full :class:`CaseResult`).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path

_NONE = {"fluid": {"side_wall_friction": "none"}}
#: the grains' friction on the side walls at its geometric bound: mu_w = 0.4 (Maurin et al.'s grain-wall
#: friction), beta = (W - d)/d = 0.5 mm / 6 mm (every contact force's spanwise part as large as it can be)
_GRAIN_WALLS = {"contact": {"side_wall_friction_coefficient": 0.4, "side_wall_load_fraction": 0.5 / 6.0}}


def _with(base: dict, **section_changes) -> dict:
    out = {key: dict(value) for key, value in base.items()}
    for section, changes in section_changes.items():
        if isinstance(changes, dict):
            out.setdefault(section, {}).update(changes)
        else:  # a marker such as numerics="half", resolved per scene in _one
            out[section] = changes
    return out


#: name -> (scene changes for Scene.replace, L/d or None for --length, seed or None for --seed, what it tests).
#: "base" is the validation scene (its wall law and local lifetime since the sixth session, so the variants
#: named "walk-local", written before, now repeat the default's lifetime, and the "none-*" variants, the scene
#: without side-wall friction with one more change, carry the local lifetime too).  Every variant has the
#: random walk unless it says "walk-off".
VARIANTS = {
    "base": ({}, None, None, "the validation scene (ninth session): the reference code's contact law (k_s = k_n / 2, "
                             "no tangential dashpot, the normal force clamped) and side-wall law on the fluid "
                             "(yade_natural_log), YADE's drag C_D = 0.44 + 24.4/Re, W = 6.5 mm, phi_max = 0.51, "
                             "the grains' random walk with YADE's local lifetime and its spanwise component"),
    "no-spanwise": ({"fluid": {"fluctuation_spanwise": False}}, None, None,
                    "the random walk's two plane components only (the validation scene of 3e52f9f)"),
    "no-spanwise-seed1": ({"fluid": {"fluctuation_spanwise": False}}, None, 1,
                          "the random walk's two plane components only, seed 1"),
    "walls-smooth": ({"fluid": {"side_wall_friction": "smooth"}}, None, None,
                     "the physical smooth-wall law (Dean with the laminar floor), the local lifetime"),
    "walls-smooth-eddy": ({"fluid": {"side_wall_friction": "smooth", "fluctuation_lifetime": "eddy_turnover"}},
                          None, None, "the validation scene of the third to fifth sessions: smooth walls, "
                          "the eddy-turnover lifetime"),
    "walk-off": ({"fluid": {"turbulent_fluctuations": "none"}}, None, None, "no random walk (the scene before it)"),
    "walk-local": ({"fluid": {"fluctuation_lifetime": "local"}}, None, None,
                   "random walk with YADE's local lifetime 0.33 kappa z / u*"),
    "walk-independent": ({"fluid": {"fluctuation_correlation": "independent"}}, None, None,
                         "random walk with u' and v' independent"),
    "walls-none": (_NONE, None, None, "no side-wall friction on the fluid"),
    "walls-laminar": ({"fluid": {"side_wall_friction": "laminar"}}, None, None, "laminar side walls (the lower bound)"),
    "grain-walls": (_GRAIN_WALLS, None, None, "the grains' friction on the side walls at its bound (mu_w 0.4, beta (W - d)/d)"),
    "none-grain-walls": (_with(_NONE, **_GRAIN_WALLS), None, None,
                         "no side-wall friction on the fluid, the grains' side-wall friction at its bound"),
    "none-grain-walls-third": (_with(_NONE, contact={"side_wall_friction_coefficient": 0.4, "side_wall_load_fraction": 0.5 / 18.0}),
                               None, None, "no side-wall friction on the fluid, the grains' side-wall friction with "
                               "beta = (W - d)/(3 d), the mean offset of two grains placed at random across the channel"),
    "none-slab": (_with(_NONE, fluid={"channel_width": 0.0}), None, None,
                  "no side walls, no width conversion (phi and the drag reaction over the slab d)"),
    "none-phimax-0.49": (_with(_NONE, fluid={"max_volume_fraction": 0.49}), None, None,
                         "no side walls, phi_max = 0.49 (the model bed's own packing)"),
    "none-L200": (_NONE, 200, None, "no side walls, a period of 200 d"),
    "none-seed1": (_NONE, None, 1, "no side walls, another bed and lattice (seed 1)"),
    "none-seed2": (_NONE, None, 2, "no side walls, seed 2"),
    "none-L200-seed1": (_NONE, 200, 1, "no side walls, 200 d, seed 1"),
    "base-seed1": ({}, None, 1, "the validation scene, seed 1"),
    "none-dt-half": (_with(_NONE, numerics="half"), None, None, "no side walls, dt = t_c / 40"),
    "none-schiller-naumann": (_with(_NONE, fluid={"drag_law": "schiller_naumann"}), None, None,
                              "no side walls, Schiller-Naumann drag"),
    "schiller-naumann": ({"fluid": {"drag_law": "schiller_naumann"}}, None, None,
                         "the validation scene with Schiller-Naumann drag"),
    "dallavalle": ({"fluid": {"drag_law": "dallavalle"}}, None, None,
                   "the validation scene with Dallavalle's own C_D = (0.63 + 4.8/sqrt(Re))^2 (the scenes before "
                   "the fifth session)"),
    "none-dallavalle": (_with(_NONE, fluid={"drag_law": "dallavalle"}), None, None,
                        "no side walls, Dallavalle's own C_D = (0.63 + 4.8/sqrt(Re))^2"),
    "none-walk-local": (_with(_NONE, fluid={"fluctuation_lifetime": "local"}), None, None,
                        "no side walls, the random walk with YADE's local lifetime 0.33 kappa z / u*"),
    "none-walk-local-seed1": (_with(_NONE, fluid={"fluctuation_lifetime": "local"}), None, 1,
                              "no side walls, the local random-walk lifetime, seed 1"),
    "laminar-walk-local": ({"fluid": {"side_wall_friction": "laminar", "fluctuation_lifetime": "local"}}, None, None,
                           "laminar side walls (the least friction of any physical wall law), the local random-walk lifetime"),
    "yade-walls-walk-local": ({"fluid": {"side_wall_friction": "yade_natural_log", "fluctuation_lifetime": "local"}}, None, None,
                              "the reference code's wall law (below laminar), the local random-walk lifetime: "
                              "the reference model's configuration"),
    "yade-walls-walk-local-seed1": ({"fluid": {"side_wall_friction": "yade_natural_log", "fluctuation_lifetime": "local"}}, None, 1,
                                    "the reference code's wall law, the local lifetime, seed 1"),
    "yade-walls": ({"fluid": {"side_wall_friction": "yade_natural_log"}}, None, None,
                   "the reference code's wall law, the eddy-turnover lifetime"),
    "none-no-added-mass": (_with(_NONE, particles={"added_mass_coefficient": 0.0}), None, None,
                           "no side walls, no added mass (the reference model's grains have none)"),
    "none-no-fluid-fraction": (_with(_NONE, fluid={"fluid_fraction_in_stress": False}), None, None,
                               "no side walls, phi_f = 1 in the stresses"),
    # the contact law (docs point 7).  Since the ninth session the validation scene has the reference code's law
    # (k_s = k_n / 2, no tangential dashpot, the normal force clamped); the variants "yade-contact*" of the eighth
    # session, which set that law on the old scene, now repeat "base" with their wall law
    "yade-contact": ({"contact": "yade"}, None, None, "the reference code's contact law (= base since the ninth session)"),
    "yade-contact-seed1": ({"contact": "yade"}, None, 1, "the reference code's contact law, seed 1"),
    "yade-contact-smooth": ({"contact": "yade", "fluid": {"side_wall_friction": "smooth"}}, None, None,
                            "the reference code's contact law with the physical smooth-wall law on the fluid"),
    "yade-contact-laminar": ({"contact": "yade", "fluid": {"side_wall_friction": "laminar"}}, None, None,
                             "the reference code's contact law with laminar side walls (the least physical wall friction)"),
    "yade-full": ({"contact": "yade-third-walls"}, None, None,
                  "the reference model in full: the reference code's contact law and wall law on the fluid, and the "
                  "grains' friction on the side walls (mu_w 0.4 as between grains, beta = (W - d)/(3 d))"),
    "yade-full-laminar": ({"contact": "yade-third-walls", "fluid": {"side_wall_friction": "laminar"}}, None, None,
                          "the reference contact law, the grains' side-wall friction (beta (W - d)/(3 d)) and laminar "
                          "side walls on the fluid"),
    "yade-full-half-beta": ({"contact": "yade-sixth-walls"}, None, None,
                            "the reference model with the grains' side-wall friction at half the mean-offset load "
                            "fraction, beta = (W - d)/(6 d): a sensitivity of the bed's creep to beta"),
    "yade-full-quarter-beta": ({"contact": "yade-twelfth-walls"}, None, None,
                               "the reference model with the grains' side-wall friction at a quarter of the "
                               "mean-offset load fraction, beta = (W - d)/(12 d): the sensitivity between 0 and half"),
    "paper-contact": ({"contact": "paper"}, None, None,
                      "the validation scene's contact law until the eighth session: k_s = 2/7 k_n, a tangential "
                      "dashpot with the normal mode's damping ratio kept during gross slip (eq 2), no clamp"),
    "paper-contact-slip-drop": ({"contact": "paper-drop"}, None, None,
                                "that law with its tangential dashpot dropped during gross slip (Cundall)"),
    "none-no-viscous": (_with(_NONE, fluid={"viscous_stress": False}), None, None,
                        "no side walls, no viscous stress (the log-law wall value at the bed face)"),
}


#: the reference code's contact law (marker -> the grains' side-wall load fraction beta with mu_w = 0.4; 0: none)
_YADE_WALL_LOAD = {"yade": 0.0, "yade-third-walls": 0.5 / 18.0, "yade-sixth-walls": 0.5 / 36.0,
                   "yade-twelfth-walls": 0.5 / 72.0}


def variant_scene(variant: str, run: int, length: int, seed: int, device: str = "cpu"):
    """(scene, L/d, seed) of one variant of one run."""
    from warpflow.validation import frey2014

    changes, own_length, own_seed, _ = VARIANTS[variant]
    length = own_length or length
    seed = seed if own_seed is None else own_seed
    scene = frey2014.frey2014_scene(run, length, seed=seed, device=device)
    changes = {key: dict(value) if isinstance(value, dict) else value for key, value in changes.items()}
    marker = changes.get("contact") if isinstance(changes.get("contact"), str) else None
    k_n = frey2014.RIGIDITY * frey2014.static_pressure(frey2014.check_run(run).layers) * frey2014.DIAMETER
    if marker in _YADE_WALL_LOAD:
        changes["contact"] = {"tangential_stiffness": float(f"{0.5 * k_n:.6g}"), "tangential_dashpot": "none",
                              "tensile_normal": "clamp"}
        if _YADE_WALL_LOAD[marker] > 0.0:
            changes["contact"].update(side_wall_friction_coefficient=0.4, side_wall_load_fraction=_YADE_WALL_LOAD[marker])
    elif marker in ("paper", "paper-drop"):
        changes["contact"] = {"tangential_stiffness": float(f"{2.0 / 7.0 * k_n:.6g}"),  # as the old scene rounded it
                              "tangential_dashpot": "same_ratio", "tensile_normal": "allow",
                              "slip_dashpot": "drop" if marker == "paper-drop" else "keep"}
    if changes.get("numerics") == "half":
        changes["numerics"] = {"time_step": scene.numerics.time_step / 2}
        changes.setdefault("fluid", {})["update_interval"] = 2 * scene.fluid.update_interval
    if changes:
        scene = scene.replace(**changes)
    return scene, length, seed


def _one(variant: str, run: int, duration: float, length: int, device: str, seed: int) -> dict:
    from warpflow.validation import report

    scene, length, seed = variant_scene(variant, run, length, seed, device)
    try:
        result = report._case(run, duration, length, seed, device, report.DEFAULT_SAMPLE_INTERVAL,
                              report.DEFAULT_MINIMUM_START, False, scene=scene)
    except Exception as error:  # its message, not the exception: a SimulationError's result does not pickle
        return {"variant": variant, "error": f"{type(error).__name__}: {error}"}
    return {"variant": variant, "result": asdict(result)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", action="append", choices=sorted(VARIANTS), default=None)
    parser.add_argument("--run", type=int, nargs="+", default=[6, 20])
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--length", type=int, default=100)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", default="runs/frey2014-variants")
    args = parser.parse_args(argv)
    variants = args.variant or list(VARIANTS)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cases = [(v, r) for v in variants for r in args.run]
    rows = []
    keys = ["variant", "run", "length", "device", "qs_star", "qs_star_err", "qs_star_profile", "qs_star_measured",
            "rms_u_p", "rms_phi", "start", "averaged", "wall", "error"]
    partial = out / "variants.partial.csv"  # one row per finished case, as they finish (survives a killed batch)
    with partial.open("w", newline="") as handle:
        csv.DictWriter(handle, fieldnames=keys).writeheader()
    started = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = {pool.submit(_one, v, r, args.duration, args.length, args.device, args.seed): (v, r) for v, r in cases}
        for future in as_completed(futures):
            variant, run = futures[future]
            try:
                done = future.result()
            except Exception as error:  # one failed case does not stop the others
                done = {"error": f"{type(error).__name__}: {error}"}
            if "error" in done:
                print(f"{variant} run {run}: FAILED {done['error']}", flush=True)
                rows.append({"variant": variant, "run": run, "error": done["error"]})
                continue
            r = done["result"]
            (out / f"{variant}-run{run}.json").write_text(json.dumps(done, default=float))
            row = {"variant": variant, "run": run, "length": r["length_diameters"], "device": args.device,
                   "qs_star": r["qs_star"], "qs_star_err": r["qs_star_err"], "qs_star_profile": r["qs_star_profile"],
                   "qs_star_measured": r["qs_star_measured"], "rms_u_p": r["rms_u_p"], "rms_phi": r["rms_phi"],
                   "start": r["start_time"], "averaged": r["averaged_time"], "wall": r["wall_time"]}
            rows.append(row)
            with partial.open("a", newline="") as handle:
                csv.DictWriter(handle, fieldnames=keys).writerow(row)
            print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) and math.isfinite(v) else f"{k}={v}"
                           for k, v in row.items()), flush=True)
    with (out / "variants.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        for row in sorted(rows, key=lambda r: (r["variant"], r["run"])):
            writer.writerow(row)
    print(f"{len(cases)} cases in {time.perf_counter() - started:.0f} s; wrote {out / 'variants.csv'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The Frey (2014) validation: scenes from the facts, the measured data, the sampling pipeline, the outputs.

The short run checks that the pipeline runs and that the transport rate is
finite and positive (not agreement: that is ``warpflow validate frey2014``
and benchmarks/RESULTS.md).
"""

import argparse
import csv
import json
import math

import numpy as np
import pytest

from warpflow.validation import frey2014
from warpflow.validation.command import OUTPUT_NAMES, add_validate_parser, output_refusal
from warpflow.validation.pipeline import ProfileSampler, averages, bin_edges, sphere_volume_below
from warpflow.validation.report import format_table, validate_frey2014

D = frey2014.DIAMETER


# ---------------------------------------------------------------------------
# the scenes: the facts of the README
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("run, surface, layers", [(6, 0.053, 7.08), (14, 0.057, 7.37), (20, 0.059, 7.30)])
def test_scene_holds_the_facts(run, surface, layers):
    scene = frey2014.frey2014_scene(run, 60)
    assert scene.name == f"frey2014-run{run}"
    p, f, dom = scene.particles, scene.fluid, scene.domain
    assert (p.diameter, p.density, f.density, f.kinematic_viscosity) == (6e-3, 2500.0, 1000.0, 1e-6)
    assert math.radians(dom.slope) == pytest.approx(0.1, rel=1e-14)
    assert dom.length == pytest.approx(60 * D, rel=1e-14)
    assert scene.generated_particle_count() == round(layers * 60)
    assert scene.bed_top + f.depth == pytest.approx(surface, rel=1e-12)  # the free surface above z = 0
    bed = scene.bed_positions()
    assert len(bed) == 60
    levels = bed[:, 1] / (D / 12) + 5.5  # z = (k - 11/2) d / 12, k in 0..11
    np.testing.assert_allclose(levels, np.round(levels), atol=1e-9)
    assert levels.min() >= 0 and levels.max() <= 11
    # closures: the stated set, the same for every run
    assert (f.mixing_length, f.karman, f.max_volume_fraction, f.viscous_stress, f.fluid_fraction_in_stress) == (
        "li_sawamoto", 0.41, 0.51, True, True)
    assert (f.channel_width, f.side_wall_friction, f.drag_law, f.hindrance_exponent) == (
        6.5e-3, "yade_natural_log", "dallavalle_linear", 3.1)
    assert (f.turbulent_fluctuations, f.fluctuation_lifetime, f.fluctuation_spanwise) == ("random_walk", "local", True)
    assert dom.gravity_model == "steady"
    # contact: e = 0.5, mu = 0.4, k_n = 1e4 P d
    scales = scene.contact_scales
    assert scales.restitution_pp == pytest.approx(0.5, rel=1e-9)
    pressure = 1500.0 * 0.51 * layers * D * 9.81 * math.cos(0.1)
    assert scene.contact.normal_stiffness == pytest.approx(1e4 * pressure * D, rel=1e-5)
    assert scene.contact.friction_coefficient == 0.4
    # the tangential mode of the reference model's code (YADE's ViscElMat, Poisson ratio 0.5): k_s = k_n / 2, no
    # tangential dashpot, the normal force clamped at zero
    assert scene.contact.tangential_stiffness == pytest.approx(0.5 * scene.contact.normal_stiffness, rel=1e-5)
    assert (scene.contact.tangential_dashpot, scene.contact.tensile_normal) == ("none", "clamp")
    p_ = scene.particles
    mass = p_.density * math.pi / 6 * p_.diameter**3
    resolved = scene.contact.resolved(mass, 0.1 * mass * p_.diameter**2, p_.diameter)
    assert resolved.tangential_damping == 0.0 and resolved.normal_damping > 0.0
    assert scene.numerics.time_step <= scales.duration_pp / 19.9


def test_scene_refuses_bad_arguments():
    with pytest.raises(ValueError, match=r"run = 7: must be one of \[6, 14, 20\]"):
        frey2014.frey2014_scene(7)
    with pytest.raises(ValueError, match="length_diameters = 10: must be an integer >= 20"):
        frey2014.frey2014_scene(6, 10)


def test_presets_are_the_validation_scenes():
    from warpflow.presets import preset

    for run in (6, 14, 20):
        assert preset(f"frey2014-run{run}") == frey2014.frey2014_scene(run)


def test_measured_profiles_give_the_readme_transport_rates():
    for run, expected in ((6, 0.066), (20, 0.194)):
        measured = frey2014.measured_profile(run)
        qs = np.trapezoid(measured.phi * measured.u_p, measured.z_over_d * D) / frey2014.qs_star_scale()
        assert qs == pytest.approx(expected, rel=0.01)
        np.testing.assert_array_equal(frey2014.measurement_heights(run), measured.z_over_d)
    assert frey2014.measured_profile(14) is None
    z14 = frey2014.measurement_heights(14)
    assert z14[0] == 2.0 and z14[-1] == 10.0 and len(z14) == 121
    np.testing.assert_allclose(np.diff(z14), 1 / 15, rtol=1e-9)


# ---------------------------------------------------------------------------
# the sampler: exact sphere slices over the width
# ---------------------------------------------------------------------------


def test_sphere_slices_sum_to_the_sphere():
    r = 0.5 * D
    assert sphere_volume_below(np.array([r * 2]), r)[0] == pytest.approx(math.pi / 6 * D**3, rel=1e-14)
    assert sphere_volume_below(np.array([0.0]), r)[0] == pytest.approx(math.pi / 12 * D**3, rel=1e-14)
    assert sphere_volume_below(np.array([-r]), r)[0] == 0.0
    edges = bin_edges(np.arange(-10, 11) * 0.1 * D)
    slices = np.diff(sphere_volume_below(edges - 0.013 * D, r))
    assert slices.sum() == pytest.approx(math.pi / 6 * D**3, rel=1e-13)


class _View:
    """What ProfileSampler reads of a run."""

    def __init__(self, scene, positions, velocities, time):
        self.scene, self._p, self._v, self.time = scene, positions, velocities, time

    def positions(self):
        return self._p

    def velocities(self):
        return self._v

    def bed_positions(self):
        return np.zeros((0, 2))


def test_sampler_phi_of_a_layer_and_averages_with_errors():
    """A full layer of touching spheres at one height: phi over W integrates to (pi/6) d^3 N / (L W); u_p is the
    volume-weighted velocity, q = sum V u / (L W); averages recover the means of a synthetic series."""
    scene = frey2014.frey2014_scene(20, 20)
    n = 20
    positions = np.stack([(np.arange(n) + 0.5) * D, np.full(n, 3.0 * D)], axis=1)
    heights = np.arange(0, 6 * 15 + 1) / 15 * D
    sampler = ProfileSampler(heights, frey2014.WIDTH, every_steps=1)
    sampler.open(_View(scene, positions, None, 0.0))
    rng = np.random.default_rng(3)
    speeds = 0.1 + 0.01 * rng.standard_normal(400)
    for k, speed in enumerate(speeds):
        velocities = np.zeros((n, 2))
        velocities[:, 0] = speed
        sampler.write(_View(scene, positions, velocities, 0.01 * k))
    result = averages(sampler, start_time=0.0)
    dz = np.diff(sampler.edges)
    total = np.sum(result.phi * dz) * scene.domain.length * frey2014.WIDTH
    assert total == pytest.approx(n * math.pi / 6 * D**3, rel=1e-12)
    inside = result.phi > 0
    np.testing.assert_allclose(result.u_p[inside], speeds.mean(), rtol=1e-12)
    assert np.all(np.isnan(result.u_p[~inside]))
    assert result.q == pytest.approx(n * math.pi / 6 * D**3 * speeds.mean() / (scene.domain.length * frey2014.WIDTH), rel=1e-12)
    # batch-means error of a white series: s / sqrt(T) within its own ~25 % uncertainty
    expected = 0.01 / math.sqrt(400) * n * math.pi / 6 * D**3 / (scene.domain.length * frey2014.WIDTH)
    assert 0.6 * expected < result.q_err < 1.5 * expected
    assert result.q_profile == pytest.approx(result.q, rel=0.02)  # trapezoid over the bins of the layer


# ---------------------------------------------------------------------------
# the pipeline end to end (short; the transport rate only has to be finite and positive)
# ---------------------------------------------------------------------------


def test_short_validation_run_writes_every_output(tmp_path, device):
    out = tmp_path / "validate"
    lines = []

    class Stream:
        def write(self, text):
            lines.append(text)

        def flush(self):
            pass

    results = validate_frey2014(runs=(20,), duration=0.3, length=20, out=out, minimum_start=0.1, stream=Stream(),
                               device=device)
    (result,) = results
    assert math.isfinite(result.qs_star) and result.qs_star > 0.0
    assert math.isfinite(result.qs_star_err) and result.qs_star_err >= 0.0
    assert result.rms_phi is not None and math.isfinite(result.rms_phi)
    assert result.wall_time > 0 and result.simulated_time == pytest.approx(0.3, rel=1e-3)
    for name in OUTPUT_NAMES:
        assert (out / name).is_file(), name
    with (out / "validation.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == ["run", "z_over_d", "phi", "u_p", "phi_err", "u_p_err"]
    assert len(rows) == len(frey2014.measurement_heights(20))
    with (out / "qs_star.csv").open() as handle:
        (row,) = list(csv.DictReader(handle))
    assert list(row) == ["run", "qs_star", "qs_star_err"] and float(row["qs_star"]) == pytest.approx(result.qs_star)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["command"] == "warpflow validate frey2014"
    table = "".join(lines)
    assert "Qs* simulated" in table and "RMS u_p" in table
    # the folder is recognised as validate's own: it may be written again; a foreign file in it may not
    assert output_refusal(out) is None
    (out / "notes.txt").write_text("mine")
    assert "holds 'notes.txt'" in output_refusal(out)


def test_output_refusals(tmp_path):
    assert output_refusal(tmp_path / "new") is None
    assert output_refusal(tmp_path) is None  # empty
    (tmp_path / "qs_star.csv").write_text("not ours")
    assert "was not written by warpflow validate" in output_refusal(tmp_path)
    assert "a file, not a folder" in output_refusal(tmp_path / "qs_star.csv")


def test_validate_parser_arguments():
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")

    def flags(p, defaults):
        p.add_argument("-q", "--quiet", action="store_true")

    add_validate_parser(sub, seconds=float, device=str, epilog="", global_flags=flags)
    args = parser.parse_args(["validate", "frey2014", "--run", "6", "--run", "20", "--duration", "5", "--out", "x"])
    assert (args.case, args.run, args.duration, args.out, args.length) == ("frey2014", [6, 20], 5.0, "x", 400)
    with pytest.raises(SystemExit):
        parser.parse_args(["validate", "frey2014", "--run", "7"])
    with pytest.raises(SystemExit):
        parser.parse_args(["validate", "frey2014", "--length", "5"])
    assert args.jobs is None and parser.parse_args(["validate", "frey2014", "--jobs", "2"]).jobs == 2
    assert not args.fresh and parser.parse_args(["validate", "frey2014", "--fresh"]).fresh
    with pytest.raises(SystemExit):
        parser.parse_args(["validate", "frey2014", "--jobs", "0"])


def test_table_marks_the_targets():
    from warpflow.validation.report import CaseResult

    def case(run, qs, measured, rms_u, rms_phi):
        return CaseResult(run=run, z_over_d=[], phi=[], phi_err=[], u_p=[], u_p_err=[], qs_star=qs, qs_star_err=0.001,
                          qs_star_profile=qs, qs_star_measured=measured, rms_u_p=rms_u, rms_phi=rms_phi, rms_points=1,
                          start_time=1.0, averaged_time=10.0, simulated_time=11.0, wall_time=5.0, length_diameters=100,
                          particles=708, q_tau_int_samples=1.0, timings={})

    table = format_table([case(6, 0.07, 0.066, 0.02, 0.05), case(14, 0.1, None, None, None), case(20, 0.1, 0.194, 0.06, 0.09)])
    lines = table.splitlines()
    assert "yes" in lines[2] and "NO" not in lines[2]
    assert "(prediction)" in lines[3]
    assert lines[4].count("NO") == 3


# ---------------------------------------------------------------------------
# runs in parallel (--jobs): the same numbers as one after another; a run that stops is named
# ---------------------------------------------------------------------------


class _Quiet:
    def write(self, text):
        pass

    def flush(self):
        pass


def test_parallel_runs_give_the_numbers_of_sequential_runs(tmp_path):
    """Each case in its own process (jobs = 2) gives the same numbers, bit for bit, as the cases one after another
    in this process: a case shares nothing with another; the results come back in the order of ``runs``."""
    kwargs = dict(runs=(20, 6), duration=0.2, length=20, minimum_start=0.1, stream=_Quiet())
    one = validate_frey2014(out=tmp_path / "one", jobs=1, **kwargs)
    two = validate_frey2014(out=tmp_path / "two", jobs=2, **kwargs)
    assert [r.run for r in two] == [20, 6]
    for a, b in zip(one, two):
        assert (a.qs_star, a.qs_star_err, a.phi, a.u_p, a.phi_err) == (b.qs_star, b.qs_star_err, b.phi, b.u_p, b.phi_err)
    assert (tmp_path / "one" / "validation.csv").read_text() == (tmp_path / "two" / "validation.csv").read_text()
    assert json.loads((tmp_path / "two" / "summary.json").read_text())["settings"]["jobs"] == 2


def test_a_parallel_run_that_stops_is_named():
    """A worker's unstable run (dt at 0.95 of the single-contact limit in a 7-layer pile) is raised in the
    parent as a SimulationError naming the run and carrying the stop's message."""
    from warpflow.records import SimulationError

    limit = frey2014.frey2014_scene(6, 20).contact_scales.stability_limit
    with pytest.raises(SimulationError, match=r"frey2014 run (6|20) seed 0: .*unstable at step"):
        validate_frey2014(runs=(6, 20), duration=0.2, length=20, out="unused", jobs=2, stream=_Quiet(),
                          assignments=[f"numerics.time_step={0.95 * limit!r}"])


def test_default_jobs_and_refusal():
    from warpflow.validation.report import default_jobs

    assert default_jobs((6,), None) == 1
    assert default_jobs((6, 14, 20), "cuda:0") == 1
    assert 1 <= default_jobs((6, 14, 20), "cpu") <= 3
    with pytest.raises(ValueError, match="jobs = 0: must be an integer >= 1"):
        validate_frey2014(runs=(6,), jobs=0, out="unused")


# ---------------------------------------------------------------------------
# an interrupted validation resumes: each run's result is kept as it ends
# ---------------------------------------------------------------------------


def test_an_interrupted_validation_resumes_with_the_runs_it_finished(tmp_path, monkeypatch):
    """A Ctrl-C during the second run leaves the first run's case file; started again into the same folder the
    validation loads that run (bit for bit the numbers of a run from scratch) and runs only the other; other
    settings, or resume=False, run it again."""
    from warpflow.validation import report

    out = tmp_path / "v"
    kwargs = dict(duration=0.2, length=20, minimum_start=0.1, stream=_Quiet(), jobs=1)
    real_case = report._case
    calls = []

    def interrupted(run, *args, **kw):
        calls.append(run)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real_case(run, *args, **kw)

    monkeypatch.setattr(report, "_case", interrupted)
    with pytest.raises(KeyboardInterrupt):
        validate_frey2014(runs=(20, 6), out=out, **kwargs)
    assert sorted(p.name for p in out.iterdir()) == ["case-run20-seed0.json"]
    assert output_refusal(out) is None  # the folder of a stopped validation may be written again

    def counted(run, *args, **kw):
        calls.append(run)
        return real_case(run, *args, **kw)

    monkeypatch.setattr(report, "_case", counted)
    calls.clear()
    resumed = validate_frey2014(runs=(20, 6), out=out, **kwargs)
    assert calls == [6]  # run 20 loaded, not run
    assert json.loads((out / "summary.json").read_text())["settings"]["loaded"] == [[20, 0]]
    scratch = validate_frey2014(runs=(20, 6), out=tmp_path / "scratch", **kwargs)
    for a, b in zip(resumed, scratch):
        assert (a.qs_star, a.qs_star_err, a.phi, a.u_p, a.u_p_err) == (b.qs_star, b.qs_star_err, b.phi, b.u_p, b.u_p_err)
    calls.clear()
    validate_frey2014(runs=(20,), out=out, **{**kwargs, "duration": 0.25})  # other settings: run again
    validate_frey2014(runs=(6,), out=out, resume=False, **kwargs)  # asked to: run again
    assert calls == [20, 6]


def test_case_files_of_others_are_not_ours(tmp_path):
    from warpflow.validation.cases import CASE_FILE, CASE_NAME

    assert all(CASE_NAME.fullmatch(CASE_FILE.format(run=run, seed=seed)) for run in frey2014.RUNS for seed in (0, 17))
    assert not CASE_NAME.fullmatch("case-run7-seed0.json")
    (tmp_path / "case-run6-seed0.json").write_text(json.dumps({"command": "something else"}))
    assert "was not written by warpflow validate" in output_refusal(tmp_path)


# ---------------------------------------------------------------------------
# realisations: every run with several seeds, combined
# ---------------------------------------------------------------------------


def _synthetic(run, seed, qs, phi, u_p, u_err):
    from warpflow.validation.cases import CaseResult

    n = len(phi)
    return CaseResult(run=run, z_over_d=list(range(n)), phi=list(phi), phi_err=[0.01] * n, u_p=list(u_p), u_p_err=list(u_err),
                      qs_star=qs, qs_star_err=0.001, qs_star_profile=qs, qs_star_measured=None, rms_u_p=None, rms_phi=None,
                      rms_points=0, start_time=2.0 + seed, averaged_time=10.0, simulated_time=12.0, wall_time=100.0,
                      length_diameters=20, particles=150, q_tau_int_samples=3.0, timings={"dem": 1.0}, seed=seed)


def test_realisations_combine_as_numpy_says():
    """The mean over realisations and its standard error between them against numpy's nanmean and nanstd (ddof 1)
    over sqrt(count); a height that only one realisation reached keeps that one's own error."""
    from warpflow.validation.cases import combine_realisations

    nan = math.nan
    cases = [_synthetic(14, 0, 0.10, [0.5, 0.4, 0.1], [0.001, 0.05, nan], [1e-4, 1e-3, nan]),
             _synthetic(14, 1, 0.13, [0.52, 0.38, 0.0], [0.002, 0.07, nan], [1e-4, 1e-3, nan]),
             _synthetic(14, 2, 0.16, [0.49, 0.41, 0.05], [0.004, 0.06, 0.3], [1e-4, 1e-3, 0.02])]
    combined = combine_realisations(cases)
    u = np.array([c.u_p for c in cases])
    counts = np.isfinite(u).sum(axis=0)
    assert combined.realisations == 3 and combined.seed == 0 and combined.qs_star_realisations == [0.10, 0.13, 0.16]
    assert combined.qs_star == pytest.approx(0.13, rel=1e-12)
    assert combined.qs_star_err == pytest.approx(np.std([0.10, 0.13, 0.16], ddof=1) / math.sqrt(3), rel=1e-12)
    assert combined.phi == pytest.approx(np.mean([c.phi for c in cases], axis=0).tolist(), rel=1e-12)
    np.testing.assert_allclose(combined.u_p, np.nanmean(u, axis=0), rtol=1e-12)
    np.testing.assert_allclose(combined.u_p_err[:2], np.nanstd(u[:, :2], axis=0, ddof=1) / np.sqrt(counts[:2]), rtol=1e-12)
    assert combined.u_p_err[2] == 0.02  # one realisation there: its own error
    assert combined.wall_time == 300.0 and combined.start_time == 4.0 and combined.timings == {"dem": 3.0}
    assert combine_realisations(cases[:1]) is cases[0]
    with pytest.raises(ValueError, match="runs \\[6, 14\\]"):
        combine_realisations([cases[0], _synthetic(6, 1, 0.1, [0.5], [0.1], [0.01])])


def test_validation_with_two_realisations_reports_their_mean(tmp_path):
    """--realisations 2: both seeds run (their case files kept), the run's row is their mean with the error between
    them; each one's result is in summary.json, and each equals a validation of that seed alone."""
    kwargs = dict(runs=(20,), duration=0.2, length=20, minimum_start=0.1, stream=_Quiet(), jobs=1)
    (both,) = validate_frey2014(out=tmp_path / "two", realisations=2, **kwargs)
    assert sorted(p.name for p in (tmp_path / "two").glob("case-*")) == ["case-run20-seed0.json", "case-run20-seed1.json"]
    (one,) = validate_frey2014(out=tmp_path / "s1", seed=1, **kwargs)
    summary = json.loads((tmp_path / "two" / "summary.json").read_text())
    each = summary["settings"]["each_realisation"]
    assert [e["seed"] for e in each] == [0, 1] and each[1]["qs_star"] == one.qs_star and each[1]["u_p"] == one.u_p
    assert both.realisations == 2 and both.qs_star == pytest.approx(0.5 * (each[0]["qs_star"] + one.qs_star), rel=1e-12)
    assert both.qs_star_err == pytest.approx(abs(each[0]["qs_star"] - one.qs_star) / 2, rel=1e-9)
    with pytest.raises(ValueError, match="realisations = 0"):
        validate_frey2014(out=tmp_path / "x", realisations=0, **kwargs)


def test_the_benchmark_variants_rebuild_the_contact_laws_they_name():
    """benchmarks/frey2014_validation.py: "yade-contact" is the validation scene (its law since the ninth session),
    "paper-contact" the scene's law until then (k_s = 2/7 k_n as the scene rounded it, the same-ratio tangential
    dashpot kept in gross slip, no clamp), "yade-full" adds the grains' side-wall friction at (W - d)/(3 d)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import frey2014_validation as variants

    for run in (6, 14, 20):
        scene = frey2014.frey2014_scene(run, 60)
        assert variants.variant_scene("yade-contact", run, 60, 0)[0] == scene
        paper = variants.variant_scene("paper-contact", run, 60, 0)[0].contact
        k_n = frey2014.RIGIDITY * frey2014.static_pressure(frey2014.check_run(run).layers) * D
        assert paper.tangential_stiffness == float(f"{2.0 / 7.0 * k_n:.6g}")
        assert (paper.tangential_dashpot, paper.slip_dashpot, paper.tensile_normal) == ("same_ratio", "keep", "allow")
        assert paper.normal_stiffness == scene.contact.normal_stiffness
        full = variants.variant_scene("yade-full", run, 60, 0)[0].contact
        assert (full.side_wall_friction_coefficient, full.side_wall_load_fraction) == (0.4, pytest.approx(0.5 / 18.0))
        assert variants.variant_scene("paper-contact-slip-drop", run, 60, 0)[0].contact.slip_dashpot == "drop"

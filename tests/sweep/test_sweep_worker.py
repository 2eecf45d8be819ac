"""run_points, what a dask worker runs: a batch in, one result per point in order, a failure kept in its result."""

from warpflow.presets import preset
from warpflow.store import is_store, open_store
from warpflow.sweep import PointTask, run_points

SCENE = preset("paper-tau1.0").replace(domain={"length": 0.05}, output={"interval": 5e-5}, fluid={"update_interval": 50})


def test_a_batch_runs_one_after_another_and_a_failure_stays_in_its_result(tmp_path):
    good = PointTask("p0000", SCENE.to_toml(), 200, str(tmp_path / "runs" / "p0000"))
    bad = PointTask("p0001", SCENE.replace(fluid={"max_iterations": 1}).to_toml(), 200, str(tmp_path / "runs" / "p0001"))
    broken = PointTask("p0002", "not toml", 200, str(tmp_path / "runs" / "p0002"))
    (tmp_path / "runs" / "p0003").mkdir(parents=True)
    (tmp_path / "runs" / "p0003" / "mine.txt").write_text("keep")
    occupied = PointTask("p0003", SCENE.to_toml(), 200, str(tmp_path / "runs" / "p0003"))
    results = run_points([good, bad, broken, occupied], "cpu")
    assert [r.id for r in results] == ["p0000", "p0001", "p0002", "p0003"]
    assert [r.status for r in results] == ["done", "failed", "failed", "failed"]
    assert results[0].steps == 200 and results[0].device == "cpu" and results[0].cpu_time > 0 and ":" in results[0].worker
    assert is_store(tmp_path / "runs" / "p0000") and open_store(tmp_path / "runs" / "p0000").output_count == 5
    assert "no convergence in max_iterations = 1" in results[1].message
    assert results[2].message.startswith("TOMLDecodeError")
    assert "not a warpflow store" in results[3].message  # never replaced
    assert (tmp_path / "runs" / "p0003" / "mine.txt").read_text() == "keep"
    assert all("\n" not in r.message for r in results)


def _arrays(path):
    import zarr

    out = {}

    def walk(group, prefix):
        for name, node in group.members():
            if isinstance(node, zarr.Array):
                out[prefix + name] = node[...]
            else:
                walk(node, prefix + name + "/")

    walk(zarr.open_group(str(path), mode="r"), "")
    return out


def test_a_batch_as_ensembles_gives_each_point_its_single_run_store(tmp_path):
    """ensemble=True (the CUDA default; here on the CPU): agreeing points share one ensemble, a point with another
    substep count and a broken one run alone; every store equals the store of the point run alone, array by array."""
    import numpy as np

    scenes = [SCENE, SCENE.replace(domain={"slope": 14.0}), SCENE.replace(fluid={"drag_coefficient": 1.0}, numerics={"seed": 3})]

    def tasks(folder):
        out = [PointTask(f"p{k:04d}", s.to_toml(), 200, str(tmp_path / folder / f"p{k:04d}")) for k, s in enumerate(scenes)]
        out.append(PointTask("p0003", SCENE.to_toml(), 150, str(tmp_path / folder / "p0003")))  # other steps: alone
        out.append(PointTask("p0004", "not toml", 200, str(tmp_path / folder / "p0004")))
        return out

    batched = run_points(tasks("ens"), "cpu", ensemble=True)
    alone = run_points(tasks("one"), "cpu", ensemble=False)
    assert [r.status for r in batched] == ["done", "done", "done", "done", "failed"]
    assert [r.status for r in alone] == [r.status for r in batched]
    assert all("in an ensemble of 3" in r.message for r in batched[:3]) and "ensemble" not in batched[3].message
    for k in range(4):
        a, b = _arrays(tmp_path / "ens" / f"p{k:04d}"), _arrays(tmp_path / "one" / f"p{k:04d}")
        assert sorted(a) == sorted(b) and len(a) > 10
        for name in a:
            assert np.array_equal(a[name], b[name], equal_nan=a[name].dtype.kind == "f"), (k, name)


def test_each_worker_of_a_cuda_sweep_gets_its_own_card():
    from warpflow.sweep import pinned_device

    assert [pinned_device("cuda", 4, name) for name in (0, 1, 2, 3, 5)] == ["cuda:0", "cuda:1", "cuda:2", "cuda:3", "cuda:1"]
    assert pinned_device("cuda", 1, 3) == "cuda"  # one card: the scenes' default
    assert pinned_device("cuda:2", 4, 1) == "cuda:2" and pinned_device("cpu", 4, 1) == "cpu"
    assert pinned_device("cuda", 4, "tcp-worker-a") == "cuda"  # an external cluster's worker named otherwise
    assert pinned_device("cuda", 4) == "cuda"  # not inside a dask worker


def test_an_ensemble_of_points_reports_its_progress(tmp_path, monkeypatch, capsys):
    """progress=True: the worker's ensemble writes progress lines (here one per chunk: log_every = 0) on stderr."""
    import functools

    import warpflow.ensemble.ensemble as ensemble_module
    from warpflow.writers import ProgressBar

    monkeypatch.setattr(ensemble_module, "ProgressBar", functools.partial(ProgressBar, log_every=0.0))
    monkeypatch.setattr("warpflow.log.is_configured", lambda: False)  # printed on stderr, as in a worker (no logging set up)
    tasks = [PointTask(f"p{k:04d}", SCENE.replace(numerics={"seed": k}).to_toml(), 200, str(tmp_path / f"p{k:04d}")) for k in range(2)]
    results = run_points(tasks, "cpu", ensemble=True, progress=True)
    assert [r.status for r in results] == ["done", "done"]
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warpflow: t = ")]
    assert len(lines) >= 5 and lines[-1].startswith("warpflow: t = 0.0002 s: 0.0002 of 0.0002 s simulated (100%)")
    quiet = run_points([PointTask("q", SCENE.to_toml(), 200, str(tmp_path / "q")), PointTask("r", SCENE.to_toml(), 200, str(tmp_path / "r"))],
                       "cpu", ensemble=True)
    assert [r.status for r in quiet] == ["done", "done"] and "warpflow: t = " not in capsys.readouterr().err

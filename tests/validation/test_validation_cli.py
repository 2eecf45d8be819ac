"""``warpflow validate frey2014``: a short run through the command line, and its refusals (one line, exit 2)."""

import csv

from warpflow.cli import main


def test_validate_command_short_run(tmp_path, capsys, device):
    out = tmp_path / "v"
    assert main(["validate", "frey2014", "--run", "20", "--duration", "0.3", "--length", "20", "--out", str(out),
                 "--no-progress", "--device", device]) == 0
    printed = capsys.readouterr().out
    assert "Qs* simulated" in printed and "frey2014 run 20" in printed
    with (out / "qs_star.csv").open() as handle:
        (row,) = list(csv.DictReader(handle))
    assert row["run"] == "20" and float(row["qs_star"]) > 0.0
    # again into the same folder: its own outputs are replaced
    assert main(["validate", "frey2014", "--run", "20", "--duration", "0.3", "--length", "20", "--out", str(out),
                 "--no-progress", "--device", device]) == 0


def test_validate_refusals(tmp_path, capsys):
    (tmp_path / "mine.txt").write_text("keep")
    assert main(["validate", "frey2014", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds 'mine.txt'" in err and (tmp_path / "mine.txt").read_text() == "keep"
    assert main(["validate", "frey2014", "--run", "7"]) == 2
    assert "invalid choice: 7" in capsys.readouterr().err
    assert main(["validate", "frey2014", "--duration", "-1"]) == 2
    assert main(["validate", "nikuradse"]) == 2


def test_validate_set_changes_every_scene_and_is_recorded(tmp_path, capsys):
    """--set applies to every run's scene (here the fluid's side walls off): the run goes, the change is
    printed and kept in summary.json; a bad field or value is refused in one line before any run starts."""
    import json

    out = tmp_path / "v"
    assert main(["validate", "frey2014", "--run", "20", "--duration", "0.3", "--length", "20", "--out", str(out),
                 "--no-progress", "--set", 'fluid.side_wall_friction="none"']) == 0
    assert 'scene changes (every run): fluid.side_wall_friction="none"' in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["set"] == ['fluid.side_wall_friction="none"']
    for bad, message in (('fluid.side_wall_friction="rough"', "fluid.side_wall_friction"),
                         ("fluid.no_such_field=1", "no_such_field")):
        assert main(["validate", "frey2014", "--run", "6", "--out", str(tmp_path / "w"), "--set", bad]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err and "frey2014 run" not in err
    assert not (tmp_path / "w").exists()  # refused before any compute: nothing written

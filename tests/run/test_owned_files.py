"""`--force` and sweeps delete only what survnet wrote (issue 25 item 1): a folder is emptied only if
it holds nothing but survnet's files or is marked `.survnet-run`; the scenario and the user's files
are never deleted; the same rule when a sweep writes into `--out` or replaces a run folder."""

import csv
import json
from pathlib import Path

import pytest

from bridge import cli
from bridge.config import load_scenario
from bridge.inprocess.engine import run_inprocess
from bridge.run import owned_files as runfolder
from bridge.run.outputs import FIGURES, seal_summary, write_outputs

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")


def _run(scenario, out, *extra) -> int:
    return cli.main(["run", str(scenario), "--steps", "20", "--quiet", "--no-plots", "--out", str(out), *extra])


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None) for p in sorted(folder.rglob("*"))}


def _user_folder(folder: Path, names: dict[str, str]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for rel, text in names.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(text)
    return folder


# -- the cases --------------------------------------------------------------------------------


def test_force_with_out_dot_keeps_the_scenario_and_the_users_notes(tmp_path, monkeypatch, capsys):
    mydir = _user_folder(tmp_path / "mydir", {"my.yaml": Path(BOIDS).read_text(), "notes.txt": "mine"})
    before = _snapshot(mydir)
    monkeypatch.chdir(mydir)
    assert _run("my.yaml", ".", "--force") == 2
    err = capsys.readouterr().err
    assert err.startswith("survnet: error: --out .: holds 2 entries survnet did not write (my.yaml, notes.txt)")
    assert "--force deletes only survnet's own files" in err
    assert _snapshot(mydir) == before  # nothing deleted, nothing written (not even the marker)


def test_force_into_an_unrelated_folder_is_refused_and_it_stays_intact(tmp_path, capsys):
    thesis = _user_folder(tmp_path / "thesis", {"thesis.tex": "\\begin{document}", "sub/chapter1.tex": "..."})
    before = _snapshot(thesis)
    assert _run(BOIDS, thesis, "--force") == 2
    assert f"--out {thesis}: holds 2 entries survnet did not write (sub/, thesis.tex)" in capsys.readouterr().err
    assert _snapshot(thesis) == before


def test_a_refusal_names_the_first_entries_and_their_count(tmp_path, capsys):
    many = _user_folder(tmp_path / "many", {f"file{i}.txt": "x" for i in range(8)} | {"metrics.csv": "a,b\n"})
    assert _run(BOIDS, many, "--force") == 2
    err = capsys.readouterr().err
    assert "holds 8 entries survnet did not write (file0.txt, file1.txt, file2.txt, file3.txt, file4.txt, ... (8 in all))" in err
    assert (many / "metrics.csv").read_text() == "a,b\n"  # not deleted either: the folder is not a run folder


def test_force_reruns_into_its_own_previous_run_folder(tmp_path):
    out = tmp_path / "r"
    assert cli.main(["run", BOIDS, "--steps", "20", "--quiet", "--out", str(out)]) == 0  # with figures
    assert cli.main(["view", str(out), "--no-open"]) == 0
    (out / "tlogs").mkdir()
    (out / "tlogs" / "uav0.tlog").write_bytes(b"an older sitl flight")
    (out / ".metrics.csv.tmp-x1y2").write_text("a killed writer's")
    assert _run(BOIDS, out, "--force", "--seed", "3") == 0
    assert sorted(p.name for p in out.iterdir()) == [".survnet-run", "metrics.csv", "summary.json", "trajectories.npz"]
    assert json.loads((out / "summary.json").read_text())["seed"] == 3
    # a run folder of an older survnet (no marker) holding only survnet's files is emptied too
    (out / ".survnet-run").unlink()
    assert _run(BOIDS, out, "--force", "--seed", "4") == 0
    assert json.loads((out / "summary.json").read_text())["seed"] == 4


def test_force_in_a_marked_run_folder_keeps_what_the_user_added(tmp_path):
    out = tmp_path / "r"
    assert cli.main(["run", BOIDS, "--steps", "20", "--quiet", "--out", str(out)]) == 0
    assert (out / ".survnet-run").is_file() and (out / "components.png").is_file()
    _user_folder(out, {"notes.txt": "seed 1 looked odd", "analysis/plot.py": "print(1)"})
    assert _run(BOIDS, out, "--force", "--seed", "3") == 0
    assert (out / "notes.txt").read_text() == "seed 1 looked odd" and (out / "analysis" / "plot.py").exists()
    assert not (out / "components.png").exists()  # survnet's own old files are gone
    assert json.loads((out / "summary.json").read_text())["seed"] == 3


@pytest.mark.parametrize("clash", ["metrics.csv/", "tlogs/notes.txt", "ardupilot/readme.txt"])
def test_force_refuses_a_survnet_name_holding_something_else(tmp_path, capsys, clash):
    out = tmp_path / "r"
    assert _run(BOIDS, out) == 0
    if clash.endswith("/"):
        (out / "metrics.csv").unlink()
        (out / "metrics.csv").mkdir()
        (out / "metrics.csv" / "mine.txt").write_text("x")
    else:
        _user_folder(out, {clash: "mine"})
    before = _snapshot(out)
    assert _run(BOIDS, out, "--force") == 2
    assert f"holds 1 entry survnet did not write ({clash})" in capsys.readouterr().err
    assert _snapshot(out) == before


def test_force_reruns_over_an_operation_run_with_its_launched_sitls_files(tmp_path):
    """An operation flown through --ardupilot leaves ardupilot/operation.parm beside ardupilot/uav<i>/
    (bridge/sitl/autopilots.with_operation): the run's own, so --force may replace it."""
    out = tmp_path / "r"
    assert _run(BOIDS, out) == 0
    _user_folder(out, {"ardupilot/operation.parm": "BATT_CAPACITY 1406\n", "ardupilot/uav0/arducopter.log": "x"})
    assert _run(BOIDS, out, "--force") == 0
    assert not (out / "ardupilot").exists()


def test_force_never_deletes_nor_overwrites_the_scenario_file(tmp_path, capsys):
    """YAML reads JSON: a scenario may even be called summary.json."""
    import yaml

    out = tmp_path / "r"
    assert _run(BOIDS, out) == 0
    scenario = out / "summary.json"
    scenario.write_text(json.dumps(yaml.safe_load(Path(BOIDS).read_text())))
    text = scenario.read_text()
    assert _run(scenario, out, "--force") == 2
    assert "holds 1 entry survnet did not write (summary.json)" in capsys.readouterr().err
    assert scenario.read_text() == text
    # under its own name in a marked folder it is simply kept
    scenario.rename(out / "my.yaml")
    assert _run(out / "my.yaml", out, "--force") == 0
    assert (out / "my.yaml").read_text() == text


def test_an_old_summary_is_never_a_list_of_files_to_delete(tmp_path):
    out = _user_folder(tmp_path / "r", {"notes.txt": "mine", "summary.json": json.dumps(
        {"figures": ["notes.txt", "../outside.txt", "components.png"]}), "components.png": "old figure"})
    (tmp_path / "outside.txt").write_text("mine too")
    sc = load_scenario(BOIDS, {"steps": 10, "output.plots": False})
    write_outputs(out, sc, run_inprocess(sc), 10)
    assert (out / "notes.txt").read_text() == "mine" and (tmp_path / "outside.txt").read_text() == "mine too"
    assert not (out / "components.png").exists()  # a figure it drew: removed, not redrawn


# -- the catalogue matches what survnet writes ---------------------------------------------------------


def test_every_file_a_run_writes_is_in_the_catalogue(tmp_path):
    out = tmp_path / "r"
    assert cli.main(["run", BOIDS, "--steps", "20", "--quiet", "--out", str(out), "--engine", "sitl",
                     "--set", "sitl.mock_base_port=0", "--set", "output.checkpoint_steps=0",
                     "--set", "uav.mobility=multicopter", "--set", "uav.spares=1"]) == 0  # an operation: fleet.png too
    assert cli.main(["view", str(out), "--no-open"]) == 0
    assert json.loads((out / "summary.json").read_text())["figures"] == list(FIGURES)
    c = runfolder.run_contents(out)
    assert c.marked and not c.foreign and not c.clashes, (c.foreign, c.clashes)
    assert {p.name for p in c.ours} >= {"tlogs", "metrics.csv", "view.html", *FIGURES}


# -- sweeps ---------------------------------------------------------------------------------------------


def _sweep(out, *extra) -> int:
    return cli.main(["sweep", BOIDS, "--planners", "static", "--seeds", "1-2", "--steps", "10", "--out", str(out),
                     "--jobs", "1", "--quiet", *extra])


def test_a_sweep_into_a_folder_of_other_files_is_refused_before_anything_runs(tmp_path, capsys):
    thesis = _user_folder(tmp_path / "thesis", {"thesis.tex": "x", "sub/a.tex": "y", "sweep.csv": "my own table"})
    before = _snapshot(thesis)
    assert _sweep(thesis) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"survnet: error: --out {thesis}: holds 2 entries survnet did not write (sub/, thesis.tex)")
    assert _snapshot(thesis) == before


def test_a_sweep_folder_keeps_added_notes_and_an_old_unmarked_one_is_still_the_sweeps(tmp_path):
    out = tmp_path / "sw"
    assert _sweep(out) == 0
    assert (out / ".survnet-sweep").is_file()
    (out / "notes.md").write_text("mine")
    assert _sweep(out) == 0 and (out / "notes.md").read_text() == "mine"
    (out / "notes.md").unlink()
    (out / ".survnet-sweep").unlink()  # a sweep folder of an older survnet: tables and run folders only
    assert _sweep(out) == 0


def test_a_sweep_replaces_a_run_folder_only_if_it_holds_nothing_else(tmp_path, capsys):
    out = tmp_path / "sw"
    assert _sweep(out) == 0
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    redo = out / rows[1]["run_dir"]
    summary = json.loads((redo / "summary.json").read_text())
    (redo / "summary.json").write_text(seal_summary(summary | {"partial": True}))  # to be redone
    (redo / "notes.txt").write_text("mine")
    before = _snapshot(redo)
    capsys.readouterr()
    assert _sweep(out) == 1
    err = capsys.readouterr().err
    assert f"failed: {redo.name} (seed 2): NotOurs: {redo}: holds 1 entry survnet did not write (notes.txt)" in err
    assert _snapshot(redo) == before
    (redo / "notes.txt").unlink()
    assert _sweep(out) == 0
    assert json.loads((redo / "summary.json").read_text())["partial"] is False


def test_a_file_force_cannot_delete_is_an_error_not_a_traceback(tmp_path, capsys, monkeypatch):
    out = tmp_path / "r"
    assert _run(BOIDS, out) == 0
    (out / "tlogs").mkdir()
    (out / "tlogs" / "uav0.tlog").write_bytes(b"old")

    def refuse(path, *args, **kwargs):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(runfolder.shutil, "rmtree", refuse)
    assert _run(BOIDS, out, "--force") == 2
    assert capsys.readouterr().err.startswith(f"survnet: error: --out {out}: Permission denied: {out / 'tlogs'}")

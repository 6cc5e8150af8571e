"""survnet view without a browser: the page's data (pure), the HTML file, the command's errors."""

import base64
import json
import re

import numpy as np
import pytest

from bridge.cli import main
from bridge.view.page import render_html, write_page
from bridge.view.payload import ViewError, load_run, prepare, to_payload


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("view") / "run"
    assert main(["run", "scenarios/paper_boids.yaml", "--steps", "150", "--planner", "relay", "--out", str(out),
                 "--quiet", "--no-plots"]) == 0
    return out


def test_prepare_keeps_every_kth_frame_and_the_last(run_dir):
    traj, metrics = load_run(run_dir)
    vd = prepare(traj, metrics, max_frames=40)
    assert vd.frame_stride == 4 and vd.recorded_frames == 150
    assert list(vd.steps) == list(traj["step"][::4]) + [150]  # 1, 5, ..., 149, then the last
    k = list(traj["step"]).index(int(vd.steps[3]))
    np.testing.assert_array_equal(vd.uav_xy[3], traj["uav_xy"][k])
    np.testing.assert_array_equal(vd.ground_xy[-1], traj["ground_xy"][-1])
    assert len(vd.metrics["components"]) == 150  # metrics stay at full resolution


def test_ranks_are_the_metrics_components(run_dir):
    """Colouring by component: as many distinct ranks as metrics.csv's components, 0 = largest."""
    traj, metrics = load_run(run_dir)
    vd = prepare(traj, metrics, max_frames=1000)
    comps = dict(zip(metrics["step"], metrics["components"]))
    largest = dict(zip(metrics["step"], metrics["largest"]))
    for step, rank in zip(vd.steps, vd.rank):
        assert len(np.unique(rank)) == comps[step]
        assert np.count_nonzero(rank == 0) == largest[step]
        sizes = np.bincount(rank)
        assert np.all(np.diff(sizes) <= 0)  # ranked by size


def test_payload_round_trips_through_base64(run_dir):
    traj, metrics = load_run(run_dir)
    p = json.loads(json.dumps(to_payload(prepare(traj, metrics, 50), title="t")))
    n, u, f = p["n_ground"], p["n_uavs"], p["n_frames"]
    uav = np.frombuffer(base64.b64decode(p["uav"]), dtype="<f4").reshape(f, u, 2)
    ground = np.frombuffer(base64.b64decode(p["ground"]), dtype="<f4").reshape(f, n, 2)
    k = p["steps"].index(int(traj["step"][-1]))
    np.testing.assert_array_equal(uav[k], traj["uav_xy"][-1])
    np.testing.assert_array_equal(ground[k], traj["ground_xy"][-1])
    assert p["metrics"]["components"] == [int(x) for x in metrics["components"]]
    assert len(p["metrics"]["speed_gene"]) == u


def test_page_is_self_contained(run_dir, tmp_path):
    path = write_page(run_dir, tmp_path / "v.html", max_frames=20)
    html = path.read_text()
    assert "/*__PAYLOAD__*/" not in html and "/*__VIEWER_JS__*/" not in html
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", html)  # nothing fetched
    assert html.count("</script>") == 2  # the data cannot close its script element


def test_render_escapes_script_end_in_data():
    html = render_html({"mode": "replay", "title": "</script><b>x"})
    assert "</script><b>" not in html


def test_view_command_writes_the_page(run_dir, capsys):
    assert main(["view", str(run_dir), "--no-open", "--max-frames", "30"]) == 0
    assert (run_dir / "view.html").stat().st_size > 10_000
    assert "view.html" in capsys.readouterr().out


@pytest.mark.parametrize("case", ["missing", "no_npz", "bad_npz"])
def test_view_bad_input_is_exit_2(tmp_path, capsys, case):
    target = tmp_path / "run"
    if case != "missing":
        target.mkdir()
    if case == "bad_npz":
        (target / "trajectories.npz").write_bytes(b"not a zip")
    assert main(["view", str(target), "--no-open"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("survnet: error: ") and "Traceback" not in err


def test_load_run_needs_metrics(run_dir, tmp_path):
    (tmp_path / "trajectories.npz").write_bytes((run_dir / "trajectories.npz").read_bytes())
    with pytest.raises(ViewError, match="metrics.csv"):
        load_run(tmp_path)


def test_the_page_is_written_over_survnet_s_own_page_only(run_dir, tmp_path, capsys):
    """survnet never deletes a file it did not write (bridge/view/files.py): ``--out`` pointing at
    someone's file, a folder or a missing folder is exit 2 and leaves it as it was."""
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes")
    (tmp_path / "folder").mkdir()
    for out, said in ((notes, "exists and survnet did not write it"), (tmp_path / "folder", "is a folder"),
                      (tmp_path / "nowhere" / "v.html", "no such folder")):
        assert main(["view", str(run_dir), "--no-open", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"survnet: error: {out}: {said}") and "Traceback" not in err
    assert notes.read_text() == "my notes" and not (tmp_path / "nowhere").exists()
    page = tmp_path / "v.html"
    for _ in range(2):  # its own page, again: replaced
        assert main(["view", str(run_dir), "--no-open", "--out", str(page), "--max-frames", "10"]) == 0
    assert "survnet view" in page.read_text()[:400]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "notes.txt", "v.html"]  # no temporary left

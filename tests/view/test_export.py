"""survnet view --export: the viewer's picture as a GIF (always) or MP4 (with ffmpeg)."""

import shutil

import numpy as np
import pytest

from bridge.cli import main

Image = pytest.importorskip("PIL.Image")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "run"
    assert main(["run", "scenarios/paper_boids.yaml", "--steps", "60", "--out", str(out), "--quiet", "--no-plots"]) == 0
    return out


def test_gif_has_the_frames_asked_for(run_dir, tmp_path, capsys):
    out = tmp_path / "run.gif"
    assert main(["view", str(run_dir), "--export", str(out), "--export-frames", "6", "--fps", "5"]) == 0
    im = Image.open(out)
    assert im.n_frames == 6
    im.seek(5)
    px = np.asarray(im.convert("RGB")).reshape(-1, 3)
    # the UAV colour (#d6006f) is in the picture: the markers are drawn
    assert (np.abs(px - [214, 0, 111]).max(axis=1) <= 20).sum() > 50


def test_mp4_uses_ffmpeg_or_falls_back_to_gif(run_dir, tmp_path, capsys):
    out = tmp_path / "run.mp4"
    assert main(["view", str(run_dir), "--export", str(out), "--export-frames", "4"]) == 0
    if shutil.which("ffmpeg"):
        assert out.stat().st_size > 1000
    else:
        assert (tmp_path / "run.gif").is_file() and not out.exists()
        assert "ffmpeg not found" in capsys.readouterr().err


def test_other_extension_is_exit_2(run_dir, tmp_path, capsys):
    assert main(["view", str(run_dir), "--export", str(tmp_path / "run.avi")]) == 2
    assert capsys.readouterr().err.startswith("survnet: error: ")


def test_an_operations_video_draws_the_base_and_the_uavs_going_home(tmp_path):
    """5-minute packs: at step 220 the four UAVs fly home (amber rings) to a base at the centre."""
    run = tmp_path / "op"
    assert main(["run", "scenarios/paper_boids.yaml", "--steps", "220", "--planner", "relay", "--out", str(run),
                 "--quiet", "--no-plots", "--set", "uav.endurance_min=5", "--set", "uav.spares=2"]) == 0
    with np.load(run / "trajectories.npz") as z:
        assert (z["uav_phase"][-1] == 2).any()  # someone is flying home in the last frame
    out = tmp_path / "op.gif"
    assert main(["view", str(run), "--export", str(out), "--export-frames", "3"]) == 0
    im = Image.open(out)
    # the base (BASE_COLOUR) in the first frame, the UAVs still far from it; the rings (HOME_COLOUR) in
    # the last; within 30 of each channel: the GIF's palette moves the base's to (23, 135, 114)
    for frame, rgb in ((0, [0, 128, 106]), (im.n_frames - 1, [255, 160, 0])):
        im.seek(frame)
        px = np.asarray(im.convert("RGB")).reshape(-1, 3).astype(int)
        assert (np.abs(px - rgb).max(axis=1) <= 30).sum() > 20, (frame, rgb)


def test_an_export_replaces_only_a_video_survnet_wrote(run_dir, tmp_path, capsys):
    """Someone's clip.gif (or .mp4) is refused before anything is drawn and kept; survnet's own
    video is replaced (its GIF comment / MP4 comment tag says whose it is)."""
    mine = tmp_path / "clip.gif"
    mine.write_bytes(b"GIF89a someone else's animation")
    assert main(["view", str(run_dir), "--export", str(mine), "--export-frames", "3"]) == 2
    assert "exists and survnet did not write it" in capsys.readouterr().err
    assert mine.read_bytes() == b"GIF89a someone else's animation"
    ours = tmp_path / "run.gif"
    for _ in range(2):
        assert main(["view", str(run_dir), "--export", str(ours), "--export-frames", "3"]) == 0
    assert Image.open(ours).info.get("comment") == b"survnet view"
    if shutil.which("ffmpeg"):
        video = tmp_path / "run.mp4"
        for _ in range(2):
            assert main(["view", str(run_dir), "--export", str(video), "--export-frames", "3"]) == 0
        other = tmp_path / "home.mp4"
        other.write_bytes(b"\x00\x00\x00\x18ftypmp42 a home video")
        assert main(["view", str(run_dir), "--export", str(other), "--export-frames", "3"]) == 2
        assert other.read_bytes().endswith(b"a home video")
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]


def test_an_export_stopped_midway_leaves_the_old_video_and_no_temporary(run_dir, tmp_path, monkeypatch, capsys):
    import bridge.view.export as export

    out = tmp_path / "run.gif"
    assert main(["view", str(run_dir), "--export", str(out), "--export-frames", "3"]) == 0
    before = out.read_bytes()

    def stopped(path, frames, fps):
        path.write_bytes(b"GIF89a half")  # a partial file, then Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(export, "_write_gif", stopped)
    assert main(["view", str(run_dir), "--export", str(out), "--export-frames", "3"]) == 130
    err = capsys.readouterr().err
    assert "survnet: interrupted: nothing written" in err and "Traceback" not in err
    assert out.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["run.gif"]

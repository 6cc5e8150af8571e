"""Every file survnet reads back from a run folder, truncated and with bytes flipped (issue 25 item 5).

`survnet view` (trajectories.npz, metrics.csv, summary.json), `run --resume` (checkpoint.pkl,
checkpoint.frames, summary.json) and a sweep's tables (run.json, summary.json of each run): each
corrupt copy gives ``survnet: error: FILE: ...`` with exit 2 (a sweep: ``corrupt: FILE: ...`` and
the run done again), or, where the change is harmless (whitespace in a JSON file), exactly what
the intact folder gives. Never a traceback. Seeded: the same cases every time.
"""

import csv
import json
import shutil
import zlib
from pathlib import Path

import numpy as np
import pytest

from bridge import cli

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")
CASES = 24  # per file: half truncations, half 1-3 flipped bytes


def corruptions(data: bytes, seed: int, n: int = CASES) -> list[tuple[str, bytes]]:
    """``n`` corrupt copies of ``data``: (what was done, bytes); truncations are strictly shorter."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        if i % 2 == 0:
            cut = int(rng.integers(0, len(data)))
            out.append((f"truncated to {cut} of {len(data)} bytes", data[:cut]))
        else:
            b = bytearray(data)
            spots = sorted(int(x) for x in rng.integers(0, len(b), size=int(rng.integers(1, 4))))
            for pos in spots:
                b[pos] ^= int(rng.integers(1, 256))
            out.append((f"bytes flipped at {spots}", bytes(b)))
    return out


def _call(capsys, argv: list[str]) -> tuple[int, str]:
    rc = cli.main(argv)  # an exception escaping here is the traceback a user would see
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, err


def _refused(rc: int, err: str, path: Path) -> bool:
    if rc != 2:
        return False
    assert err.startswith(f"survnet: error: {path}: "), err
    return True


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """A complete 30-step run, and the page `survnet view` writes for it."""
    base = tmp_path_factory.mktemp("fuzz")
    assert cli.main(["run", BOIDS, "--steps", "30", "--quiet", "--no-plots", "--out", str(base / "run")]) == 0
    assert cli.main(["view", str(base / "run"), "--no-open", "--out", str(base / "ref.html")]) == 0
    return base / "run", (base / "ref.html").read_bytes()


@pytest.mark.parametrize("name", ["trajectories.npz", "metrics.csv", "summary.json"])
def test_view_of_a_corrupt_file_is_an_error_naming_it(tmp_path, capsys, run_folder, name):
    src, ref_html = run_folder
    refused = 0
    for i, (what, data) in enumerate(corruptions((src / name).read_bytes(), seed=zlib.crc32(name.encode()))):
        run = tmp_path / f"case{i}"
        shutil.copytree(src, run)
        (run / name).write_bytes(data)
        rc, err = _call(capsys, ["view", str(run), "--no-open", "--out", str(tmp_path / "page.html")])
        if _refused(rc, err, run / name):
            refused += 1
        else:  # harmless: the same page as from the intact folder
            assert rc == 0 and (tmp_path / "page.html").read_bytes() == ref_html, (what, rc, err)
    assert refused >= CASES // 2 + (CASES // 2 if name != "summary.json" else 0) - 2, refused


@pytest.mark.parametrize("name", ["trajectories.npz", "metrics.csv"])
def test_view_without_a_summary_refuses_what_it_cannot_parse(tmp_path, capsys, run_folder, name):
    """A run killed before it ended has no summary.json (no digests): the formats alone are checked."""
    src, _ = run_folder
    for i, (what, data) in enumerate(corruptions((src / name).read_bytes(), seed=7 + len(name))):
        run = tmp_path / f"case{i}"
        shutil.copytree(src, run)
        (run / "summary.json").unlink()
        (run / name).write_bytes(data)
        rc, err = _call(capsys, ["view", str(run), "--no-open", "--out", str(tmp_path / "page.html")])
        assert _refused(rc, err, run / name) or rc == 0, (what, rc, err)
        if what.startswith("truncated") and name == "trajectories.npz":
            assert rc == 2, what  # the case: a truncated npz (was zipfile.BadZipFile)


class _Interrupting:
    """The first Ctrl-C, at step 50 (checkpoints every 20 steps: the last at step 40)."""

    def __init__(self, total, quiet, desc):
        self.n = 0

    def __call__(self, n):
        self.n += n
        if self.n == 50:
            raise KeyboardInterrupt

    def close(self):
        pass


def _resume_argv(out: Path, *extra: str) -> list[str]:
    return ["run", BOIDS, "--steps", "60", "--quiet", "--no-plots", "--set", "output.checkpoint_steps=20",
            "--out", str(out), *extra]


@pytest.fixture(scope="module")
def partial_folder(tmp_path_factory):
    """A run interrupted at step 50 with its checkpoint of step 40, and the uninterrupted run's metrics.csv."""
    base = tmp_path_factory.mktemp("fuzz_resume")
    assert cli.main(_resume_argv(base / "ref")) == 0
    with pytest.MonkeyPatch.context() as m:
        m.setattr(cli, "_Progress", _Interrupting)
        assert cli.main(_resume_argv(base / "partial")) == 130
    assert (base / "partial" / "checkpoint.pkl").is_file()
    return base / "partial", (base / "ref" / "metrics.csv").read_bytes()


@pytest.mark.parametrize("name", ["checkpoint.pkl", "checkpoint.frames", "summary.json"])
def test_resume_from_a_corrupt_file_is_an_error_naming_it(tmp_path, capsys, partial_folder, name):
    src, ref_metrics = partial_folder
    refused = 0
    for i, (what, data) in enumerate(corruptions((src / name).read_bytes(), seed=11 + len(name), n=16)):
        run = tmp_path / f"case{i}"
        shutil.copytree(src, run)
        (run / name).write_bytes(data)
        rc, err = _call(capsys, _resume_argv(run, "--resume"))
        if _refused(rc, err, run / name):
            refused += 1
            assert not (run / "summary.json").exists() or (run / "summary.json").read_bytes() == (
                src / "summary.json").read_bytes() or name == "summary.json"  # nothing written
        else:  # harmless: it resumed to the very run
            assert rc == 0 and (run / "metrics.csv").read_bytes() == ref_metrics, (what, rc, err)
    assert refused >= (8 if name == "summary.json" else 14), refused


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory):
    base = tmp_path_factory.mktemp("fuzz_sweep")
    assert cli.main(_sweep_argv(base / "sw")) == 0
    return base / "sw"


def _sweep_argv(out: Path) -> list[str]:
    return ["sweep", BOIDS, "--planners", "static", "--seeds", "1-2", "--steps", "10", "--out", str(out),
            "--jobs", "1", "--quiet"]


@pytest.mark.parametrize("name", ["run.json", "summary.json"])
def test_a_sweep_redoes_a_run_whose_file_is_corrupt_and_says_so(tmp_path, capsys, sweep_folder, name):
    ref_csv = (sweep_folder / "sweep.csv").read_bytes()
    run_dir = next(csv.DictReader(open(sweep_folder / "sweep.csv")))["run_dir"]
    src = sweep_folder / run_dir / name
    said = 0
    for i, (what, data) in enumerate(corruptions(src.read_bytes(), seed=23 + len(name), n=8)):
        out = tmp_path / f"case{i}"
        shutil.copytree(sweep_folder, out)
        (out / run_dir / name).write_bytes(data)
        rc, err = _call(capsys, _sweep_argv(out))
        assert rc == 0 and (out / "sweep.csv").read_bytes() == ref_csv, (what, rc, err)
        if f"corrupt: {out / run_dir / name}: " in err:
            said += 1
            assert (out / run_dir / name).read_bytes() != data  # the run was done again
        else:  # harmless: the same JSON (whitespace)
            assert json.loads(data) == json.loads(src.read_bytes()), (what, err)
    assert said >= 5, said


@pytest.mark.parametrize("name", ["trajectories.npz", "metrics.csv"])
def test_resume_does_not_call_a_run_with_a_corrupt_file_complete(tmp_path, capsys, run_folder, name):
    src, _ = run_folder
    run = tmp_path / "run"
    shutil.copytree(src, run)
    data = (run / name).read_bytes()
    (run / name).write_bytes(data[: len(data) // 2])
    rc, err = _call(capsys, ["run", BOIDS, "--steps", "30", "--quiet", "--no-plots", "--out", str(run), "--resume"])
    assert rc == 2 and err.startswith(f"survnet: error: {run / name}: corrupt"), err
    assert "the run is not complete any more (--force runs it again)" in err

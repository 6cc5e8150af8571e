"""`survnet sweep --scheduler`: the same runs on a real Dask cluster (loopback) as on local processes."""

import csv
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

distributed = pytest.importorskip("dask.distributed")

from bridge import cli  # noqa: E402
from bridge.sweep import dask_cluster as cluster  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")
# Six runs of about a second each: long enough to kill a worker in the middle of one.
SWEEP = [BOIDS, "--planners", "paper-ga,static", "--seeds", "1-3", "--steps", "800", "--quiet"]


def _local_cluster():
    return distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                    dashboard_address=":0")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The sweep on the local pool: what every Dask variant must reproduce byte for byte."""
    out = tmp_path_factory.mktemp("local") / "sw"
    assert cli.main(["sweep", *SWEEP, "--out", str(out), "--jobs", "2"]) == 0
    return out


@pytest.fixture(scope="module")
def local_cluster():
    with _local_cluster() as c:
        yield c


def _same_runs(out: Path, reference: Path) -> None:
    assert (out / "sweep.csv").read_bytes() == (reference / "sweep.csv").read_bytes()
    rows = list(csv.DictReader(open(reference / "sweep.csv")))
    assert len(rows) == 6
    for r in rows:
        assert (out / r["run_dir"] / "metrics.csv").read_bytes() == (reference / r["run_dir"] / "metrics.csv").read_bytes()
    assert not list(out.glob(".tmp-*"))


def test_dask_sweep_is_byte_identical_to_the_local_pool(tmp_path, reference, local_cluster):
    out = tmp_path / "sw"
    assert cli.main(["sweep", *SWEEP, "--out", str(out), "--scheduler", local_cluster.scheduler_address]) == 0
    _same_runs(out, reference)


def test_collect_sends_the_files_back_to_the_client(tmp_path, reference, local_cluster):
    out = tmp_path / "sw"
    assert cli.main(["sweep", *SWEEP, "--out", str(out), "--scheduler", local_cluster.scheduler_address,
                     "--collect"]) == 0
    _same_runs(out, reference)


@pytest.mark.slow
def test_a_worker_killed_mid_run_is_retried_elsewhere(tmp_path, reference):
    out = tmp_path / "sw"
    killed = []
    with _local_cluster() as c, distributed.Client(c) as watcher:
        def kill_one_mid_run():
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and not killed:
                busy = [w for w, keys in watcher.processing().items() if keys]
                if busy and list(out.glob(".tmp-*")):  # a run has started writing: kill its worker
                    time.sleep(0.3)
                    pid = watcher.run(os.getpid, workers=[busy[0]])[busy[0]]
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                time.sleep(0.05)

        killer = threading.Thread(target=kill_one_mid_run)
        killer.start()
        rc = cli.main(["sweep", *SWEEP, "--out", str(out), "--scheduler", c.scheduler_address])
        killer.join()
    assert killed and rc == 0
    _same_runs(out, reference)


def test_workers_on_another_survnet_version_are_refused(tmp_path, capsys, monkeypatch, local_cluster):
    monkeypatch.setattr(cluster, "package_version", lambda: "9.9.9")  # this client only
    out = tmp_path / "sw"
    rc = cli.main(["sweep", *SWEEP, "--out", str(out), "--scheduler", local_cluster.scheduler_address])
    err = capsys.readouterr().err
    assert rc == 2 and re.search(r"worker tcp://\S+ runs survnet \S+, this client 9.9.9", err), err
    assert not out.exists()


def test_an_unreachable_scheduler_is_refused_and_nothing_is_written(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1.0)
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "sw"
    rc = cli.main(["sweep", *SWEEP, "--out", str(out), "--scheduler", f"tcp://127.0.0.1:{port}"])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith(f"survnet: error: --scheduler tcp://127.0.0.1:{port}: cannot reach")
    assert "Traceback" not in err and not out.exists()


def test_without_dask_the_error_says_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask", None)  # import dask raises ImportError
    out = tmp_path / "sw"
    rc = cli.main(["sweep", *SWEEP, "--out", str(out), "--scheduler", "tcp://127.0.0.1:8786"])
    assert rc == 2 and "pip install survnet[dask]" in capsys.readouterr().err
    assert not out.exists()


def test_collect_without_a_scheduler_is_refused(tmp_path, capsys):
    rc = cli.main(["sweep", *SWEEP, "--out", str(tmp_path / "sw"), "--collect"])
    assert rc == 2 and "--collect needs --scheduler" in capsys.readouterr().err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _readme_commands() -> list[str]:
    """The three commands of the README's two-terminal Dask example, in order."""
    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- dask-example -->\s*```\n(.*?)```", text, re.S).group(1)
    return [line.split("#")[0].strip() for line in block.splitlines() if line.strip() and not line.startswith("#")]


@pytest.mark.slow
def test_the_readme_two_terminal_example_works_on_loopback(tmp_path):
    scheduler_cmd, worker_cmd, sweep_cmd = _readme_commands()
    # Only the ports change (8786/8787 may be taken on a shared machine); the commands are the README's.
    ports = {"8786": str(_free_port()), "8787": str(_free_port())}
    def sub(cmd):
        return [re.sub(r"878[67]", lambda m: ports[m.group(0)], a) for a in shlex.split(cmd)]

    bin_dir = Path(sys.executable).parent
    env = os.environ | {"PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}"}
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")  # the README's paths are relative to a checkout
    procs = [subprocess.Popen(sub(scheduler_cmd), cwd=tmp_path, env=env, stderr=subprocess.DEVNULL)]
    try:
        time.sleep(3)
        procs.append(subprocess.Popen(sub(worker_cmd), cwd=tmp_path, env=env, stderr=subprocess.DEVNULL))
        run = subprocess.run(sub(sweep_cmd), cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=30)
    assert run.returncode == 0, run.stderr
    words = shlex.split(sweep_cmd)
    out = tmp_path / words[words.index("--out") + 1]
    assert "runs complete, 0 failed" in run.stdout
    assert len(list(csv.DictReader(open(out / "sweep.csv")))) > 0


def test_rerunning_a_complete_dask_sweep_prints_its_tables_again(tmp_path, capsys, reference, local_cluster):
    """Issue 25 item 4 on the Dask path: nothing to submit, the tables again, exit 0."""
    out = tmp_path / "sw"
    args = ["sweep", *SWEEP, "--out", str(out), "--scheduler", local_cluster.scheduler_address]
    assert cli.main(args) == 0
    capsys.readouterr()
    for again in ([], ["--resume"]):
        assert cli.main(args + again) == 0
        res = capsys.readouterr()
        assert "6 of 6 runs complete (6 already complete), 0 failed" in res.out, res.err
        assert "Traceback" not in res.err and "error" not in res.err
    _same_runs(out, reference)

"""Measured scaling of ``survnet sweep``: one 40-run sweep on the local pool and on Dask.

    .venv/bin/python benchmarks/bench_sweep.py [--steps 1000] [--seeds 20]

Configurations: the local pool with 1 and 2 processes; `dask scheduler` + `dask worker --nthreads 1`
subprocesses on loopback with 1, 2 and 4 workers; a LocalCluster with 2 worker processes (in a
process of its own, as every cluster here: none runs an event loop in this one). Each
runs the same sweep (planners static and paper-ga x ``--seeds`` seeds, so 40 runs by default) into
a fresh folder, after warming every worker (imports and numba's cached kernels loaded), and prints
wall time of the runs (the tables and figures written afterwards excluded), runs per minute,
speed-up over the 1-process pool and the per-task overhead:

    overhead per task (ms) = (wall s x workers - sum of the runs' own wall s) / runs x 1000

i.e. the worker time not spent inside a run (scheduling, pickling, idle tails). A second pass with
``--tiny-steps`` steps per run isolates that cost. Figures only, no asserts: on a shared machine
they vary by tens of percent between invocations; run it twice and compare.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bridge.sweep import plan as sweep  # noqa: E402
from bridge.sweep.job import run_one  # noqa: E402
from bridge.sweep.pool import LocalPool, run_sweep  # noqa: E402

BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")


def _warm() -> int:
    """Import the engines and load numba's cached kernels in this process (2-step run)."""
    scenario = sweep.plan_jobs([BOIDS], ["paper-ga"], [], [1], 2)[0].scenario
    with tempfile.TemporaryDirectory() as tmp:
        run_one(scenario, Path(tmp))
    return os.getpid()


class _Timed:
    """An executor whose ``run`` is timed: the tables and figures written after it are not scaling."""

    def __init__(self, inner) -> None:
        self.inner, self.wall_s = inner, 0.0
        self.describe, self.prepare = inner.describe, inner.prepare

    def run(self, jobs, out_root, progress) -> None:
        started = time.perf_counter()
        self.inner.run(jobs, out_root, progress)
        self.wall_s = time.perf_counter() - started


def _time(executor, workers: int, steps: int, seeds: int) -> dict:
    jobs = sweep.plan_jobs([BOIDS], ["static", "paper-ga"], [], list(range(1, seeds + 1)), steps)
    timed = _Timed(executor)
    with tempfile.TemporaryDirectory() as tmp:
        result = run_sweep(jobs, Path(tmp) / "sw", timed, quiet=True)
        csv_bytes = (Path(tmp) / "sw" / "sweep.csv").read_bytes()
    wall = timed.wall_s
    assert len(result.rows) == len(jobs), result.failed
    inside = sum(o["wall_time_s"] for o in result.outcomes)
    return {"runs": len(jobs), "wall_s": wall, "runs_per_min": 60 * len(jobs) / wall,
            "overhead_ms": 1000 * (wall * workers - inside) / len(jobs), "mean_run_s": inside / len(jobs),
            "sweep_csv": csv_bytes}


_CLUSTER = """
import sys
from dask.distributed import LocalCluster
with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=":0") as lc:
    print(lc.scheduler_address, flush=True)
    sys.stdin.read()  # until the benchmark closes it
"""


def _local_cluster():
    """A Dask LocalCluster with 2 worker processes, in a process of its own: its scheduler's and
    nannies' event loops then take no GIL from the --jobs 1 runs timed in this one (beside it in
    this process, 19.5 s against 12.1 s alone). Returns ``(process, scheduler address)``."""
    here = Path(__file__).resolve().parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(here), str(here.parent), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-c", _CLUSTER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, cwd=here.parent, env=env)
    address = proc.stdout.readline().strip()
    if not address.startswith("tcp://"):
        proc.kill()
        raise RuntimeError(f"the LocalCluster did not start (printed {address!r})")
    return proc, address


def _stop_cluster(proc) -> None:
    """Stop a :func:`_local_cluster` process: its stdin closed, its LocalCluster shuts its workers
    down; killed if it has not exited within 30 s."""
    proc.stdin.close()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _dask_workers(n: int, tmp: Path):
    """`dask scheduler` and `dask worker --nworkers n` subprocesses on loopback; returns (procs, address)."""
    bin_dir = Path(sys.executable).parent
    sched_file = tmp / f"scheduler-{n}.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [subprocess.Popen([str(bin_dir / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--dashboard-address", ":0", "--scheduler-file", str(sched_file)], **quiet)]
    while not sched_file.exists():
        time.sleep(0.1)
    time.sleep(0.5)
    procs.append(subprocess.Popen([str(bin_dir / "dask"), "worker", "--scheduler-file", str(sched_file),
                                   "--nthreads", "1", "--nworkers", str(n), "--no-dashboard"], cwd=tmp, **quiet))
    return procs, json.loads(sched_file.read_text())["address"]


def _dask(address: str, n: int, tmp: Path):
    """A DaskCluster executor whose ``n`` workers have each run one task (the first task on a fresh
    worker costs about a second outside the run: reported, then excluded from the figures)."""
    from bridge.sweep import dask_cluster as cluster
    from bridge.sweep.job import execute_job

    executor = cluster.DaskCluster(address)
    client = executor.client
    client.wait_for_workers(n, timeout=120)
    client.run(_warm)
    job = sweep.plan_jobs([BOIDS], ["static"], [], [1], 2)[0]
    firsts = []
    for w in client.scheduler_info(n_workers=-1)["workers"]:
        started = time.perf_counter()
        client.submit(execute_job, job, str(tmp), key=f"warm-{w}", workers=[w], allow_other_workers=False).result()
        firsts.append(time.perf_counter() - started)
    print(f"  {address}: first task on each of {n} fresh worker(s): {', '.join(f'{t:.2f}' for t in firsts)} s", flush=True)
    return executor


def _row(name: str, workers: int, sweep_r: dict, tiny_r: dict, base_s: float) -> str:
    return (f"| {name} | {workers} | {sweep_r['wall_s']:.1f} | {sweep_r['runs_per_min']:.1f} | {base_s / sweep_r['wall_s']:.2f} "
            f"| {sweep_r['overhead_ms']:.0f} | {tiny_r['overhead_ms']:.0f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="steps per run (default 1000)")
    parser.add_argument("--seeds", type=int, default=20, help="seeds per planner (2 planners; default 20 -> 40 runs)")
    parser.add_argument("--tiny-steps", type=int, default=1, help="steps per run of the overhead pass (default 1)")
    parser.add_argument("--repeat", type=int, default=2,
                        help="rounds over all configurations, interleaved; the fastest of each is kept (default 2)")
    args = parser.parse_args()
    import dask

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}, "
          f"Python {platform.python_version()}, dask {dask.__version__}; sweep: 2 planners x {args.seeds} seeds, "
          f"{args.steps} steps (tiny pass: {args.tiny_steps}), best of {args.repeat}", flush=True)
    _warm()  # the local pool forks from this process: its workers start warm too
    configs = [("local pool, 1 process", LocalPool(1), 1), ("local pool, 2 processes", LocalPool(2), 2)]
    procs = []
    # every cluster in processes of its own: a LocalCluster in this one (as before 2026-12-24) ran
    # its scheduler's and nannies' event loops beside the in-process 1-process pool's runs
    with tempfile.TemporaryDirectory() as tmp:
        try:
            for n in (1, 2, 4):
                started, address = _dask_workers(n, Path(tmp))
                procs += started
                configs.append((f"dask worker x{n}", _dask(address, n, Path(tmp)), n))
            lc, address = _local_cluster()
            procs.append(lc)
            configs.append(("LocalCluster, 2 processes", _dask(address, 2, Path(tmp)), 2))
            best: dict[tuple[str, str], dict] = {}
            for round_ in range(args.repeat):
                for name, executor, workers in configs:
                    for steps, tag in ((args.steps, "sweep"), (args.tiny_steps, "tiny")):
                        r = _time(executor, workers, steps, args.seeds)
                        if (name, tag) not in best or r["wall_s"] < best[(name, tag)]["wall_s"]:
                            best[(name, tag)] = r
                        print(f"  round {round_ + 1} {name:<26} {tag:<5} {r['wall_s']:7.1f} s  "
                              f"{r['runs_per_min']:7.1f} runs/min  overhead {r['overhead_ms']:7.1f} ms/task  "
                              f"(mean run {r['mean_run_s']:.2f} s)", flush=True)
        finally:
            for _, executor, _ in configs:
                getattr(executor, "close", lambda: None)()
            for p in reversed(procs):
                if p.stdin is not None:  # the LocalCluster's process
                    _stop_cluster(p)
                else:
                    p.terminate()
                    p.wait(timeout=30)
    base = best[("local pool, 1 process", "sweep")]["wall_s"]
    print(f"\nload average at the end {os.getloadavg()[0]:.1f}\n")
    print(f"| configuration | workers | wall s | runs/min | speed-up | overhead ms/task ({args.steps} steps) "
          f"| overhead ms/task ({args.tiny_steps} step) |\n|---|---|---|---|---|---|---|")
    for name, _, workers in configs:
        print(_row(name, workers, best[(name, "sweep")], best[(name, "tiny")], base))
    same = len({r["sweep_csv"] for (_, tag), r in best.items() if tag == "sweep"}) == 1
    print(f"\nsweep.csv byte-identical across all configurations: {'yes' if same else 'NO'}")


if __name__ == "__main__":
    main()

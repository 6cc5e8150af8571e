"""Issue 23's speed targets as the ratios it names, each measured in this one run. Prints, never asserts.

    .venv/bin/python benchmarks/bench_ratios.py [--steps 22000] [--rounds 3] [--window 50,250]
        [--scaling-steps 100] [--only 1,2,3,4,5]

1. swarm-ga / paper-ga: a ``--steps`` run of the paper's boids scenario in process (kinematic), with
   and without ``sitl.radio.ground_relay``, over the paper-ga run of the same scenario (target <= 2):
   ``--rounds`` rounds of the three runs, the median of the rounds' own ratios.
2. per UAV-step, 64 UAVs / 4 UAVs, in process and sitl (target <= 1.25); 256 UAVs in the table (in
   process; the sitl engine flies at most 250: MAVLink's 8-bit system ids, bridge.config.SITL_MAX_UAVS).
3. per agent-step, 10,000 ground agents / 1,000 (target <= 1.5).
4. the first `survnet run` after set-up: first step within 3 s, at most 2 s slower than the second.
5. ``survnet sweep`` of 8 runs: 2 jobs / 1 job on the local pool and on a Dask LocalCluster with 2
   workers (in a process of its own; this process's Dask client connected only for its sweeps)
   (target <= 0.6): three rounds of the three, alternating; the median of the rounds' own ratios.

Absolute seconds measure the machine (its speed moved 1.7x in a week here), so every target is a
ratio of two figures taken minutes apart; each line also gives the seconds, the CPU seconds and the
load average, and the machine reference (bench_engines.machine_reference) is printed first. On a
shared machine read a ratio from one invocation and run it twice.
"""

from __future__ import annotations

import argparse
import gc
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_engines import CPU, count, machine_reference, timed  # noqa: E402

from bridge.run.loop import RunHooks  # noqa: E402

#: item 1's three runs of the paper's boids scenario in process (also bench_kernel_share's)
ITEM1_RUNS = {"paper-ga": {"planner.kind": "paper-ga"},
              "swarm-ga": {"planner.kind": "swarm-ga", "sitl.radio.ground_relay": False},
              "ground relay": {"planner.kind": "swarm-ga", "sitl.radio.ground_relay": True}}


def _load() -> str:
    return "load " + " ".join(f"{x:.1f}" for x in os.getloadavg())


def _ratio(name: str, num: float, den: float, target: float, detail: str) -> None:
    verdict = "met" if num / den <= target else "NOT met"
    print(f"RATIO {name} = {num / den:.2f} (target <= {target}: {verdict})  [{detail}; {_load()}]", flush=True)


def _best(overrides: dict, label: str, repeat: int) -> tuple[float, float]:
    """(wall s, CPU s) of the fastest of ``repeat`` runs."""
    best = (float("inf"), float("inf"))
    for _ in range(repeat):
        wall = timed(overrides, label)
        best = min(best, (wall, CPU[label]))
    return best


def item1(steps: int, rounds: int) -> None:
    """Rounds of the three runs, the order reversed every other round; each round's own ratios,
    the median in the RATIO line (one 22000-step swarm-ga run read 15.9, 17.7 and 22.7 s within
    20 minutes here: a single run reads the machine's minute)."""
    base = {"steps": steps, "seed": 1}
    runs = ITEM1_RUNS
    print(f"\n1. {steps}-step paper boids run in process (kinematic, 4 UAVs, 100 agents), {rounds} rounds of "
          "the three (the order reversed every other round); the ratio is the median of the rounds' own:")
    wall: dict[str, list[float]] = {name: [] for name in runs}
    cpu: dict[str, list[float]] = {name: [] for name in runs}
    for r in range(rounds):
        for name in (list(runs) if r % 2 == 0 else list(runs)[::-1]):
            wall[name].append(timed({**base, **runs[name]}, name))
            cpu[name].append(CPU[name])
            print(f"   round {r + 1} {name:<13} {wall[name][-1]:.1f} s wall ({cpu[name][-1]:.1f} CPU s)  [{_load()}]",
                  flush=True)
    for name, tag in (("swarm-ga", "swarm-ga/paper-ga"), ("ground relay", "swarm-ga/paper-ga ground relay")):
        per_round = [w / p for w, p in zip(wall[name], wall["paper-ga"])]
        by_cpu = statistics.median(c / p for c, p in zip(cpu[name], cpu["paper-ga"]))
        _ratio(tag, statistics.median(per_round), 1.0, 2.0,
               f"rounds {', '.join(f'{x:.2f}' for x in per_round)}; CPU median {by_cpu:.2f}; fastest of each "
               f"{min(wall[name]):.1f} / {min(wall['paper-ga']):.1f} s")


def _per_unit(overrides: dict, units: int, steps: int, repeat: int = 2) -> tuple[float, float]:
    """(wall, CPU) ms per unit-step (unit: a UAV or a ground agent): the difference between a ``2 steps``
    and a ``steps`` run over ``steps x units``, so the start (mocks' boot, first outputs) is not in it.
    Each run is the fastest of ``repeat`` (wall and CPU each): on this shared machine a single
    difference of two wall times moved by 3x between two invocations (item 3: 0.65 and 2.14 at load 5)."""
    short = _best({**overrides, "steps": steps}, "short", repeat)
    long = _best({**overrides, "steps": 2 * steps}, "long", repeat)
    scale = 1000.0 / (steps * units)
    return (long[0] - short[0]) * scale, (long[1] - short[1]) * scale


def _window_run(overrides: dict, uavs: int, window: tuple[int, int]) -> tuple[float, float]:
    """(wall, CPU) ms per UAV-step over mission steps ``window`` of one run, timed from the run's own
    step hook, so neither the start (the mocks' boot: 10-15 s at 64 UAVs) nor the landing is in it,
    and every fleet size is timed over the same stretch of the mission.

    Why not the difference of a 2N- and an N-step run (item 3's way): at 64 UAVs in sitl N is 100
    steps, and the start's own spread moved that difference between 1.6 and 3.5 ms per UAV-step on
    one quiet machine within minutes (2026-12-24)."""
    first, last = window
    marks: dict[int, tuple[float, float]] = {}

    def on_step(step: int, *_args) -> None:
        if step in (first, last):
            marks[step] = (time.perf_counter(), time.process_time())

    timed({**overrides, "steps": last}, "window", RunHooks(on_step=on_step))
    per = (last - first) * uavs / 1000.0
    return tuple((marks[last][j] - marks[first][j]) / per for j in (0, 1))


def item2(window: tuple[int, int], engines: tuple[str, ...] = ("in process", "sitl"), rounds: int = 3) -> None:
    """Every size in every round, the rounds one after the other, the fastest of each cell kept: this
    machine's speed moves by 1.5x within minutes (the reference loop 17-34 ms on one quiet afternoon),
    and sizes timed one after the other would each get their own stretch of it."""
    print(f"\n2. per UAV-step wall ms (paper-ga, 100 agents) over mission steps {window[0]}-{window[1]} of one run "
          f"(its start and landing left out), the fastest of {rounds} rounds (each round every size once; a window "
          "under 0.5 s again until it is), in process (kinematic) and sitl:")
    sizes, kinds = (4, 16, 64, 256), (("in process", {}), ("sitl", {"uav.mobility": "multicopter", "engine": "sitl"}))
    figures: dict[tuple[int, str], tuple[float, float]] = {}
    refused: dict[tuple[int, str], str] = {}
    for _ in range(rounds):
        for uavs in sizes:
            for engine, extra in kinds:
                if engine not in engines or (uavs, engine) in refused:
                    continue
                o = {"uav.n_uavs": uavs, "planner.kind": "paper-ga", **extra}
                try:
                    got, spent = [], 0.0
                    while spent < 0.5 and len(got) < 10:  # 4 UAVs in process: 0.07 s a window
                        got.append(w_c := _window_run(o, uavs, window))
                        spent += w_c[0] * (window[1] - window[0]) * uavs / 1000.0
                except (ValueError, OSError) as e:  # e.g. more UAVs than the sitl engine flies
                    refused[(uavs, engine)] = f"refused: {str(e).split(': ', 1)[-1][:90]}"
                    continue
                figures[(uavs, engine)] = min([figures.get((uavs, engine), (float("inf"),) * 2), *got])
    print("| UAVs | in process ms (CPU ms) | sitl ms (CPU ms) |\n|---|---|---|")
    for uavs in sizes:
        cells = [refused.get((uavs, e)) or (f"{figures[(uavs, e)][0]:.3f} ({figures[(uavs, e)][1]:.3f})"
                                            if (uavs, e) in figures else "not run") for e, _ in kinds]
        print(f"| {uavs} | {cells[0]} | {cells[1]} |", flush=True)
    for engine in engines:
        (w64, c64), (w4, c4) = figures[(64, engine)], figures[(4, engine)]
        _ratio(f"per UAV-step 64/4 {engine}", w64, w4, 1.25,
               f"{w64:.3f} / {w4:.3f} ms wall; CPU {c64:.3f} / {c4:.3f} ms = {c64 / c4:.2f}")
    if (256, "in process") in figures:
        (w256, c256), (w4, c4) = figures[(256, "in process")], figures[(4, "in process")]
        print(f"   256/4 in process (no target): {w256 / w4:.2f} wall, {c256 / c4:.2f} CPU")


def item3(steps: int) -> None:
    print(f"\n3. per agent-step wall us (paper-ga, 4 UAVs, in process; runs of 2N and N steps, N = {steps} x "
          "10,000 / agents, each the fastest of 2):")
    per = {n: _per_unit({"ground.n_agents": n, "planner.kind": "paper-ga"}, n, steps * 10000 // n)
           for n in (1000, 10000)}
    (w10, c10), (w1, c1) = (tuple(x * 1000.0 for x in per[n]) for n in (10000, 1000))
    _ratio("per agent-step 10000/1000", w10, w1, 1.5,
           f"{w10:.2f} / {w1:.2f} us wall; CPU {c10:.2f} / {c1:.2f} us = {c10 / c1:.2f}")


def item4(steps: int) -> None:
    from bench_first_run import measure

    print(f"\n4. first `survnet run` (sitl, {steps} steps) after set-up's warm-up, on a cache-less copy:")
    r = measure(steps)
    (f1, w1, c1), (f2, w2, c2) = r["first"], r["second"]
    print(f"   warm-up {r['warmup_s']:.0f} s; first run: first step at {f1:.2f} s, {w1:.2f} s, {c1} kernels "
          f"compiled; second: {f2:.2f} s, {w2:.2f} s, {c2} compiled  [{_load()}]")
    verdict = "met" if f1 <= 3.0 and w1 - w2 <= 2.0 else "NOT met"
    print(f"RATIO first-run: first step {f1:.2f} s (target <= 3 s), first - second {w1 - w2:+.2f} s "
          f"(target <= 2 s): {verdict}  [{_load()}]", flush=True)


_LOOP = "import time\nt = time.perf_counter()\ns = 0\nfor i in range(5_000_000):\n    s += i\nprint(time.perf_counter() - t)"


def _two_core_floor(rounds: int = 3) -> str:
    """What two cores give right now, beside item 5: a fixed pure-Python loop in two processes at
    once over the same loop in two processes one after the other (0.5: two whole cores), the median
    of ``rounds`` alternating pairs; each loop's own seconds beside it."""
    def go(n: int) -> tuple[float, list[float]]:
        t = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", _LOOP], stdout=subprocess.PIPE, text=True) for _ in range(n)]
        own = [float(p.communicate()[0]) for p in procs]
        return time.perf_counter() - t, own
    ratios, loops = [], []
    for _ in range(rounds):
        serial = go(1)[0] + go(1)[0]
        both, own = go(2)
        ratios.append(both / serial)
        loops += own
    return (f"two loops at once / one after the other: {statistics.median(ratios):.2f} (rounds "
            f"{', '.join(f'{r:.2f}' for r in ratios)}; each loop {min(loops):.2f}-{max(loops):.2f} s when two ran)")


def item5(steps: int, rounds: int = 3) -> None:
    from bench_sweep import _dask, _local_cluster, _stop_cluster, _time, _warm

    from bridge.sweep.dask_cluster import DaskCluster
    from bridge.sweep.pool import LocalPool

    print(f"\n5. sweep of 8 runs (static and paper-ga x 4 seeds, {steps} steps), wall s of the runs; "
          f"{rounds} rounds of the three executors, alternating; the ratio is the median of the rounds' own:")
    print(f"   this machine's floor, before: {_two_core_floor()}  [{_load()}]", flush=True)
    _warm()
    walls: dict[str, list[float]] = {"jobs 1": [], "jobs 2": [], "LocalCluster 2": []}

    def one(name: str, executor, workers: int) -> None:
        gc.collect()
        r = _time(executor, workers, steps, 4)
        walls[name].append(r["wall_s"])
        # a run's own time, inside the worker: two at once on two cores each take longer than one
        # alone (the machine's floor for the ratio), apart from what the executor adds
        print(f"   {name:<15} {r['wall_s']:.1f} s, mean run {r['mean_run_s']:.3f} s  [{_load()}]", flush=True)

    # Each round's ratio is of runs seconds apart: the machine's speed moves (one 8-run sweep's
    # mean run read 0.36-0.62 s within minutes; --jobs 1 read 4.9, 4.0 and 2.9 s in three rounds),
    # so a ratio of two figures taken minutes apart (the fastest of each) reads those minutes.
    # The Dask client, too, runs an event loop in this process: it is connected only for the
    # LocalCluster's own sweeps (its workers warmed once, on the first connection).
    proc, address = _local_cluster()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for r in range(rounds):
                one("jobs 1", LocalPool(1), 1)
                one("jobs 2", LocalPool(2), 2)
                lc_exec = _dask(address, 2, Path(tmp)) if r == 0 else DaskCluster(address)
                try:
                    one("LocalCluster 2", lc_exec, 2)
                finally:
                    lc_exec.close()
    finally:
        _stop_cluster(proc)
    print(f"   this machine's floor, after: {_two_core_floor()}  [{_load()}]", flush=True)
    one_job = walls["jobs 1"]
    for name in ("jobs 2", "LocalCluster 2"):
        per_round = [w / j for w, j in zip(walls[name], one_job)]
        mid = statistics.median(per_round)
        _ratio(f"sweep {name}/jobs 1", mid, 1.0, 0.6,
               f"rounds {', '.join(f'{r:.2f}' for r in per_round)}; fastest of each "
               f"{min(walls[name]):.1f} / {min(one_job):.1f} s = {min(walls[name]) / min(one_job):.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=count, default=22000, help="item 1's run length (default 22000)")
    ap.add_argument("--rounds", type=count, default=3, help="item 1: rounds of its three runs (default 3)")
    ap.add_argument("--window", default="50,250", help="item 2: the mission steps timed, first,last (default 50,250)")
    ap.add_argument("--scaling-steps", type=count, default=100,
                    help="item 3: N, the steps of the 10,000-agent run's shorter run (default 100)")
    ap.add_argument("--first-steps", type=count, default=50, help="item 4: steps per run")
    ap.add_argument("--sweep-steps", type=count, default=1000, help="item 5: steps per run")
    ap.add_argument("--only", default="1,2,3,4,5", help="comma-separated items to run")
    ap.add_argument("--item2-engines", default="inprocess,sitl",
                    help="item 2: inprocess, sitl or both (sitl's 64-UAV runs are most of a whole invocation)")
    args = ap.parse_args()
    try:
        only = {int(x) for x in args.only.split(",")}
        first, last = (int(x) for x in args.window.split(","))
        engines = tuple({"inprocess": "in process", "sitl": "sitl"}[e] for e in args.item2_engines.split(","))
    except (ValueError, KeyError):
        ap.error("--only takes items 1-5, --window first,last steps, --item2-engines inprocess and/or sitl "
                 f"(got {args.only!r}, {args.window!r}, {args.item2_engines!r})")
    if not only <= {1, 2, 3, 4, 5} or not 0 <= first < last:
        ap.error(f"--only takes items 1-5 and --window two steps first < last (got {args.only!r}, {args.window!r})")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"reference (best of 5): {machine_reference()}  [{_load()}]", flush=True)
    # numba's cached kernels of every planner item 1 times loaded into this process first: a
    # study's runs share a worker process, which loads them once (item 4 times the first run), and
    # paper-ga's were loaded here while swarm-ga's and the relay's were loaded inside their timed runs
    for overrides in ITEM1_RUNS.values():
        timed({"steps": 30, **overrides})
    started = time.perf_counter()
    if 1 in only:
        item1(args.steps, args.rounds)
    if 2 in only:
        item2((first, last), engines)
    if 3 in only:
        item3(args.scaling_steps)
    if 4 in only:
        item4(args.first_steps)
    if 5 in only:
        item5(args.sweep_steps)
    print(f"\ndone in {time.perf_counter() - started:.0f} s  [{_load()}]")


if __name__ == "__main__":
    main()

"""The ``survnet sweep`` subcommand: its arguments and what it prints.

Exit status: 0 every run complete, 1 some run failed, 2 bad input (nothing written), 130
interrupted (the complete runs are in the tables; the same command finishes the rest).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bridge.config import ConfigError
from bridge.run.interrupts import sigterm_as_interrupt
from bridge.sweep import plan as sweep
from bridge.sweep.dask_cluster import DaskCluster
from bridge.sweep.pool import LocalPool, run_sweep

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def add_arguments(sw: argparse.ArgumentParser) -> None:
    """The sweep subcommand's arguments."""
    sw.add_argument("scenarios", nargs="+", help="scenario YAML files")
    sw.add_argument("--planners", default="paper-ga,static", help="comma-separated planner kinds")
    sw.add_argument("--seeds", default="1-5", help="e.g. 1-5 or 1,3,7")
    sw.add_argument("--grid", action="append", metavar="KEY=V1,V2",
                    help="a config key and the values to sweep, e.g. ground.neighbourhood=vision,global")
    sw.add_argument("--steps", type=int, help="steps per run (default: each scenario's)")
    sw.add_argument("--out", default="runs/sweep", help="output folder (complete runs in it are not run again)")
    sw.add_argument("--jobs", type=int, help="local parallel processes (default: one per core)")
    sw.add_argument("--scheduler", metavar="tcp://HOST:8786",
                    help="run every run as a task on this Dask scheduler (pip install survnet[dask])")
    sw.add_argument("--collect", action="store_true",
                    help="with --scheduler: workers send each run's files back instead of writing --out themselves")
    sw.add_argument("--resume", action="store_true",
                    help="continue the sweep in --out; refuse if none of its runs is there yet (arguments changed?)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")


def _executor(args: argparse.Namespace):
    if args.collect and not args.scheduler:
        raise sweep.SweepError("--collect needs --scheduler (local processes write --out themselves)")
    if args.jobs is not None and args.jobs < 1:
        raise sweep.SweepError(f"--jobs {args.jobs}: give at least 1")
    if args.scheduler and args.jobs is not None:
        raise sweep.SweepError("--jobs sets local processes; with --scheduler the cluster's workers run the runs")
    if args.scheduler:
        return DaskCluster(args.scheduler, collect=args.collect)
    return LocalPool(args.jobs or sweep.default_workers())


def cmd_sweep(args: argparse.Namespace) -> int:
    """``survnet sweep``: scenarios x planners x grid values x seeds, on local processes or Dask."""
    out = Path(args.out)
    try:
        seeds = sweep.parse_seeds(args.seeds)
        planners = [p.strip() for p in args.planners.split(",") if p.strip()]
        if not planners:
            raise sweep.SweepError(f"--planners {args.planners!r}: no planner given")
        jobs = sweep.plan_jobs(args.scenarios, planners, sweep.parse_grid(args.grid or []), seeds, args.steps)
        executor = _executor(args)
    except (ConfigError, sweep.SweepError) as exc:
        print(f"survnet: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:  # while connecting to a scheduler: nothing was written yet
        print("interrupted: nothing was run", file=sys.stderr)
        return EXIT_INTERRUPTED
    try:
        with sigterm_as_interrupt():
            if not args.quiet:
                print(f"sweep: {len(jobs)} runs on {executor.describe()} -> {out}", file=sys.stderr, flush=True)
            result = run_sweep(jobs, out, executor, args.quiet, args.resume)
    except sweep.SweepError as exc:
        print(f"survnet: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        getattr(executor, "close", lambda: None)()
    return _report(result, jobs, out, args.quiet)


def _report(result, jobs, out: Path, quiet: bool) -> int:
    if not quiet:  # the overview table; sweep.md has the per-statistic and paired tables too
        print((out / "sweep.md").read_text().split("\n## Per statistic")[0].rstrip("\n") + "\n")
    for line in result.corrupt:  # found before the runs: each was done again (or failed, listed below)
        print(f"corrupt: {line}; its run counts as not done (run again by this sweep)", file=sys.stderr)
    for f in result.failed:
        print(f"failed: {f['run_dir']} (seed {f['seed']}): {f['error']}", file=sys.stderr)
    done = len(result.rows)
    resumed = f" ({result.skipped} already complete)" if result.skipped else ""
    if result.aborted:
        print(f"survnet: error: the sweep stopped: {result.aborted}; {done} of {len(jobs)} runs complete, listed in "
              f"{out}/sweep.csv; the same command runs the other {len(jobs) - done}", file=sys.stderr)
        return EXIT_FAILED
    if result.interrupted:
        print(f"interrupted: {done} of {len(jobs)} runs complete{resumed}, listed in {out}/sweep.csv; "
              f"the same command runs the other {len(jobs) - done}", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"{done} of {len(jobs)} runs complete{resumed}, {len(result.failed)} failed -> {out} "
          "(sweep.csv, sweep.md, sweep.png, one folder per run)")
    return EXIT_FAILED if result.failed or result.missing else EXIT_OK

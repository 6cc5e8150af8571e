"""Running a sweep's jobs: the local process pool, progress, interruption and the rebuilt tables.

An executor has ``describe()``, ``prepare(out_root)`` and ``run(jobs, out_root, progress)``;
:class:`LocalPool` is here, the Dask one in :mod:`bridge.sweep.dask_cluster`. ``run`` reports every outcome
to ``progress`` and, on Ctrl-C or SIGTERM, stops its workers and re-raises KeyboardInterrupt.
"""

from __future__ import annotations

import shutil
import signal
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from bridge.run import owned_files as runfolder
from bridge.run.errors import one_line
from bridge.sweep.job import execute_job, remove_stale_tmp
from bridge.sweep.plan import SweepError, SweepJob, complete_summaries, rows_from_folders
from bridge.sweep.report import write_tables

MAX_POOL_RESTARTS = 1  # a worker process that dies (OOM kill) breaks the pool; retry the rest this often
DIED = "BrokenProcessPool: the process running it died (killed by a signal, or out of memory)"


class Progress:
    """Runs done/failed/running with an ETA (tqdm, on stderr); collects every outcome."""

    def __init__(self, total: int, skipped: int, quiet: bool) -> None:
        self.outcomes: list[dict] = []
        self.done, self.failed, self._running = skipped, 0, 0
        self._bar = None
        if not quiet:
            from tqdm import tqdm  # noqa: PLC0415 - 75 ms, only with a progress bar

            self._bar = tqdm(total=total, initial=skipped, unit="run", desc="sweep", dynamic_ncols=True)
            self._show()

    def _show(self) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(f"done {self.done}, failed {self.failed}, running {self._running}", refresh=False)
            self._bar.refresh()

    def outcome(self, outcome: dict) -> None:
        """One run ended (done, failed or interrupted)."""
        self.outcomes.append(outcome)
        if outcome["status"] == "done":
            self.done += 1
        elif outcome["status"] == "failed":
            self.failed += 1
        self._show()
        if self._bar is not None:
            self._bar.update(1)

    def running(self, n: int) -> None:
        """``n`` runs are executing right now."""
        if n != self._running:
            self._running = n
            self._show()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _worker_init() -> None:
    # Ctrl-C reaches the whole process group: the parent stops the workers itself, so they must
    # neither print a KeyboardInterrupt traceback nor keep the parent's SIGTERM handler (fork).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and terminate the workers running a job (no result is kept)."""
    # ProcessPoolExecutor has no public way to stop running calls (terminate_workers is 3.14+);
    # take its processes before shutdown() forgets them.
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(timeout=5)


class LocalPool:
    """This machine's processes (``workers`` <= 1: in this process, one run after the other)."""

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def describe(self) -> str:
        return f"{self.workers} local process{'es' if self.workers > 1 else ''}"

    def prepare(self, out_root: Path) -> None:
        """Nothing to check: this machine sees its own folder."""

    def run(self, jobs: list[SweepJob], out_root: Path, progress: Progress) -> None:
        """Execute ``jobs``, reporting each outcome; re-raises KeyboardInterrupt after stopping."""
        if self.workers <= 1:
            for job in jobs:
                progress.running(1)
                outcome = execute_job(job, str(out_root))
                progress.outcome(outcome)
                if outcome["status"] == "interrupted":
                    raise KeyboardInterrupt
            return
        todo = {job.name: job for job in jobs}
        for _ in range(1 + MAX_POOL_RESTARTS):
            self._run_pool(todo, out_root, progress)
            if not todo:
                return
        self._run_isolated(todo, out_root, progress)

    def _run_pool(self, todo: dict[str, SweepJob], out_root: Path, progress: Progress) -> None:
        pool = ProcessPoolExecutor(max_workers=min(self.workers, len(todo)), initializer=_worker_init)
        try:
            futures = {pool.submit(execute_job, job, str(out_root)): job for job in todo.values()}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
                for fut in done:
                    try:
                        outcome = fut.result()
                    except BrokenProcessPool:
                        continue  # stays in todo: run again in a fresh pool
                    del todo[futures[fut].name]
                    progress.outcome(outcome)
                # Futures queued to the workers count as running too: at most one per worker really runs.
                progress.running(min(self.workers, sum(f.running() for f in pending)))
        except BaseException:
            _stop(pool)
            raise
        pool.shutdown(wait=True)

    def _run_isolated(self, todo: dict[str, SweepJob], out_root: Path, progress: Progress) -> None:
        """After repeated breaks, each run alone in its own process: only a run that dies fails."""
        waiting, running = list(todo.values()), {}
        try:
            while waiting or running:
                while waiting and len(running) < self.workers:
                    job = waiting.pop(0)
                    pool = ProcessPoolExecutor(max_workers=1, initializer=_worker_init)
                    running[pool.submit(execute_job, job, str(out_root))] = (pool, job)
                done, _ = wait(list(running), timeout=1.0, return_when=FIRST_COMPLETED)
                for fut in done:
                    pool, job = running.pop(fut)
                    try:
                        outcome = fut.result()
                    except BrokenProcessPool:
                        outcome = {"name": job.name, "status": "failed", "error": DIED, "traceback": None,
                                   "wall_time_s": 0.0}
                    pool.shutdown(wait=True)
                    del todo[job.name]
                    progress.outcome(outcome)
                progress.running(len(running))
        except BaseException:
            for pool, _ in running.values():
                _stop(pool)
            raise


@dataclass
class SweepResult:
    """What a sweep left on disk and what happened in this invocation."""

    rows: list[dict]  # sweep.csv: one per complete run folder
    failed: list[dict] = field(default_factory=list)  # this invocation's failed runs: name, seed, error
    missing: list[str] = field(default_factory=list)  # planned runs neither complete nor failed
    skipped: int = 0  # complete before this invocation (resumed)
    interrupted: bool = False
    outcomes: list[dict] = field(default_factory=list)  # this invocation's, with each run's wall_time_s
    aborted: str | None = None  # why the executor stopped early (one line), if it did
    corrupt: list[str] = field(default_factory=list)  # run folders found corrupt, done again: "FILE: why"


def _check_out(out_root: Path) -> None:
    """Refuse (SweepError) a ``--out`` that is not a sweep folder: it must be empty, marked, or
    hold nothing but sweep files and run folders (bridge.run.owned_files), so that the tables written
    and the run folders replaced there are survnet's."""
    if not out_root.is_dir():
        raise SweepError(f"--out {out_root}: exists and is not a folder")
    why = runfolder.sweep_contents(out_root).refusal(out_root)
    if why:
        raise SweepError(f"--out {why}: a sweep writes only into an empty folder or one of its own "
                         f"(marked {runfolder.SWEEP_MARKER}); give another --out")


def run_sweep(jobs: list[SweepJob], out_root: Path, executor, quiet: bool = False,
              resume: bool = False) -> SweepResult:
    """Run the jobs whose folder is not complete yet and rebuild the tables from every folder.

    Raises:
        SweepError: ``resume`` with nothing to resume, or the executor refuses the folder; in
            both cases nothing is left behind that was not there before.
    """
    existed = out_root.exists()
    if existed:
        _check_out(out_root)
    complete, corrupt = complete_summaries(jobs, out_root) if existed else ({}, [])
    if resume and not complete:
        raise SweepError(f"--resume: none of the {len(jobs)} runs of these arguments is complete in {out_root} "
                         "(did the arguments or the survnet version change?)")
    out_root.mkdir(parents=True, exist_ok=True)
    runfolder.mark(out_root, runfolder.SWEEP_MARKER)
    try:
        executor.prepare(out_root)
    except SweepError:
        if not existed:
            shutil.rmtree(out_root, ignore_errors=True)
        raise
    remove_stale_tmp(out_root)
    todo = [j for j in jobs if j.name not in complete]
    progress = Progress(len(jobs), len(complete), quiet)
    interrupted, aborted = False, None
    try:
        if todo:  # a complete sweep run again only rebuilds its tables (a pool of 0 workers is an error)
            executor.run(todo, out_root, progress)
    except KeyboardInterrupt:
        interrupted = True
    except Exception as exc:  # e.g. the Dask scheduler went away: the tables still tell what is done
        aborted = one_line(exc)
    finally:
        progress.close()
    remove_stale_tmp(out_root)
    rows = rows_from_folders(jobs, out_root)
    by_name = {j.name: j for j in jobs}
    failed = [{"run_dir": o["name"], "seed": by_name[o["name"]].seed, "error": o["error"], "traceback": o.get("traceback")}
              for o in progress.outcomes if o["status"] == "failed"]
    listed = {r["run_dir"] for r in rows} | {f["run_dir"] for f in failed}
    result = SweepResult(rows, failed, [j.name for j in jobs if j.name not in listed], len(complete), interrupted,
                         progress.outcomes, aborted, corrupt)
    write_tables(out_root, jobs, result)
    return result

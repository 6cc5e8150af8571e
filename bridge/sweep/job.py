"""One sweep run, executed wherever a worker is, and its folder made to appear atomically.

A run writes into a temporary sibling ``.tmp-<random>`` of its final folder and is renamed into
place only when it finished with ``partial: false``; ``run.json`` (the run id) and
``summary.json`` in the final folder are the marker of a complete run. A worker killed mid-run
leaves only a ``.tmp-*`` folder, which never counts as complete and is removed by the next sweep.
This holds whatever the single-run writer does inside the folder.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import tempfile
import time
import traceback
from pathlib import Path

from bridge.engines import run_scenario
from bridge.run.atomic import RunFileError, read_json
from bridge.run.errors import one_line
from bridge.run.loop import RunFailed, RunHooks
from bridge.run.outputs import read_summary, write_outputs
from bridge.run.owned_files import OWNER, RUN_JSON, check_replaceable, mark
from bridge.run.owned_files import SWEEP_TMP as TMP_PREFIX

STALE_UNOWNED_S = 600.0  # a .tmp-* folder without an owner file this old (s) is abandoned
COLLECT_DIR = "survnet-collect"  # --collect: runs are written under <system temp>/survnet-collect/


def run_one(scenario, out_dir: Path) -> dict:
    """Run one resolved scenario (either engine) and write its output folder; returns summary.json.

    The sweep's only call into the engines: re-point this one function to change how a run runs.
    """
    result = run_scenario(scenario, RunHooks(out_dir=out_dir))
    if result.extra.get("error"):
        raise RunFailed(result.extra["error"])  # a failed run publishes no folder
    return write_outputs(out_dir, scenario, result, scenario.steps, result.summary_block)


def run_marker(job) -> dict:
    """run.json's contents for ``job``: written last into a finished run's folder."""
    return {"run_id": job.run_id, "name": job.name, "seed": job.seed}


def read_complete(folder: Path, job) -> dict | None:
    """The summary of ``folder`` if it holds ``job``'s run, finished and not partial; None if it
    holds no finished run (missing, never published, or an interrupted copy without run.json).

    Raises:
        RunFileError: run.json or summary.json is there but corrupt (unreadable, truncated,
            altered: checked against summary.json's own digest), or names another run.
    """
    path = folder / RUN_JSON
    try:
        marker = read_json(path)
    except FileNotFoundError:
        return None
    except NotADirectoryError:
        raise RunFileError(f"{folder}: not a folder") from None
    if marker != run_marker(job):
        raise RunFileError(f"{path}: corrupt: does not name this run ({_short(marker)})")
    summary = read_summary(folder / "summary.json")
    if summary is None or summary.get("partial") is not False:
        return None
    return summary


def is_complete(folder: Path, job) -> bool:
    """True if ``folder`` holds ``job``'s finished, non-partial run (a corrupt one is not)."""
    try:
        return read_complete(folder, job) is not None
    except RunFileError:
        return False


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 120 else text[:117] + "..."


def _new_tmp(parent: Path) -> Path:
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=TMP_PREFIX, dir=parent))
    (tmp / OWNER).write_text(json.dumps({"host": socket.gethostname(), "pid": os.getpid()}))
    mark(tmp)  # published as it is: the run folder is marked as survnet's
    return tmp


def publish(tmp: Path, final: Path, job) -> None:
    """Rename the finished ``tmp`` folder to ``final``; an existing complete copy wins (same bytes).

    Raises:
        bridge.run.owned_files.NotOurs: ``final`` is in the way and holds something survnet did not
            write (it is left as it is; the run fails, naming it).
    """
    (tmp / OWNER).unlink(missing_ok=True)
    try:
        os.rename(tmp, final)
        return
    except OSError:  # final exists and is not empty (or is not a folder)
        pass
    if is_complete(final, job):  # a duplicate attempt (a retried task) published first
        shutil.rmtree(tmp, ignore_errors=True)
        return
    check_replaceable(final)  # a half or corrupt run folder of survnet's only, never anything else
    shutil.rmtree(final)
    os.rename(tmp, final)


def execute_job(job, out_root: str | None, collect: bool = False) -> dict:
    """Run ``job`` (a :class:`bridge.sweep.plan.SweepJob`) on this machine and report its outcome.

    Args:
        job: the run to do.
        out_root: the sweep folder as this process sees it (ignored when ``collect``).
        collect: write into a local temporary folder and return the files' bytes instead, for
            workers that do not share the sweep folder with the client.

    Returns:
        ``{"name", "status": "done"|"failed"|"interrupted", "error", "traceback", "wall_time_s",
        "files"}``; a failed run's error is one line. Never raises for a failing run.
    """
    started = time.perf_counter()
    outcome = {"name": job.name, "status": "done", "error": None, "traceback": None, "files": None}
    if not collect and is_complete(Path(out_root) / job.name, job):
        # A retried task whose first attempt published before its worker was lost: nothing to redo.
        outcome["wall_time_s"] = time.perf_counter() - started
        return outcome
    parent = Path(out_root) if not collect else Path(tempfile.gettempdir()) / COLLECT_DIR
    if collect:
        remove_stale_tmp(parent)  # what an earlier killed worker on this host left behind
    tmp = _new_tmp(parent)
    try:
        summary = run_one(job.scenario, tmp)
        if summary.get("partial"):
            outcome["status"] = "interrupted"
        else:
            (tmp / RUN_JSON).write_text(json.dumps(run_marker(job)) + "\n")
            if collect:
                (tmp / OWNER).unlink(missing_ok=True)
                outcome["files"] = {str(p.relative_to(tmp)): p.read_bytes() for p in sorted(tmp.rglob("*")) if p.is_file()}
            else:
                publish(tmp, Path(out_root) / job.name, job)
    except RunFailed as exc:  # already one line: the exception that ended the run
        outcome.update(status="failed", error=str(exc))
    except Exception as exc:  # a failing run is reported, and the other runs go on
        outcome.update(status="failed", error=one_line(exc), traceback=traceback.format_exc())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # no-op once published
    outcome["wall_time_s"] = time.perf_counter() - started
    return outcome


def publish_files(out_root: Path, job, files: dict[str, bytes]) -> None:
    """Write a collected run's files into its folder under ``out_root``, atomically."""
    tmp = _new_tmp(out_root)
    try:
        for rel, data in files.items():
            path = tmp / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        publish(tmp, out_root / job.name, job)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_tmp(out_root: Path) -> int:
    """Remove ``.tmp-*`` folders whose writer is gone (this host, dead pid; or unowned and old).

    Folders of live writers and of other hosts stay: a run may still be going on there.
    Returns the number removed.
    """
    removed = 0
    host = socket.gethostname()
    for tmp in out_root.glob(TMP_PREFIX + "*") if out_root.is_dir() else []:
        try:
            owner = json.loads((tmp / OWNER).read_text())
            stale = owner.get("host") == host and not _alive(int(owner.get("pid", -1)))
        except (OSError, ValueError):
            stale = time.time() - tmp.stat().st_mtime > STALE_UNOWNED_S
        if stale:
            shutil.rmtree(tmp, ignore_errors=True)
            removed += 1
    return removed

"""``survnet sweep --scheduler tcp://HOST:8786``: every run a task on an existing Dask cluster.

A task is one run, keyed ``survnet-run-<run id>``. The scheduler re-runs a task whose worker was
lost on another worker (``distributed.scheduler.allowed-failures``, default 3 times); the run's
folder appears atomically (bridge.sweep.job), so a killed attempt leaves nothing that counts. Workers
need only ``pip install survnet[dask]`` and must run the client's survnet version.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from bridge.run import outputs as _outputs
from bridge.run.errors import one_line
from bridge.run.outputs import package_version
from bridge.sweep.job import execute_job, publish_files
from bridge.sweep.plan import SweepError, SweepJob

CONNECT_TIMEOUT_S = 10.0  # to reach the scheduler
WORKER_WAIT_S = 30.0  # for a first worker to join it
POLL_S = 1.0  # progress refresh period while runs go on


def _import_dask():
    try:
        from dask import distributed  # noqa: PLC0415 - optional (survnet[dask]) and 0.3 s: only with --scheduler
    except ImportError:
        raise SweepError("--scheduler needs Dask, which is not installed: pip install survnet[dask]") from None
    return distributed


def _sees(path: str) -> bool:
    return os.path.exists(path)


class DaskCluster:
    """Runs a sweep's jobs as tasks on the Dask scheduler at ``address``."""

    def __init__(self, address: str, collect: bool = False) -> None:
        self.address, self.collect = address, collect
        dd = _import_dask()
        try:
            self.client = dd.Client(address, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False)
        except Exception as exc:  # OSError, TimeoutError, ValueError (bad address): all one message
            raise SweepError(f"--scheduler {address}: cannot reach a Dask scheduler ({one_line(exc)})") from None
        try:
            self._check_workers()
        except BaseException:
            self.client.close()
            raise

    def _check_workers(self) -> None:
        try:
            self.client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except Exception:
            raise SweepError(f"--scheduler {self.address}: no worker joined in {WORKER_WAIT_S:g} s; "
                             f"start one with `dask worker {self.address} --nthreads 1`") from None
        mine = package_version()
        try:
            versions = self.client.run(_outputs.package_version)  # the workers' own, whatever this client says
        except Exception as exc:  # the worker cannot even unpickle a survnet function
            raise SweepError(f"--scheduler {self.address}: a worker cannot run survnet ({one_line(exc)}); "
                             "pip install survnet[dask] on every worker") from None
        other = {w: v for w, v in versions.items() if v != mine}
        if other:
            worker, version = next(iter(other.items()))
            raise SweepError(f"--scheduler {self.address}: worker {worker} runs survnet {version}, this client {mine}; "
                             "a sweep's results are only comparable on one version")

    def describe(self) -> str:
        n = len(self.client.scheduler_info(n_workers=-1)["workers"])
        return f"Dask scheduler {self.address}, {n} worker(s), dashboard {self.client.dashboard_link}"

    def prepare(self, out_root: Path) -> None:
        """Check that every worker sees ``out_root`` (unless ``collect``)."""
        if self.collect:
            return
        probe = out_root.resolve() / f".probe-{secrets.token_hex(4)}"
        probe.write_text("")
        try:
            blind = sorted(w for w, ok in self.client.run(_sees, str(probe)).items() if not ok)
        finally:
            probe.unlink(missing_ok=True)
        if blind:
            raise SweepError(f"--out {out_root}: worker {blind[0]} does not see this folder; give --out a folder "
                             "every worker shares at the same path, or pass --collect to send results back")

    def run(self, jobs: list[SweepJob], out_root: Path, progress) -> None:
        """Submit every job, report outcomes as they come; on interrupt cancel what is left."""
        dd = _import_dask()
        root = None if self.collect else str(out_root.resolve())
        futures = {self.client.submit(execute_job, job, root, self.collect, key=f"survnet-run-{job.run_id}"): job
                   for job in jobs}
        keys = {f.key for f in futures}
        pending = set(futures)
        try:
            while pending:
                try:
                    with self.client.as_current():  # dd.wait finds its client as the current one
                        done, pending = dd.wait(list(pending), timeout=POLL_S, return_when="FIRST_COMPLETED")
                    pending = set(pending)
                except TimeoutError:
                    done = ()
                for fut in done:
                    progress.outcome(self._outcome(fut, futures[fut], out_root))
                    fut.release()  # the result (possibly a run's files) is no longer needed on the cluster
                processing = self.client.processing()
                progress.running(sum(1 for ks in processing.values() for k in ks if k in keys))
        except BaseException:
            self.client.cancel(list(pending))
            raise

    def _outcome(self, fut, job: SweepJob, out_root: Path) -> dict:
        try:
            outcome = fut.result()
        except Exception as exc:  # KilledWorker after too many lost workers, a cancelled task
            return {"name": job.name, "status": "failed", "error": one_line(exc), "traceback": None, "wall_time_s": 0.0}
        if self.collect and outcome["status"] == "done":
            publish_files(out_root, job, outcome.pop("files"))
        return outcome

    def close(self) -> None:
        self.client.close()

"""``survnet run --out DIR``: checked before the run, never reused silently.

:func:`prepare` decides, writing nothing, what a run may do with its folder:

* missing or empty: the run writes there (after a probe shows it can be created and written);
* not empty: refused, unless ``--force`` or ``--resume``. ``--force`` removes survnet's own files
  just before the run starts, and only if the folder is a run folder (:mod:`bridge.run.owned_files`:
  nothing but survnet's files, or marked ``.survnet-run``; never the run's scenario file);
  otherwise it is refused naming what it would have deleted;
* ``--resume``: a folder whose ``summary.json`` says complete is left alone (nothing to do); a
  folder with a ``checkpoint.pkl`` of the same run continues from it; anything else is refused:
  another scenario, seed or number of steps (the resolved scenarios are compared), no checkpoint,
  or an engine that cannot resume (external autopilots, ArduPilot SITL, external planners).
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from bridge.config import Scenario, scenario_to_dict
from bridge.run.atomic import RunFileError, check_digest
from bridge.run.checkpoint import CHECKPOINT_NAME, Checkpoint, CheckpointError, identity_difference, load_checkpoint
from bridge.run.outputs import package_version, read_summary, strict_json
from bridge.run.owned_files import MARKER as MARKER_NAME
from bridge.run.owned_files import Contents, is_empty, run_contents

#: ``output`` keys that change no number of a run: a resume may set them differently.
NEUTRAL_OUTPUT_KEYS = ("plots", "checkpoint_steps")


class OutDirError(ValueError):
    """``--out`` cannot be used as asked; the message is for the user (exit 2, nothing written)."""


@dataclass
class Prepared:
    """What the run does with its folder.

    Attributes:
        complete: ``--resume`` found the run complete: nothing to do.
        remove: ``--force`` on a non-empty run folder: its survnet entries, removed before the run
            starts (:func:`bridge.run.owned_files.remove_ours`); None: nothing to remove.
        resume: the checkpoint to continue from (``--resume``), or None.
    """

    complete: bool = False
    remove: Contents | None = field(default=None, repr=False)
    resume: Checkpoint | None = None


def resume_identity(scenario_dict: dict, version: str) -> dict:
    """What names a run for ``--resume``: the resolved scenario minus the neutral keys, and the
    survnet version (a checkpoint pickles code's objects), normalised as JSON sees it.

    Not a sweep's run id (:func:`bridge.sweep.plan.run_identity`, what fixes a run's results and
    names its folder): that one keeps every key, so changing it would rename existing sweeps' runs.
    """
    sc = json.loads(json.dumps(strict_json(scenario_dict)))
    for key in NEUTRAL_OUTPUT_KEYS:
        sc.get("output", {}).pop(key, None)
    return {"scenario": sc, "survnet_version": version}


def identity_of(scenario: Scenario) -> dict:
    """:func:`resume_identity` of a scenario run by this survnet."""
    return resume_identity(scenario_to_dict(scenario), package_version())


def cannot_resume(scenario: Scenario) -> str | None:
    """Why this scenario's engine cannot resume (None if it can)."""
    s = scenario.sitl
    if scenario.engine == "sitl" and (s.autopilots or s.ardupilot.binary or s.external_planners):
        return ("external autopilots, ArduPilot SITL and external planners fly in real time or in other "
                "processes and cannot be replayed")
    return None


def _probe_writable(out_dir: Path) -> None:
    """Raise OutDirError unless ``out_dir`` can be created and written; leaves nothing behind."""
    if out_dir.exists() and not out_dir.is_dir():
        raise OutDirError(f"--out {out_dir}: exists and is not a folder")
    base = out_dir
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise OutDirError(f"--out {out_dir}: {base} is a file, not a folder")
    try:  # os.access says yes to root on a read-only mount: only a real write tells
        if out_dir.exists():
            fd, probe = tempfile.mkstemp(prefix=".probe.tmp-", dir=out_dir)
            os.close(fd)
            os.unlink(probe)
        else:
            os.rmdir(tempfile.mkdtemp(prefix=".probe.tmp-", dir=base))
    except OSError as exc:
        raise OutDirError(f"--out {out_dir}: cannot write there ({exc.strerror or exc})") from None


def _complete_summary(out_dir: Path) -> dict | None:
    """The folder's summary.json if it says complete; None if there is none or it is partial.
    A corrupt one is an error (naming it): the folder's state is then unknown."""
    path = out_dir / "summary.json"
    try:
        summary = read_summary(path)
    except RunFileError as exc:
        raise OutDirError(f"{exc}; --resume cannot tell what this folder holds (--force starts over)") from None
    if summary is None or summary.get("partial") is not False:
        return None
    if not isinstance(summary.get("scenario"), dict):
        raise OutDirError(f"{path}: corrupt: no scenario; --resume cannot tell what this folder holds "
                          "(--force starts over)")
    return summary


def _prepare_resume(out_dir: Path, scenario: Scenario) -> Prepared:
    why = cannot_resume(scenario)
    if why:
        raise OutDirError(f"--resume: {why}; start over with --force")
    wanted = identity_of(scenario)
    summary = _complete_summary(out_dir)
    if summary is not None:
        diff = identity_difference(resume_identity(summary.get("scenario", {}), summary.get("survnet_version")), wanted)
        if diff:
            raise OutDirError(f"--resume: {out_dir} holds another run, complete: {diff}")
        try:  # "complete" only if its files are still the ones the run wrote
            for name, digest in summary.get("files", {}).items():
                check_digest(out_dir / name, digest)
        except RunFileError as exc:
            raise OutDirError(f"{exc}; the run is not complete any more (--force runs it again)") from None
        return Prepared(complete=True)
    if not (out_dir / CHECKPOINT_NAME).exists():
        raise OutDirError(f"--resume: {out_dir} has no {CHECKPOINT_NAME} to resume from "
                          "(output.checkpoint_steps was 0, or it is not a run folder); start over with --force")
    try:
        cp = load_checkpoint(out_dir / CHECKPOINT_NAME)
    except CheckpointError as exc:  # the message starts with the file's path
        raise OutDirError(f"{exc}; --resume cannot continue from it (--force starts over)") from None
    diff = identity_difference(json.loads(json.dumps(cp.identity)), wanted)
    if diff:
        raise OutDirError(f"--resume: {out_dir} holds another run: {diff}")
    return Prepared(resume=cp)


def prepare(out_dir: Path, scenario: Scenario, force: bool = False, resume: bool = False,
            protect: tuple[Path, ...] = ()) -> Prepared:
    """Check ``out_dir`` for this run (see the module doc); writes nothing. Raises OutDirError.

    Args:
        protect: files ``--force`` must never delete nor write over (the scenario file).
    """
    _probe_writable(out_dir)
    busy = out_dir.is_dir() and not is_empty(out_dir)
    if resume:
        if not busy:
            raise OutDirError(f"--resume: {out_dir} is {'empty' if out_dir.exists() else 'missing'}: nothing to resume")
        return _prepare_resume(out_dir, scenario)
    if busy and not force:
        raise OutDirError(f"--out {out_dir}: not empty; --force empties it and starts over, "
                          "--resume continues the run it holds")
    if not busy:
        return Prepared()
    contents = run_contents(out_dir, protect)
    why = contents.refusal(out_dir)
    if why:
        raise OutDirError(f"--out {why}: --force deletes only survnet's own files, in a folder holding nothing "
                          f"else or marked {MARKER_NAME}; give another --out, or move them away")
    return Prepared(remove=contents)

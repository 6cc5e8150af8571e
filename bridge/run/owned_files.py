"""What survnet writes into a run folder and a sweep folder, and the one rule for deleting there.

survnet never deletes a file it did not write. Before ``survnet run --force`` empties a folder,
a sweep writes into its ``--out`` or replaces a run folder, the folder's entries are sorted:

* **ours**: a name survnet writes there, holding what survnet writes under it (the catalogue
  below: a regular file for a file name; ``tlogs/`` holding only ``uav<i>.tlog``; ``ardupilot/``
  and ``px4/`` holding only ``uav<i>/`` folders, the working folders of the SITLs survnet starts,
  whose contents are the SITL's), or a temporary of a killed writer (``.NAME.tmp-*``);
* **clash**: a survnet name holding something else (a folder named ``metrics.csv``, a symlink,
  ``tlogs/notes.txt``), or the run's own scenario file under a survnet name (YAML reads JSON: a
  scenario may be called ``summary.json``): survnet would delete or write over it;
* **foreign**: every other name (``notes.txt``, ``thesis.tex``, ``sub/``, ``my.yaml``).

A folder survnet starts a run in gets the marker :data:`MARKER` (``.survnet-run``), a sweep's
folder :data:`SWEEP_MARKER` (``.survnet-sweep``): a short text file saying so. The rule:

* ``run --force`` removes the *ours* entries and nothing else. It is refused (exit 2, naming the
  first entries and their count) if there is a clash, or a foreign entry in a folder without the
  marker: a folder of survnet's own files (from any survnet version) is emptied; an unmarked
  folder holding anything else (the working directory with ``--out .``, a thesis) is not a run
  folder, and is left alone. In a marked run folder a foreign entry (notes added to a run) stays.
* a sweep replaces a run folder (an incomplete or corrupt one) only if it has no foreign entry
  and no clash (the whole folder is replaced at once); otherwise that run fails, naming them.
* a sweep writes into an existing ``--out`` only if it is empty, marked, or holds nothing but
  sweep files and run folders; otherwise it is refused before anything runs.
"""

from __future__ import annotations

import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from bridge.run.atomic import TMP_MARK
from bridge.run.checkpoint import CHECKPOINT_NAME, FRAMES_NAME
from bridge.run.outputs import DERIVED, FIGURES

MARKER = ".survnet-run"
SWEEP_MARKER = ".survnet-sweep"
RUN_JSON = "run.json"  # a sweep run's id (bridge.sweep.job)
OWNER = ".owner"  # host and pid of the process writing a sweep's .tmp-* folder (bridge.sweep.job)

#: regular files survnet writes at the top of a run folder
RUN_FILES = frozenset({"metrics.csv", "summary.json", "trajectories.npz", *DERIVED, *FIGURES, CHECKPOINT_NAME,
                       FRAMES_NAME, RUN_JSON, OWNER, MARKER})
_TLOG = re.compile(r"uav\d+\.tlog")
_UAV_DIR = re.compile(r"uav\d+")
#: folders survnet writes in a run folder -> (what each entry in it must match, must it be a folder,
#: the files it also writes there: an operation's parameters for launched ArduPilot SITLs)
RUN_DIRS = {"tlogs": (_TLOG, False, frozenset()), "ardupilot": (_UAV_DIR, True, frozenset({"operation.parm"})),
            "px4": (_UAV_DIR, True, frozenset())}

SWEEP_FILES = frozenset({"sweep.csv", "sweep.md", "sweep.json", "sweep.png", SWEEP_MARKER})
_SWEEP_FIGURE = re.compile(r"sweep_.+\.png")  # one per numeric --grid key
SWEEP_TMP = ".tmp-"  # prefix of a sweep's run folder being written (bridge.sweep.job)
SWEEP_TMP_PREFIXES = (SWEEP_TMP, ".probe-")  # and of Dask's probe of the folder (bridge.sweep.dask_cluster)

MARKER_TEXT = ("This folder was written by survnet. `survnet run --force` deletes only the files survnet writes "
               "here (see README, The output folder); anything else you put here stays.\n")
SHOWN = 5  # entries named in a refusal


class NotOurs(ValueError):
    """A folder holds entries survnet did not write, so it will not delete there; the message names them."""


@dataclass
class Contents:
    """A folder's entries, sorted (see the module doc); paths, in name order."""

    ours: list[Path] = field(default_factory=list)
    clashes: list[Path] = field(default_factory=list)
    foreign: list[Path] = field(default_factory=list)
    marked: bool = False

    def refusal(self, folder: Path, marker_keeps_foreign: bool = True) -> str | None:
        """Why survnet may not delete its entries in ``folder`` (None if it may), naming the entries
        it would have deleted: clashes, and foreign entries unless the folder is marked (and
        ``marker_keeps_foreign``: they stay there)."""
        bad = self.clashes + ([] if self.marked and marker_keeps_foreign else self.foreign)
        if not bad:
            return None
        names = [_shown(p, folder) for p in bad[:SHOWN]]
        more = f", ... ({len(bad)} in all)" if len(bad) > SHOWN else ""
        what = "entry" if len(bad) == 1 else "entries"
        return f"{folder}: holds {len(bad)} {what} survnet did not write ({', '.join(names)}{more})"


def _shown(p: Path, folder: Path) -> str:
    rel = str(p.relative_to(folder))
    return rel + "/" if p.is_dir() and not p.is_symlink() else rel


def _is_file(p: Path) -> bool:
    return p.is_file() and not p.is_symlink()


def _is_dir(p: Path) -> bool:
    return p.is_dir() and not p.is_symlink()


def _temporary(name: str) -> bool:
    """A hidden ``.NAME.tmp-*`` file or folder of a writer killed mid-write (bridge.run.atomic)."""
    return name.startswith(".") and TMP_MARK in name


def _inner_foreign(folder: Path, pattern: re.Pattern, want_dir: bool, files: frozenset) -> list[Path]:
    """Entries of a survnet subfolder (tlogs/, ardupilot/) that survnet does not write there."""
    return [p for p in sorted(folder.iterdir())
            if not (pattern.fullmatch(p.name) and (_is_dir(p) if want_dir else _is_file(p)))
            and not (p.name in files and _is_file(p)) and not _temporary(p.name)]


def _protected(p: Path, protect: tuple[Path, ...]) -> bool:
    """``p`` is, or holds, one of the paths survnet must never delete (the run's scenario file)."""
    try:
        rp = p.resolve()
    except OSError:
        return False
    return any(rp == q or rp in q.parents for q in protect)


def _run_entry(p: Path) -> tuple[str, list[Path]]:
    """(``"ours"``, ``"clashes"`` or ``"foreign"``, the clashing entries) of one entry of a run folder."""
    name = p.name
    if _temporary(name) and not p.is_symlink():
        return "ours", [p]
    if name in RUN_FILES:
        return ("ours", [p]) if _is_file(p) else ("clashes", [p])
    if name in RUN_DIRS:
        if not _is_dir(p):
            return "clashes", [p]
        inner = _inner_foreign(p, *RUN_DIRS[name])
        return ("clashes", inner) if inner else ("ours", [p])
    return "foreign", [p]


def run_contents(folder: Path, protect: tuple[Path, ...] = ()) -> Contents:
    """Sort ``folder``'s entries as a run folder (module doc); ``protect``: paths never to delete
    (an entry that is or holds one is foreign, or a clash if it has a survnet name)."""
    folder = Path(folder)
    protect = tuple(Path(q).resolve() for q in protect)
    out = Contents(marked=_is_file(folder / MARKER))
    for p in sorted(folder.iterdir()):
        kind, entries = _run_entry(p)
        if kind == "ours" and _protected(p, protect):
            kind = "clashes"
        getattr(out, kind).extend(entries)
    return out


def is_run_folder(folder: Path) -> bool:
    """A folder survnet may treat as its run folder: marked, or holding only survnet's entries."""
    c = run_contents(folder)
    return not c.clashes and (c.marked or not c.foreign)


def sweep_contents(folder: Path) -> Contents:
    """Sort ``folder``'s entries as a sweep folder: its tables, temporaries, and run folders
    (a run folder counts as the sweep's whatever notes were added to it: a sweep never deletes
    inside it without :func:`check_replaceable`)."""
    folder = Path(folder)
    out = Contents(marked=_is_file(folder / SWEEP_MARKER))
    for p in sorted(folder.iterdir()):
        name = p.name
        if name.startswith(SWEEP_TMP_PREFIXES) and not p.is_symlink():
            out.ours.append(p)
        elif name in SWEEP_FILES or _SWEEP_FIGURE.fullmatch(name):
            (out.ours if _is_file(p) else out.clashes).append(p)
        elif _is_dir(p) and is_run_folder(p):
            out.ours.append(p)
        else:
            out.foreign.append(p)
    return out


def check_replaceable(folder: Path) -> None:
    """Raise :class:`NotOurs` unless the whole of ``folder`` may be removed (a sweep replacing a
    run folder it must redo): nothing in it that survnet did not write, marked or not."""
    if not _is_dir(folder):
        raise NotOurs(f"{folder}: not a folder survnet wrote; not replaced")
    why = run_contents(folder).refusal(folder, marker_keeps_foreign=False)
    if why:
        raise NotOurs(f"{why}; not replaced: move them away and run the sweep again")


def remove_ours(contents: Contents) -> None:
    """Delete the *ours* entries of a sorted folder (the marker stays: the folder is still survnet's).
    An entry gone meanwhile is fine; OSError if one cannot be deleted."""
    for p in contents.ours:
        if p.name in (MARKER, SWEEP_MARKER):
            continue
        try:
            if _is_dir(p):
                shutil.rmtree(p)
            else:
                p.unlink()
        except FileNotFoundError:
            pass


def mark(folder: Path, marker: str = MARKER) -> None:
    """Write ``marker`` into ``folder`` (once): survnet started a run (or a sweep) here."""
    path = Path(folder) / marker
    if not path.exists():
        path.write_text(MARKER_TEXT if marker == MARKER else MARKER_TEXT.replace("run --force", "sweep"))


def is_empty(folder: Path) -> bool:
    """True if ``folder`` holds nothing, or only the markers (a run that was refused at start-up)."""
    return all(p.name in (MARKER, SWEEP_MARKER) for p in Path(folder).iterdir())

"""Where numba caches survnet's kernels: a folder named after a digest of the kernels' source.

numba keys a cached kernel by its OWN file's content and its argument types only. A kernel that
calls a kernel in another file (``groundsim.layout_eval.ground_clusters`` calls
``groundsim.metrics._find``), or reads a constant from another module, has that code compiled
into it; when the other file changes, numba still loads the caller's old machine code and the run
silently computes with the old callee (reproduced in tests/run/test_numba_cache.py). So every
survnet kernel is cached under ``<checkout>/.numba_cache/survnet-<digest>/``, the digest being
of every file that holds a kernel and of every survnet module those files import from (the
constants and callees compiled into them, followed transitively): an edit to any of them moves
all kernels to a fresh, empty folder (compiled again on their next call), an unchanged tree finds
what the set-up's warm-up (bridge/warmup.py) compiled. Editing a file no kernel depends on (the
CLI, a config module) keeps the cache. numba's cache folder is one per process: a user planner's
own ``cache=True`` kernels are kept there too while survnet runs them (so a survnet edit also
refreshes a user kernel that calls one of survnet's).

Imported by ``groundsim/__init__.py``, the bottom of every import chain that reaches a kernel
(planner and bridge import groundsim first), so it runs before any ``@njit(cache=True)`` is
decorated: numba picks a kernel's cache folder at decoration. mock_autopilot imports none of
survnet's packages; a process that imports it alone (a ground station's test) keeps numba's
default ``__pycache__`` for its kernels, safe because they compile in nothing from another file
(tests/run/test_numba_cache.py checks that). It reads survnet's own source
(about 40 files, a few ms) and writes nothing; numba creates the folder on the first kernel.
A checkout keeps the folder inside itself (``.gitignore``); an install elsewhere (no
``pyproject.toml`` beside the packages, or not writable) uses ``$XDG_CACHE_HOME/survnet/numba``
(default ``~/.cache``). A user's own ``NUMBA_CACHE_DIR`` is honoured as the parent folder. The
choice is exported in ``NUMBA_CACHE_DIR`` so processes a run starts (the mock fleet, sweep
workers) use the same folder.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys

PACKAGES = ("groundsim", "planner", "bridge", "mock_autopilot")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PREFIX = "survnet-"

# `from pkg.mod import a, b` (also parenthesised over lines) and `import pkg.mod`: enough for this
# code base, which has no relative imports (tests/run/test_numba_cache.py checks the closure). Not
# anchored (no ^, no \b: a literal first word lets `re` skip ahead, 70x faster, 0.5 ms for the
# 18 files); a match in a docstring can only add a file to the digest, never leave one out.
_FROM = re.compile(r"from[ \t]+((?:%s)(?:\.\w+)*)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)" % "|".join(PACKAGES))
_IMPORT = re.compile(r"import[ \t]+((?:%s)(?:\.\w+)*)" % "|".join(PACKAGES))
_NAME = re.compile(r"\w+")
_KERNEL = re.compile(rb"^[ \t]*(?:import numba|from numba[ .])", re.M)  # also `from numba.typed import ...`


def _module_file(module: str) -> str | None:
    """The source file of a survnet module (``planner.picture`` -> ``<root>/planner/picture.py``)."""
    base = os.path.join(ROOT, *module.split("."))
    for path in (base + ".py", os.path.join(base, "__init__.py")):
        if os.path.isfile(path):
            return path
    return None


def _imported_files(text: str) -> set[str]:
    """Files of the survnet modules ``text`` imports from (a name may be a submodule)."""
    found = set()
    for module, names in _FROM.findall(text):
        found.add(_module_file(module))
        for name in _NAME.findall(names.split("#")[0] if "(" not in names else names):
            found.add(_module_file(f"{module}.{name}"))
    for module in _IMPORT.findall(text):
        found.add(_module_file(module))
    found.discard(None)
    return found


def kernel_sources() -> list[str]:
    """Sorted paths of the files that hold a numba kernel, with the survnet modules they import from.

    A file holds kernels if it imports numba; the import closure catches the callees and the
    module constants numba compiles into a kernel.
    """
    todo = []
    for package in PACKAGES:
        for folder, dirs, files in os.walk(os.path.join(ROOT, package)):
            dirs[:] = sorted(d for d in dirs if d != "__pycache__")
            for name in sorted(files):
                path = os.path.join(folder, name)
                if name.endswith(".py"):
                    with open(path, "rb") as f:
                        data = f.read()
                    if b"numba" in data and _KERNEL.search(data):  # the plain test first: 10x cheaper
                        todo.append(path)
    seen: set[str] = set()
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        with open(path, encoding="utf-8") as f:
            todo.extend(_imported_files(f.read()) - seen)
    return sorted(seen)


def source_digest() -> str:
    """16 hex digits of sha256 over the kernels' source files (relative path and content)."""
    h = hashlib.sha256()
    h.update(sys.version.encode())  # a cache is per interpreter version anyway; keep them apart
    for path in kernel_sources():
        with open(path, "rb") as f:
            data = f.read()
        h.update(os.path.relpath(path, ROOT).encode() + b"\0" + str(len(data)).encode() + b"\0" + data)
    return h.hexdigest()[:16]


def cache_base() -> str:
    """The folder that holds the ``survnet-<digest>`` caches (see the module docstring)."""
    if os.path.isfile(os.path.join(ROOT, "pyproject.toml")) and os.access(ROOT, os.W_OK):
        return os.path.join(ROOT, ".numba_cache")
    home = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(home, "survnet", "numba")


def cache_dir() -> str:
    """This tree's kernel cache folder, ``<base>/survnet-<digest>``; honours ``NUMBA_CACHE_DIR``."""
    leaf = PREFIX + source_digest()
    user = os.path.normpath(os.environ.get("NUMBA_CACHE_DIR", "") or ".")
    if user == ".":
        return os.path.join(cache_base(), leaf)
    if os.path.basename(user).startswith(PREFIX):  # exported by the survnet process that started this one
        user = os.path.dirname(user)
    return os.path.join(user, leaf)


def install() -> str:
    """Point numba's cache at :func:`cache_dir` (environment and, if numba is loaded, its config)."""
    path = cache_dir()
    os.environ["NUMBA_CACHE_DIR"] = path  # read by numba's config at its import, and by child processes
    config = sys.modules.get("numba.core.config")
    if config is not None:
        # numba already imported: its config was read; kernels decorated from now on use the new
        # folder (numba re-reads the environment only when a NUMBA_ variable changes, to this value)
        config.CACHE_DIR = path
    return path


CACHE_DIR = install()

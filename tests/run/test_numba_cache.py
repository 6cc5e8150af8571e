"""A kernel never runs an old copy of a kernel it calls in another file (groundsim/_numba_cache.py).

The defect this guards against, reproduced on main 02f0362 (2026-12-24) in a copy of groundsim/:
``ground_clusters`` (groundsim/layout_eval.py) on agents at x = 0, 1, 10 m with L = 2 m gives 2
clusters; after ``groundsim.metrics._find`` was edited to ``return 0`` (every agent one cluster)
the next process still printed 2 clusters, from layout_eval's cached machine code with the old
``_find`` compiled in; 1 cluster only after deleting the ``.nbi`` files by hand.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

from groundsim import _numba_cache

ROOT = Path(__file__).resolve().parents[2]

CLUSTERS = """
import numpy as np
from groundsim.layout_eval import ground_clusters
labels, sizes = ground_clusters(np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0]]), 2.0)
print("clusters", len(sizes))
"""


def _copy(tmp_path: Path) -> Path:
    tree = tmp_path / "tree"
    shutil.copytree(ROOT / "groundsim", tree / "groundsim", ignore=shutil.ignore_patterns("__pycache__"))
    (tree / "pyproject.toml").write_text("")  # a checkout: the cache goes in tree/.numba_cache
    return tree


def _clusters(tree: Path) -> tuple[int, str]:
    """Run the script in a fresh process on ``tree``; (clusters printed, numba's cache log)."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # this process exported its own
    env.update(PYTHONPATH=str(tree), NUMBA_DEBUG_CACHE="1", XDG_CACHE_HOME=str(tree / "xdg"))
    proc = subprocess.run([sys.executable, "-c", CLUSTERS], cwd=tree, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    counts = [line.split()[1] for line in proc.stdout.splitlines() if line.startswith("clusters ")]
    return int(counts[0]), proc.stdout


def test_editing_a_callee_in_another_file_reaches_its_cached_caller(tmp_path):
    tree = _copy(tmp_path)
    assert _clusters(tree)[0] == 2
    clusters, log = _clusters(tree)
    assert clusters == 2 and "data loaded" in log and "data saved" not in log  # the second process used the cache
    metrics = tree / "groundsim" / "metrics.py"
    text = metrics.read_text()
    assert text.count("\n    return root\n") == 1
    metrics.write_text(text.replace("\n    return root\n", "\n    return 0\n"))  # _find: all one cluster
    assert _clusters(tree)[0] == 1  # main gave 2 here: the caller's cache, with the old _find in it
    assert f"from '{tree}/.numba_cache/survnet-" in log  # in the checkout's own folder, not __pycache__


def test_editing_a_file_no_kernel_uses_keeps_the_cache(tmp_path):
    """The set-up's warm-up stays good across edits of non-kernel code (here the boids model)."""
    tree = _copy(tmp_path)
    assert str(tree / "groundsim" / "boids.py") not in _numba_cache.kernel_sources()  # hence this choice
    _clusters(tree)
    boids = tree / "groundsim" / "boids.py"
    boids.write_text(boids.read_text() + "\n# an edit\n")
    clusters, log = _clusters(tree)
    assert clusters == 2 and "data loaded" in log and "data saved" not in log


def _imported_modules(path: Path) -> set[str]:
    """survnet modules a file imports from, by its syntax tree (names that are submodules included)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in _numba_cache.PACKAGES:
            found.add(node.module)
            found |= {f"{node.module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] in _numba_cache.PACKAGES}
    return found


def test_the_digest_covers_every_kernel_and_what_it_imports():
    """The digest's files, read by a regex at import, against Python's own parse of the tree."""
    sources = {Path(p) for p in _numba_cache.kernel_sources()}
    kernels = {path for package in _numba_cache.PACKAGES for path in (ROOT / package).rglob("*.py")
               if "__pycache__" not in path.parts and any(
                   isinstance(node, ast.Import | ast.ImportFrom) and "numba" in (
                       [a.name.split(".")[0] for a in node.names] if isinstance(node, ast.Import)
                       else [(node.module or "").split(".")[0]])
                   for node in ast.walk(ast.parse(path.read_text())))}
    assert len(kernels) > 10 and kernels <= sources
    for path in sources:
        for module in _imported_modules(path):
            file = _numba_cache._module_file(module)
            assert file is None or Path(file) in sources, (path, module)
    assert os.path.basename(_numba_cache.CACHE_DIR) == "survnet-" + _numba_cache.source_digest()


def test_the_warm_up_removes_only_its_own_older_caches(tmp_path, monkeypatch):
    """Each edit leaves a folder behind; the warm-up removes them, and nothing a user put there."""
    from bridge import warmup  # noqa: PLC0415 - the run machinery, needed by this test only

    base = tmp_path / ".numba_cache"
    current, older, users = base / ("survnet-" + "a" * 16), base / ("survnet-" + "b" * 16), base / "notes"
    for folder in (current, older, users):
        folder.mkdir(parents=True)
        (folder / "x.nbi").write_text("")
    (base / ("survnet-" + "c" * 16)).write_text("a file, not a cache folder")
    monkeypatch.setattr(warmup, "ROOT", tmp_path)
    monkeypatch.setattr(_numba_cache, "CACHE_DIR", str(current))
    assert warmup.prune_old_caches() == [older]
    assert sorted(p.name for p in base.iterdir()) == sorted([current.name, users.name, "survnet-" + "c" * 16])
    assert (current / "x.nbi").exists()
    monkeypatch.setattr(warmup, "ROOT", tmp_path / "elsewhere")  # a user-wide folder: never pruned
    (base / ("survnet-" + "d" * 16)).mkdir()
    assert warmup.prune_old_caches() == []


LOCATIONS = """
import importlib, sys
from numba.core.registry import CPUDispatcher
for module in sys.argv[1:]:
    importlib.import_module(module)
for name, module in sorted(sys.modules.items()):
    if name.split(".")[0] in ("groundsim", "planner", "bridge", "mock_autopilot"):
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher) and value.__module__ == name:
                print("KERNEL", name, value.__name__, value._cache.cache_path)
"""


def test_every_kernel_caches_in_the_digest_folder_whichever_package_is_imported_first(tmp_path):
    """A process whose first survnet import is any kernel module of groundsim, planner or bridge
    (e.g. a benchmark importing planner.ga) caches every kernel it loads in the digest folder."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    for package in ("groundsim", "planner", "bridge"):
        modules = [".".join(Path(p).relative_to(ROOT).with_suffix("").parts) for p in _numba_cache.kernel_sources()
                   if Path(p).relative_to(ROOT).parts[0] == package and not p.endswith("__init__.py")]
        proc = subprocess.run([sys.executable, "-c", LOCATIONS, *modules], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        kernels = [line.split() for line in proc.stdout.splitlines() if line.startswith("KERNEL ")]
        assert len(kernels) >= 3, (package, proc.stdout)
        elsewhere = [k for k in kernels if not k[3].startswith(_numba_cache.CACHE_DIR + os.sep)]
        assert elsewhere == [], package


def test_mock_autopilot_kernels_use_nothing_from_other_files():
    """mock_autopilot imports none of survnet's packages, so a process that imports it alone keeps
    numba's own cache beside the source: safe only while its kernel files compile nothing from
    another mock_autopilot module (else it needs a digest of its own). Module-level imports: a
    kernel can only compile in a module's globals (a function's own import is not one)."""
    kernel_files = [path for path in (ROOT / "mock_autopilot").rglob("*.py") if str(path) in _numba_cache.kernel_sources()
                    and any(isinstance(n, ast.Import | ast.ImportFrom) and "numba" in ast.unparse(n)
                            for n in ast.parse(path.read_text()).body)]
    assert len(kernel_files) >= 2
    for path in kernel_files:
        ours = [ast.unparse(n) for n in ast.parse(path.read_text()).body
                if isinstance(n, ast.Import | ast.ImportFrom) and "mock_autopilot" in ast.unparse(n)]
        assert ours == [], path

"""Benchmark: the first `survnet run` after set-up against the second (issue 23, item 4). Prints, never asserts.

    .venv/bin/python benchmarks/bench_first_run.py [--steps 50]

What a user sees on a fresh clone, without the pip install: the checkout's tracked files are copied
to a temporary folder (no numba cache in it), set-up's warm-up (``python -m bridge.warmup``) runs
there, then ``survnet run scenarios/paper_boids.yaml --engine sitl --steps N`` runs twice from the
copy. For each run: seconds from starting the process to the end of its first step, and its whole
wall time. The copy is imported ahead of the installed checkout (PYTHONPATH; checked), so its own
``.numba_cache/survnet-<digest>`` (groundsim/_numba_cache.py) is the cache that is written and read.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Run inside the child: note the wall clock at the end of the first step (the loop's first metrics
# call), then run the CLI as the `survnet` command does.
_PROBE = """
import os, sys, time
import bridge.run.loop as loop
import groundsim
assert groundsim.__file__.startswith(os.environ["SURVNET_COPY"]), groundsim.__file__
_metrics = loop.step_metrics
def _first(*a, **k):
    out = _metrics(*a, **k)
    if loop.step_metrics is _first:
        print(f"FIRST_STEP {time.time():.6f}", file=sys.stderr, flush=True)
        loop.step_metrics = _metrics
    return out
loop.step_metrics = _first
from bridge.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _clean_env() -> dict:
    """This environment without NUMBA_CACHE_DIR: a survnet process that started this one exports
    its own cache folder, which the copy would then share (groundsim/_numba_cache.py)."""
    return {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}


def copy_checkout(dest: Path) -> None:
    """The tracked files of this checkout as they are now (uncommitted edits included)."""
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True).stdout
    for rel in filter(None, files.decode().split("\0")):
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)


def first_run(copy: Path, out: Path, steps: int) -> tuple[float, float, int]:
    """(s to the end of the first step, whole wall s, kernels compiled) of one `survnet run` from ``copy``."""
    env = {**_clean_env(), "PYTHONPATH": str(copy), "SURVNET_COPY": str(copy), "NUMBA_DEBUG_CACHE": "1"}
    argv = [sys.executable, "-c", _PROBE, "run", "scenarios/paper_boids.yaml", "--engine", "sitl",
            "--steps", str(steps), "--out", str(out), "--quiet", "--set", "sitl.mock_base_port=0"]
    started = time.time()
    proc = subprocess.run(argv, cwd=copy, env=env, capture_output=True, text=True)
    wall = time.time() - started
    if proc.returncode != 0:
        raise SystemExit(f"run failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    lines = proc.stderr.splitlines()
    first = [line for line in lines if line.startswith("FIRST_STEP ")]
    compiled = proc.stdout.count("[cache] data saved")  # numba's cache log is on stdout
    return float(first[0].split()[1]) - started, wall, compiled


def measure(steps: int) -> dict:
    """Copy, warm up, run twice; the figures of both runs and of the warm-up, seconds."""
    with tempfile.TemporaryDirectory(prefix="survnet-first-run-") as tmp:
        copy = Path(tmp) / "survnet"
        copy_checkout(copy)
        env = {**_clean_env(), "PYTHONPATH": str(copy)}
        t = time.time()
        subprocess.run([sys.executable, "-m", "bridge.warmup"], cwd=copy, env=env, check=True,
                       stdout=subprocess.DEVNULL)
        warm = time.time() - t
        first = first_run(copy, Path(tmp) / "r1", steps)
        second = first_run(copy, Path(tmp) / "r2", steps)
    return {"warmup_s": warm, "first": first, "second": second}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=50)
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    r = measure(args.steps)
    (f1, w1, c1), (f2, w2, c2) = r["first"], r["second"]
    print(f"set-up's warm-up: {r['warmup_s']:.1f} s")
    print(f"first run:  first step at {f1:.2f} s, {args.steps} steps in {w1:.2f} s, kernels compiled {c1} "
          "(target: first step <= 3 s)")
    print(f"second run: first step at {f2:.2f} s, {args.steps} steps in {w2:.2f} s, kernels compiled {c2}")
    print(f"first - second: {w1 - w2:+.2f} s (target <= 2 s)")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

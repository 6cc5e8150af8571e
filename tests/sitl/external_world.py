"""A `survnet run --external-planners` world and its `survnet plan` processes, as a user starts
them (tests only): shared by the tests of external planners, whatever the autopilots."""

from __future__ import annotations

import shlex
import subprocess
from pathlib import Path

from tests.sitl.mock_process import SURVNET

ROOT = Path(__file__).resolve().parents[2]
#: The ``--set`` options of every such run (bundled mocks on free ports, a small ground team).
SETS = ("sitl.mock_base_port=0", "ground.n_agents=100", "uav.mobility=multicopter")


def run_args(out, *extra, sets=()) -> list[str]:
    """`survnet run` of 60 steps (seed 3) of the paper's boids scenario into ``out``: :data:`SETS`,
    then ``sets`` (more ``--set`` options), then ``extra`` arguments."""
    args = [SURVNET, "run", "scenarios/paper_boids.yaml", "--engine", "sitl", "--steps", "60", "--seed", "3",
            "--out", str(out), "--no-plots", "--quiet", *extra]
    for s in (*SETS, *sets):
        args += ["--set", s]
    return args


def start_world_and_planners(out, ids: str, sets=()):
    """Start the world (:func:`run_args` with ``--external-planners ids``); start each printed
    `survnet plan` command; returns (world, planners), processes with their stdout piped."""
    world = subprocess.Popen(run_args(out, "--external-planners", ids, sets=sets), stdout=subprocess.PIPE, text=True,
                             cwd=ROOT)
    planners = []
    lines = []
    for line in world.stdout:
        lines.append(line)
        if line.startswith("  survnet plan"):
            argv = shlex.split(line.strip())
            argv[0] = SURVNET
            planners.append(subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                             cwd=ROOT))
            if len(planners) == len(ids.split(",")):
                break
    assert planners, "".join(lines)
    return world, planners

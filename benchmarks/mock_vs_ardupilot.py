"""Benchmark: the same scenario flown against the bundled mock and against ArduCopter SITL, side by side.

Flies the paper's boids scenario with a deterministic planner through the sitl engine: by default
an open-loop velocity schedule (``examples/pattern_planner.py``), which compares the vehicles'
dynamics; ``relay`` or ``static`` compare whole missions (real-time jitter cannot make them diverge
the way the GA's random search would, but ``relay``'s discrete choices amplify centimetre
differences, so its trajectories part after a few steps). The scenario is flown
once against the bundled mocks (lockstep) and once against cold ArduCopter SITLs started by
``--ardupilot`` (real time at ``--speedup``). Prints, per UAV, the RMS and max horizontal position
difference over the mission, the takeoff time (NAV_TAKEOFF to 95% of the altitude) and the landing
time (LAND to disarm) from each tlog, and the run's metrics side by side. Not a test: the SITL runs
in real time on a shared machine, so its figures carry scheduling noise; the load average is printed.

    SURVNET_ARDUPILOT_BIN=/opt/ardupilot/arducopter .venv/bin/python benchmarks/mock_vs_ardupilot.py \\
        [--steps 300] [--planner relay] [--speedup 10] [--seed 1] [--mock-boot ardupilot]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np
from pymavlink import mavutil

from bridge.config import load_scenario
from bridge.run.loop import RunHooks
from bridge.sitl.engine import run_sitl


def flight_times(tlog: Path, sysid: int, altitude_m: float) -> tuple[float, float]:
    """(takeoff s, landing s) from a tlog: NAV_TAKEOFF sent -> altitude >= 95%; LAND set -> disarmed.

    Times are the tlog's timestamps (the engine clock: simulated seconds in lockstep, wall seconds
    times the speed-up against SITL: vehicle seconds both ways). NaN where the event is missing.
    """
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    takeoff_t = reached = land_t = disarm = float("nan")
    while True:
        m = log.recv_match()
        if m is None:
            break
        t, ts = m.get_type(), m._timestamp
        if t == "COMMAND_LONG" and m.command == mavutil.mavlink.MAV_CMD_NAV_TAKEOFF and np.isnan(takeoff_t):
            takeoff_t = ts
        elif t == "COMMAND_LONG" and m.command == mavutil.mavlink.MAV_CMD_DO_SET_MODE and int(m.param2) == 9:
            land_t = ts
        elif t in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED") and m.get_srcSystem() == sysid:
            alt = m.relative_alt / 1000.0 if t == "GLOBAL_POSITION_INT" else -m.z
            if not np.isnan(takeoff_t) and np.isnan(reached) and alt >= 0.95 * altitude_m:
                reached = ts
        elif t == "HEARTBEAT" and m.get_srcSystem() == sysid and m.type == mavutil.mavlink.MAV_TYPE_QUADROTOR:
            if not np.isnan(land_t) and np.isnan(disarm) and not m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                disarm = ts
    return reached - takeoff_t, disarm - land_t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--planner", default="examples.pattern_planner:PatternPlanner",
                    help="relay, static, or a planner class (default: an open-loop velocity schedule, which "
                         "compares the vehicles' dynamics without closed-loop divergence)")
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--binary", default=os.environ.get("SURVNET_ARDUPILOT_BIN", "/opt/ardupilot/arducopter"))
    ap.add_argument("--defaults", default="", help="--defaults for the SITLs (default: survnet's resolution)")
    ap.add_argument("--scenario", default="scenarios/paper_boids.yaml")
    ap.add_argument("--out", default="", help="keep both run folders here (default: a temporary folder)")
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="mock-vs-ap-"))
    common = {"seed": args.seed, "steps": args.steps, "engine": "sitl", "planner.kind": args.planner,
              "uav.mobility": "multicopter", "output.plots": False, "sitl.mock_base_port": 0}
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; cpus={os.cpu_count()}")
    runs = {}
    for name, extra in (("mock", {}),
                        ("ardupilot", {"sitl.ardupilot.binary": args.binary, "sitl.speedup": args.speedup,
                                       "sitl.ardupilot.defaults": args.defaults})):
        sc = load_scenario(args.scenario, {**common, **extra})
        runs[name] = (sc, run_sitl(sc, RunHooks(out_dir=out / name)))
        r = runs[name][1]
        np.savez(out / name / "uav_xy.npz", uav_xy=r.uav_xy, speed_gene=r.uav_speed_gene)
        print(f"{name}: {r.steps_done} steps, partial={r.partial}, wall {r.wall_time_s:.1f} s, "
              f"events={r.extra['events']}")
    (sc, a), (_, b) = runs["mock"], runs["ardupilot"]
    n = min(a.steps_done, b.steps_done)
    diff = np.linalg.norm(a.uav_xy[:n] - b.uav_xy[:n], axis=2)  # (T, U) metres
    print(f"\nplanner={args.planner} seed={args.seed} steps={n} speedup={args.speedup:g} (ArduPilot real time)")
    step_m = {k: np.linalg.norm(np.diff(r.uav_xy[:n], axis=0), axis=2).mean(axis=0) for k, (_, r) in runs.items()}
    print("mean flown distance per step (m), mock: " + " ".join(f"{x:.2f}" for x in step_m["mock"])
          + "; ArduPilot: " + " ".join(f"{x:.2f}" for x in step_m["ardupilot"]))
    print("horizontal difference (m) at steps " + ", ".join(
        f"{t}: {diff[t].max():.1f}" for t in (1, 5, 10, 30, 100) if t < n) + " (max over UAVs)")
    print("| UAV | RMS horizontal diff (m) | max (m) | takeoff mock / AP (s) | landing mock / AP (s) |")
    print("|---|---|---|---|---|")
    for i in range(sc.uav.n_uavs):
        tm = flight_times(out / "mock" / "tlogs" / f"uav{i}.tlog", i + 1, sc.uav.altitude_m)
        ta = flight_times(out / "ardupilot" / "tlogs" / f"uav{i}.tlog", i + 1, sc.uav.altitude_m)
        print(f"| {i} | {np.sqrt(np.mean(diff[:, i] ** 2)):.2f} | {diff[:, i].max():.2f} | "
              f"{tm[0]:.1f} / {ta[0]:.1f} | {tm[1]:.1f} / {ta[1]:.1f} |")
    print("\n| metric | mock | ArduPilot |\n|---|---|---|")
    for label, f in (("mean components", lambda r: r.components[:n].mean()),
                     ("mean largest", lambda r: r.largest[:n].mean()),
                     ("mean coverage", lambda r: r.coverage[:n].mean())):
        print(f"| {label} | {f(a):.2f} | {f(b):.2f} |")
    print(f"\nload average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; run folders in {out}")


if __name__ == "__main__":
    main()

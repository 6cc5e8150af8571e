"""Benchmark: the battery and its failsafe, real PX4 v1.15.2 SITL (SIH quad) beside the PX4-profile mock.

One pymavlink probe (benchmarks/mock_vs_px4.py's, same ports and process handling) against both:
SYS_STATUS and BATTERY_STATUS disarmed, in a hover at PX4's default takeoff altitude (30 s: the
SITL battery simulator drains 1/SIM_BAT_DRAIN a second to SIM_BAT_MIN_PCT), then with
SIM_BAT_MIN_PCT 1, BAT_LOW_THR 0.5 and BAT_CRIT_THR 0.25 set by PARAM_SET the battery failsafe as
COM_LOW_BAT_ACT 2 (SITL's default: Land) flies it: the texts, Hold, Land, landed, disarmed (and 6 s
more), each in vehicle seconds after arming. Prints a Markdown table (and JSON with ``--json``).

    SURVNET_PX4_BIN=/opt/px4/bin/px4 .venv/bin/python benchmarks/battery_vs_px4.py [--instance 6]
        [--only px4|mock] [--json FILE]

Not a test: PX4 runs in real time on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as m

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from mock_vs_px4 import AUTO, LOITER, Probe, run_mock, run_px4  # noqa: E402

LAND = 6


def param_set(pr: Probe, name: str, value: float) -> float | None:
    """PARAM_SET (REAL32 or INT32 as PX4 declares it: sent as the type it echoes) and its PARAM_VALUE."""
    for ptype in (m.MAV_PARAM_TYPE_REAL32, m.MAV_PARAM_TYPE_INT32):
        pr.last.pop("PARAM_VALUE", None)
        pr.send(m.MAVLink_param_set_message(pr.sysid, 1, name.encode(), float(value), ptype))
        end = pr.vt + 1.5
        while pr.vt < end:
            pr.wait(0.05)
            pv = pr.last.get("PARAM_VALUE")
            if pv is not None and pv.param_id == name:
                return pv.param_value
    return None


def reading(pr: Probe) -> str:
    s, b = pr.last.get("SYS_STATUS"), pr.last.get("BATTERY_STATUS")
    sys_part = "-" if s is None else f"{s.voltage_battery / 1000:.2f} V, {s.current_battery} cA, {s.battery_remaining} %"
    bat_part = "-" if b is None else (f"{b.voltages[0] / 1000:.2f} V, {b.current_battery} cA, {b.current_consumed} mAh, "
                                      f"{b.battery_remaining} %, state {b.charge_state}, {b.time_remaining} s")
    return f"SYS {sys_part}; BATT {bat_part}"


def script(pr: Probe) -> dict[str, object]:
    R: dict[str, object] = {}
    pr.connect()
    pr.wait(3.0)
    R["disarmed"] = reading(pr)
    t_arm = None
    while pr.vt < 90:
        if pr.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0:
            t_arm = pr.vt
            break
        pr.wait(1.0)
    if t_arm is None:
        R["arm"] = "never accepted"
        return R
    pr.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    pr.until(lambda: pr.mode() == (AUTO, LOITER) and pr.alt() > 2.0, 30.0)
    for at in (10.0, 20.0, 40.0):
        pr.wait(max(t_arm + at - pr.vt, 0.1))
        R[f"armed {at:g} s (hover)"] = reading(pr)
    n_texts = len(pr.texts)
    t_set = pr.vt
    R["PARAM_SET SIM_BAT_MIN_PCT 1, BAT_LOW_THR 0.5, BAT_CRIT_THR 0.25 (echo)"] = ", ".join(
        str(param_set(pr, k, v)) for k, v in (("SIM_BAT_MIN_PCT", 1), ("BAT_LOW_THR", 0.5), ("BAT_CRIT_THR", 0.25)))
    R["params set at (s after arming)"] = round(t_set - t_arm, 1)
    t_land = pr.until(lambda: pr.mode() == (AUTO, LAND) or not pr.armed(), 150.0)
    R["at AUTO.LAND"] = reading(pr)
    t_disarm = pr.until(lambda: not pr.armed(), 90.0)
    pr.wait(6.0)
    R["6 s after disarming"] = reading(pr)
    R["texts (s after arming)"] = "; ".join(f"{t - t_arm:.1f} {x.strip()}" for t, x in pr.texts[n_texts:])
    R["AUTO.LAND / disarmed (s after arming)"] = " / ".join(
        "-" if x is None else f"{x - t_arm:.1f}" for x in (t_land, t_disarm))
    return R


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instance", type=int, default=6)
    ap.add_argument("--only", choices=("px4", "mock"))
    ap.add_argument("--json")
    args = ap.parse_args()
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    log(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; cpus={os.cpu_count()}")
    results: dict[str, dict] = {}
    if args.only != "mock":
        binary = os.environ.get("SURVNET_PX4_BIN", "")
        if not (binary and os.access(binary, os.X_OK)):
            print("error: set SURVNET_PX4_BIN to a PX4 SITL binary (or --only mock)", file=sys.stderr)
            return 2
        results["PX4 v1.15.2 SIH"] = run_px4(binary, args.instance, 1.0, log, script)
    if args.only != "px4":
        results["mock (px4 profile)"] = run_mock(args.instance, 1.0, log, script)
    names = list(results)
    keys = list(dict.fromkeys(k for r in results.values() for k in r))
    print("| probe | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for k in keys:
        print(f"| {k} | " + " | ".join(str(results[n].get(k, "-")) for n in names) + " |")
    log(f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())

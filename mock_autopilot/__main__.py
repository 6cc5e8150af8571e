"""Command line: ``python -m mock_autopilot [options]`` (also ``survnet mock ...``).

Composition root: parses arguments, builds a MockFleet, prints one line per instance with
its endpoints, and serves until interrupted (real time) or until a controller sends
``quit`` on the lockstep port.
"""

from __future__ import annotations

import argparse
import signal
import sys

from mock_autopilot.fleet import DEFAULT_HOME, FleetError, MockFleet
from mock_autopilot.transport import TransportError


def _home(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) not in (3, 4):
        raise argparse.ArgumentTypeError("--home wants LAT,LON,ALT (degrees, degrees, m AMSL)")
    try:
        lat, lon, alt = (float(p) for p in parts[:3])
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--home: {exc}") from exc
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise argparse.ArgumentTypeError("--home latitude/longitude out of range")
    return lat, lon, alt


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError("--set wants NAME=VALUE")
    try:
        return name.strip().upper(), float(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--set {name}: {exc}") from exc


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="mock_autopilot",
        description="MAVLink multicopter(s) that fly like ArduCopter 4.7 in GUIDED.")
    ap.add_argument("--instances", "-n", type=int, default=1, help="number of vehicles")
    ap.add_argument("--base-port", type=int, default=5760,
                    help="SERIAL0 of instance i listens on base+10*i, SERIAL1/2 on +2/+3 "
                         "(0 = any free port)")
    ap.add_argument("--out", action="append", default=[], metavar="udp:HOST:PORT",
                    help="extra UDP output per instance (repeatable)")
    ap.add_argument("--speedup", type=float, default=1.0, help="simulated/wall time ratio")
    ap.add_argument("--home", type=_home, default=DEFAULT_HOME, metavar="LAT,LON,ALT")
    ap.add_argument("--params", metavar="FILE", help="parameter file, loaded and saved")
    ap.add_argument("--set", type=_param, action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter for every instance (repeatable)")
    ap.add_argument("--lockstep-port", type=int, metavar="P",
                    help="lockstep: time advances only on 'step S' lines on this TCP port")
    ap.add_argument("--host", default="127.0.0.1", help="address to listen on")
    ap.add_argument("--boot", choices=("fast", "ardupilot"), default="fast",
                    help="boot profile: fast (EKF at 2 s, for sweeps) or ardupilot (ArduCopter "
                         "SITL's measured boot: EKF origin ~20 s, GUIDED armable ~42 s, mode "
                         "switch read 0.2 s after \"ArduPilot Ready\")")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the mock; returns a process exit code (0 ok, 2 bad arguments or ports)."""
    ap = build_parser()
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.instances < 1 or args.instances > 250:
        print("mock_autopilot: --instances must be 1..250", file=sys.stderr)
        return 2
    lockstep = args.lockstep_port is not None
    try:
        fleet = MockFleet(args.instances, base_port=args.base_port, lockstep=lockstep,
                          speedup=args.speedup, home=args.home, params_file=args.params,
                          outs=args.out, param_overrides=dict(args.set), host=args.host,
                          boot=args.boot)
        fleet.start(lockstep_port=args.lockstep_port, background=False)
    except (FleetError, TransportError, ValueError) as exc:
        print(f"mock_autopilot: {exc}", file=sys.stderr)
        return 2
    for line in fleet.describe():
        print(line, flush=True)
    if fleet.control is not None:
        print(f"lockstep control: tcp:{fleet.control.host}:{fleet.control.port}", flush=True)

    def stop(*_a) -> None:
        fleet._running = False

    signal.signal(signal.SIGTERM, stop)
    try:
        fleet.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        fleet.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

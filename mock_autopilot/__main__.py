"""Command line: ``python -m mock_autopilot [options]`` (also ``survnet mock ...``).

Composition root: parses arguments, builds a MockFleet, prints one line per instance with
its endpoints, and serves until interrupted (real time) or until a controller sends
``quit`` on the lockstep port. Every bad option or unusable port is reported as
``PROG: error: MESSAGE`` on stderr with exit code 2 (no traceback).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys

from mock_autopilot.fleet import DEFAULT_HOME, FleetError, MockFleet
from mock_autopilot.params import SPEC_BY_NAME
from mock_autopilot.px4.params import TABLE as PX4_TABLE
from mock_autopilot.transport import TransportError

_FIRMWARES = ("ardupilot", "px4")

#: Options whose value may start with "-" (a southern latitude): argparse would take
#: "--home -35.3,149.1,584" for two options, so such values are glued on as "--home=VALUE".
_NEGATIVE_VALUE_OPTIONS = ("--home",)


def _home(text: str) -> tuple[float, float, float]:
    """LAT,LON,ALT[,HEADING] (degrees, degrees, m AMSL, degrees; the heading is accepted as
    SITL's --home takes it and not used)."""
    parts = text.split(",")
    if len(parts) not in (3, 4):
        raise argparse.ArgumentTypeError(f"--home wants LAT,LON,ALT[,HEADING], got {text!r}")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--home {text!r}: not numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"--home {text!r}: values must be finite")
    lat, lon, alt = values[:3]
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise argparse.ArgumentTypeError(f"--home {text!r}: latitude/longitude out of range")
    if not -1000.0 <= alt <= 20000.0:
        raise argparse.ArgumentTypeError(f"--home {text!r}: altitude {alt:g} m out of range")
    if len(values) == 4 and not -360.0 <= values[3] <= 360.0:
        raise argparse.ArgumentTypeError(f"--home {text!r}: heading out of range")
    return lat, lon, alt


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    name = name.strip().upper()
    if not sep:
        raise argparse.ArgumentTypeError(f"--set wants NAME=VALUE, got {text!r}")
    if name not in SPEC_BY_NAME and name not in PX4_TABLE.by_name:
        raise argparse.ArgumentTypeError(f"--set {name}: no such parameter")
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--set {name}: {value!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"--set {name}: value must be finite")
    return name, v


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port {port} is not in 0..65535")
    return port


def _firmware(text: str) -> list[str]:
    names = [x.strip().lower() for x in text.split(",")]
    bad = [x for x in names if x not in _FIRMWARES]
    if bad:
        raise argparse.ArgumentTypeError(f"--firmware {bad[0]!r}: not one of {', '.join(_FIRMWARES)}")
    return names


def build_parser(prog: str = "mock_autopilot") -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=prog,
        description="MAVLink multicopter(s) that fly like ArduCopter 4.7 SITL (GUIDED, AUTO missions) "
                    "or, with --firmware px4, like PX4 v1.15.2 SIH (OFFBOARD, over UDP).")
    ap.add_argument("--instances", "-n", type=int, help="number of vehicles (1..250; default 1, or "
                                                        "as many as --firmware names)")
    ap.add_argument("--firmware", type=_firmware, default=["ardupilot"], metavar="NAME[,NAME...]",
                    help="ardupilot (default) or px4, or one name per instance (a mixed fleet); "
                         "instance i of either kind has sysid i+1")
    ap.add_argument("--base-port", type=_port, default=5760,
                    help="ArduPilot: SERIAL0 of instance i listens on base+10*i, SERIAL1/2 on "
                         "+2/+3; PX4 instances use PX4 SITL's ports (offboard link on 14580+i "
                         "sending to 14540+i, GCS link on 18570+i sending to 14550); 0 = any "
                         "free port for both (a PX4 link then answers whoever sends to it first)")
    ap.add_argument("--out", action="append", default=[], metavar="udp:HOST:PORT",
                    help="extra UDP output per instance (repeatable); only that peer is heard")
    ap.add_argument("--speedup", type=float, default=1.0, help="simulated/wall time ratio")
    ap.add_argument("--home", type=_home, default=DEFAULT_HOME, metavar="LAT,LON,ALT[,HDG]")
    ap.add_argument("--params", metavar="FILE",
                    help="parameter file (NAME VALUE lines), loaded and saved; an existing "
                         "file that is not a parameter file is refused")
    ap.add_argument("--set", type=_param, action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter for every instance (repeatable)")
    ap.add_argument("--lockstep-port", type=_port, metavar="P",
                    help="lockstep: time advances only on 'step S' lines on this TCP port")
    ap.add_argument("--host", default="127.0.0.1", help="address to listen on")
    ap.add_argument("--boot", choices=("fast", "ardupilot", "px4"),
                    help="boot profile: fast (EKF at 2 s, for sweeps; ArduPilot's default) or "
                         "ardupilot (ArduCopter SITL's measured boot: EKF origin ~20 s, GUIDED "
                         "armable ~42 s, mode switch read 0.2 s after \"ArduPilot Ready\") or px4 "
                         "(PX4 SIH's measured boot, PX4's default: arming refused for ~35 s)")
    return ap


def _glue_negative_values(argv: list[str]) -> list[str]:
    out: list[str] = []
    it = iter(range(len(argv)))
    for i in it:
        if argv[i] in _NEGATIVE_VALUE_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{argv[i]}={argv[i + 1]}")
            next(it, None)
        else:
            out.append(argv[i])
    return out


def _default_prog() -> str:
    """"survnet" when run as the survnet console script, else "mock_autopilot"."""
    return "survnet" if os.path.basename(sys.argv[0] or "") == "survnet" else "mock_autopilot"


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    """Run the mock; returns a process exit code (0 ok, 2 bad arguments or ports).

    ``prog`` names the program in error messages (``survnet mock`` passes "survnet").
    """
    ap = build_parser(prog or _default_prog())
    argv = _glue_negative_values(list(sys.argv[1:] if argv is None else argv))
    try:
        args = ap.parse_args(argv)
        firmware = args.firmware
        if args.instances is None:
            args.instances = len(firmware)
        elif len(firmware) == 1:
            firmware = firmware * args.instances
        if not 1 <= args.instances <= 250:
            ap.error("--instances must be 1..250")
        if len(firmware) != args.instances:
            ap.error(f"--firmware names {len(firmware)} instance(s), --instances says {args.instances}")
        if args.out and "ardupilot" not in firmware:
            ap.error("--out adds outputs to ArduPilot instances; PX4 instances have their own UDP links")
        lockstep = args.lockstep_port is not None
        try:
            fleet = MockFleet(args.instances, base_port=args.base_port, lockstep=lockstep,
                              speedup=args.speedup, home=args.home, params_file=args.params,
                              outs=args.out, param_overrides=dict(args.set), host=args.host,
                              boot=args.boot, firmware=firmware)
            fleet.start(lockstep_port=args.lockstep_port, background=False)
        except (FleetError, TransportError, OSError, ValueError) as exc:
            ap.error(str(exc))
    except SystemExit as exc:       # argparse's error()/--help: message already printed
        return int(exc.code or 0)
    for line in fleet.describe():
        print(line, flush=True)
    if fleet.control is not None:
        print(f"lockstep control: tcp:{fleet.control.host}:{fleet.control.port}", flush=True)

    def stop(*_a) -> None:
        fleet.stop()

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

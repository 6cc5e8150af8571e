"""Where a sitl run's autopilots come from: the bundled mocks, autopilots given by URL, or SITLs survnet starts.

Each source gives the run one link URL per UAV, its clock, how time passes, and what it stops at
the end; the run (bridge/sitl/engine.py) never asks which one it has:

- :class:`BundledMocks`: :class:`mock_autopilot.fleet.MockFleet` in lockstep, each UAV with its
  ``sitl.firmware`` profile; the engine is the fleet's only clock, and the truth is the fleet's state;
- :class:`ExternalAutopilots`: ``sitl.autopilots`` URLs, flown in real time (wall clock x ``sitl.speedup``);
- :class:`LaunchedSitl`: one ArduCopter (``--ardupilot``) or PX4 (``--px4``) SITL per UAV by its
  firmware, started cold here, flown in real time, stopped at the end.
"""

from __future__ import annotations

import shlex
import tempfile
import time
from pathlib import Path

import numpy as np

from bridge.models import wire
from bridge.models.operations import fleet_size, has_wind
from bridge.models.relief_fleet import relief_params
from bridge.run.geometry import autopilot_homes
from bridge.run.loop import RunRefused
from bridge.sitl import ardupilot, px4
from bridge.sitl.ardupilot import ArduPilotFleet, resolve_defaults
from bridge.sitl.px4 import Px4Fleet
from mock_autopilot.fleet import MockFleet
from mock_autopilot.geodesy import GeoOrigin
from mock_autopilot.px4.link import Px4Ports


class BundledMocks:
    """The bundled mocks, stepped by the engine (lockstep).

    One origin for the whole fleet (the field's south-west corner), so NED = field x/y; each UAV
    starts at its start corner. PX4-profile mocks take free ports (a client's first datagram makes
    it their partner), so runs side by side never share them.
    """

    lockstep = True

    def __init__(self, scenario, origin: GeoOrigin, start_xy: np.ndarray) -> None:
        s, n = scenario.sitl, fleet_size(scenario)
        firmwares = s.firmwares(n)
        boot = "fast" if s.mock_boot == "fast" else ("ardupilot" if set(firmwares) <= {"ardupilot"} else "measured")
        self.fleet = MockFleet(n, base_port=s.mock_base_port, lockstep=True,
                               home=(origin.lat_deg, origin.lon_deg, origin.alt_m),
                               start_ned_m=np.column_stack([start_xy, np.zeros(n)]), boot=boot,
                               firmware=firmwares, px4_ports=Px4Ports.free(),
                               param_overrides=operation_params(scenario) if "ardupilot" in firmwares else {})
        self.base_port = s.mock_base_port

    def start(self) -> list[str]:
        """Open the mocks' sockets; one link URL per UAV."""
        try:
            self.fleet.start()
        except OSError as exc:  # mock_autopilot.transport.TransportError: a port taken by another run
            raise RunRefused(f"the bundled mocks cannot start: {exc}; another run may use these ports "
                             f"(sitl.mock_base_port={self.base_port}): --set sitl.mock_base_port=0 "
                             "takes free ones") from None
        return [str(e["url"] if e.get("firmware") == "px4" else e["serial0"]) for e in self.fleet.endpoints()]

    def now(self) -> float:
        """The fleet's simulated time (s)."""
        return self.fleet.sim_time_s

    def advance(self, seconds: float) -> None:
        """Simulate ``seconds`` (every byte received handled first)."""
        self.fleet.advance(seconds)

    def truth_xy(self) -> np.ndarray:
        """``(U, 2)`` positions as the autopilots report them (float32 of the fleet state)."""
        return wire.f32(self.fleet.state.position_ned_m[:, :2])

    def kill(self, uav: int) -> None:
        """Only launched SITLs have processes to kill (a fault drill)."""
        raise ValueError("Faults.kill_autopilot needs SITLs started by survnet (--ardupilot / --px4)")

    def close(self) -> list[str]:
        """Close the fleet; nothing to report."""
        self.fleet.close()
        return []


class _RealTime:
    """Autopilots on their own clocks: the engine's clock is wall time x ``sitl.speedup``."""

    lockstep = False

    def __init__(self, speedup: float) -> None:
        self.speedup = speedup
        self._wall0 = time.monotonic()

    def now(self) -> float:
        """Seconds since the autopilots started, at their nominal speed-up."""
        return (time.monotonic() - self._wall0) * self.speedup

    def truth_xy(self) -> None:
        """No truth beyond their telemetry (the run keeps each UAV's last fix)."""
        return None

    def kill(self, uav: int) -> None:
        """Only launched SITLs have processes to kill (a fault drill)."""
        raise ValueError("Faults.kill_autopilot needs SITLs started by survnet (--ardupilot / --px4)")

    def close(self) -> list[str]:
        return []


class ExternalAutopilots(_RealTime):
    """``sitl.autopilots``: one URL per UAV, any firmware (told apart by its HEARTBEAT)."""

    def __init__(self, scenario) -> None:
        super().__init__(scenario.sitl.speedup)
        self.urls = list(scenario.sitl.autopilots)
        if len(self.urls) != fleet_size(scenario):
            raise ValueError(f"sitl.autopilots: {len(self.urls)} URLs for {fleet_size(scenario)} UAVs")

    def start(self) -> list[str]:
        self._wall0 = time.monotonic()
        return self.urls


class LaunchedSitl(_RealTime):
    """One SITL per UAV by its firmware (``sitl.firmware``), each at its start corner, in
    ``out_dir/ardupilot/uav<i>`` or ``out_dir/px4/uav<i>``.

    Args:
        events: the run's event log (start-up retries and instances that died are added).
    """

    def __init__(self, scenario, out_dir: Path | None, events: list[str]) -> None:
        super().__init__(scenario.sitl.speedup)
        s, n = scenario.sitl, fleet_size(scenario)
        self.events = events
        root = out_dir if out_dir is not None else Path(tempfile.mkdtemp(prefix="survnet-sitl-"))
        homes = autopilot_homes(scenario)
        firmwares = s.firmwares(n)
        self.fleets: list = []
        self._uavs: list[list[int]] = []
        ap = [i for i in range(n) if firmwares[i] == "ardupilot"]
        if ap:
            a = s.ardupilot
            self.fleets.append(ArduPilotFleet(a.binary, [homes[i] for i in ap], s.speedup, root / "ardupilot",
                                              with_operation(scenario, resolve_defaults(a.binary, a.defaults), root),
                                              a.base_port, a.start_retries,
                                              a.start_timeout_s, uavs=ap))
            self._uavs.append(ap)
        px = [i for i in range(n) if firmwares[i] == "px4"]
        if px:
            p = s.px4
            corners = [tuple(float(x) for x in homes[i].split(",")[:3]) for i in px]
            self.fleets.append(Px4Fleet(p.binary, px, corners, s.speedup, root / "px4", p.start_retries,
                                        p.start_timeout_s))
            self._uavs.append(px)
        self.n = n

    def start(self) -> list[str]:
        """Start every SITL cold; the engine's clock starts with them."""
        urls: list[str] = [""] * self.n
        try:
            for fleet, uavs in zip(self.fleets, self._uavs):
                got = fleet.start()
                for i, url in (got.items() if isinstance(got, dict) else zip(uavs, got)):
                    urls[i] = url
        finally:
            for fleet in self.fleets:
                self.events.extend(fleet.events)
        self._wall0 = time.monotonic()
        return urls

    def kill(self, uav: int) -> None:
        """SIGKILL UAV ``uav``'s SITL process (a fault drill: the vehicle vanishes mid-run)."""
        for fleet in self.fleets:
            for u, inst in zip(fleet.uavs, fleet.instances):
                if u == uav and inst is not None and inst.proc.poll() is None:
                    inst.proc.kill()

    def close(self) -> list[str]:
        """Stop every SITL; one line for each that had died."""
        died = [line for fleet in self.fleets for line in fleet.died()]
        for fleet in self.fleets:
            fleet.stop()
        return died


def operation_params(scenario) -> dict[str, float]:
    """An operation's ArduPilot parameters (issue 22): the pack ``uav.endurance_min`` hovers for
    (BATT_CAPACITY, mAh: what the battery monitor's remaining % and the relief read against) and
    the wind (SIM_WIND_SPD m/s, SIM_WIND_DIR deg it blows from, SIM_WIND_TURB m/s of turbulence),
    as SITL's simulation takes them.
    PX4's are set over MAVLink at start-up (:func:`bridge.models.operations.px4_params`): PX4
    SITL reads no defaults file."""
    out: dict[str, float] = {}
    if scenario.uav.endurance_min is not None:
        out["BATT_CAPACITY"] = float(round(relief_params(scenario).capacity_mah))
    if has_wind(scenario):
        out["SIM_WIND_SPD"], out["SIM_WIND_DIR"] = scenario.world.wind_m_s, scenario.world.wind_dir_deg
        out["SIM_WIND_TURB"] = scenario.world.wind_turb_m_s
    return out


def with_operation(scenario, defaults: Path, root: Path) -> Path | str:
    """ArduCopter SITL's ``--defaults``: ``defaults``, then (comma-separated, as SITL reads a list) a
    file of :func:`operation_params` in ``root/ardupilot`` when the scenario has any."""
    params = operation_params(scenario)
    if not params:
        return defaults
    path = root / "ardupilot" / "operation.parm"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("# survnet's operation (issue 22): the pack and the wind\n"
                    + "".join(f"{k} {v:g}\n" for k, v in params.items()))
    return f"{defaults},{path}"


def autopilot_source(scenario, origin: GeoOrigin, start_xy: np.ndarray, out_dir: Path | None,
                     events: list[str]):
    """The source a scenario names: launched SITLs, URLs, or the bundled mocks."""
    s = scenario.sitl
    if s.launched:
        return LaunchedSitl(scenario, out_dir, events)
    if s.autopilots:
        return ExternalAutopilots(scenario)
    return BundledMocks(scenario, origin, start_xy)


def by_hand(scenario) -> list[str]:
    """``--print-homes``: a runnable command line per UAV by its firmware (own folder, at its start
    corner, at ``sitl.speedup``), then the ``--autopilot`` value that flies them."""
    a, s, n = scenario.sitl.ardupilot, scenario.sitl, scenario.uav.n_uavs
    firmwares, homes = s.firmwares(n), autopilot_homes(scenario)
    binary = a.binary or "arducopter"
    defaults = resolve_defaults(binary, a.defaults) if a.binary else resolve_defaults("", a.defaults)
    base = a.base_port or 5760
    lines = [f"# {n} SITLs at the UAVs' start corners, each in its own folder (ArduCopter: SERIAL0 on tcp "
             f"127.0.0.1:{base}+10i; PX4: sends to udp 14540+i); then run with --autopilot and --set "
             f"sitl.speedup={s.speedup:g}"]
    urls = []
    for i, home in enumerate(homes):
        if firmwares[i] == "px4":
            env = px4.environment(tuple(float(x) for x in home.split(",")[:3]), s.speedup)
            cmd = px4.command_line(s.px4.binary, i) if s.px4.binary else ["px4", "-i", str(i), "-d", "BUILD/etc"]
            lines.append(f"mkdir -p sitl{i} && (cd sitl{i} && {' '.join(f'{k}={v}' for k, v in env.items())} "
                         f"exec {shlex.join(cmd)} > px4.log 2>&1) &")
            urls.append(px4.offboard_url(i))
        else:
            cmd = ardupilot.command_line(binary, i, i + 1, home, s.speedup, defaults,
                                         a.base_port + 10 * i if a.base_port else None)
            lines.append(f"mkdir -p sitl{i} && (cd sitl{i} && exec {shlex.join(cmd)} > arducopter.log 2>&1) &")
            urls.append(f"tcp:127.0.0.1:{base + 10 * i}")
    return lines + [f"# --autopilot {','.join(urls)}"]

"""Planners in other processes (``survnet plan``): the world's side and the planner's side.

A planner running alone, as on a companion computer, has exactly the links a hosted
:class:`~bridge.sitl.node.PlannerNode` has: its autopilot, the ground-telemetry source and the radio
hub. In lockstep the world is the only clock, so it tells an external planner when its turn has come
and waits for the answer before it lets time pass. The handshake rides on the ground link as
NAMED_VALUE_INT messages (standard MAVLink 2; ``time_boot_ms`` = the world clock in ms):

world (sysid 250) -> planner: ``prepare`` / ``land`` (start the GCS sequence / the landing and do
its first round), ``tick`` (the fleet advanced: one more round), ``view`` / ``decide`` (mission
step ``value``: build the view and broadcast / decide and send the setpoint), ``resend`` (re-send
the setpoint between setpoint periods), ``end`` (the mission is over: close and exit).

planner (sysid i+1) -> world: the same message echoed (name, value, time) when the round is done,
``done`` when its prepare/land task finished in this round, ``failed`` when it raised, ``bye`` when
it leaves (SIGTERM/Ctrl-C), ``plan_err`` when its planner raised or returned a decision no vehicle
may fly (it lands its own vehicle; the world's run fails, as with a hosted planner), ``cfg`` once
at connection (a digest of the scenario + seed it runs, so
a planner started with other settings is refused with a clear error), and before each ``decide``
answer ``gene_hi``/``gene_lo``: the float64 bits of its decision's first gene (the speed gene that
metrics.csv records per UAV; a planner's private state, reported exactly so the file is the same).

Each external planner does at every sync point exactly what a hosted node does at the same point,
on the same fleet state, so a run with external planners is the same run as an all-hosted one.
A planner silent for ``sitl.external_step_timeout_s`` (wall) is handled like the "planner killed"
fault: its links are closed, its UAV holds its last velocity for GUID_TIMEOUT and then stops; a
planner for that UAV that connects again later is adopted (it finds its vehicle flying and resumes).

Ordering argument (same as the hosted engine's): every sync is sent after the fleet has flushed its
telemetry, and a planner answers after it has sent its setpoint on the autopilot link; on one host
a TCP send reaches the peer's receive buffer before ``send`` returns, so what one side wrote before
its sync/answer is readable by the other when the sync/answer arrives. Across hosts this does not
hold; run external planners in lockstep on the world's machine (or use real time, not supported
here yet).
"""

from __future__ import annotations

import json
import select
import struct
import time
import zlib
from dataclasses import asdict
from typing import Callable

from bridge.run.core import PlannerCore, PlannerError, build_planner
from bridge.run.geometry import geodetic_origin, mission_geometry
from bridge.run.loop import RunRefused
from bridge.run.streams import spawn_streams
from bridge.sitl.mavlink import codec, signing
from bridge.sitl.mavlink.link import LinkClosed, LinkError, connect
from bridge.sitl.mavlink.tlog import TlogWriter
from bridge.sitl.node import NodeConfig, join_world
from bridge.sitl.vehicle.client import VehicleClient, advance_task
from bridge.sitl.vehicle.connection import ClientConfig
from bridge.sitl.vehicle.errors import VehicleError
from bridge.sitl.vehicle.firmware import FlightMode

_ANSWERS = (codec.SYNC_DONE,)
_LEAVING = (codec.SYNC_FAILED, codec.SYNC_BYE)
_GENE = ("gene_hi", "gene_lo")


def _float_to_bits(x: float) -> tuple[int, int]:
    """float64 -> (high, low) 32-bit halves as signed int32 (NAMED_VALUE_INT values)."""
    (u,) = struct.unpack("<Q", struct.pack("<d", float(x)))
    return _s32(u >> 32), _s32(u & 0xFFFFFFFF)


def _bits_to_float(hi: int, lo: int) -> float:
    return struct.unpack("<d", struct.pack("<Q", ((hi & 0xFFFFFFFF) << 32) | (lo & 0xFFFFFFFF)))[0]


def _s32(u: int) -> int:
    return u - (1 << 32) if u >= 1 << 31 else u


class ExternalPlannerError(RunRefused):
    """External planners did not come, or came with another scenario/seed."""


def config_digest(scenario, uav: int) -> int:
    """A 31-bit digest of what planner ``uav`` depends on (seed, geometry, planner, sitl link settings)."""
    sc = scenario
    s = asdict(sc.sitl)
    for k in ("external_planners", "external_timeout_s", "external_step_timeout_s", "ground_port", "radio_port",
              "mock_base_port", "autopilots", "land_at_end", "ground_telemetry", "radio",
              "signing"):  # the key file's path may differ per host; a different key cannot connect at all
        s.pop(k, None)
    key = {"seed": sc.seed, "dt": sc.dt_s, "field": sc.field_size_m, "uav": asdict(sc.uav), "uav_id": uav,
           "planner": asdict(sc.planner), "sitl": s}
    return zlib.crc32(json.dumps(key, sort_keys=True, default=str).encode()) & 0x7FFFFFFF


class RemotePlanners:
    """The world's handle on its external planners (sync, wait, declare dead, adopt again).

    Args:
        ids: UAVs planned outside.
        ground: the :class:`~bridge.sitl.ground_station.GroundStation` (carries the handshake).
        radio: the :class:`~bridge.sitl.radio_hub.RadioHub` (an external planner must be on it too).
        clock_ms: the world clock in ms (sync ``time_boot_ms``).
        step_timeout_s: wall seconds an answer may take before the planner counts as killed.
        events: the run's event log (appended to).
    """

    def __init__(self, ids: list[int], ground, radio, clock_ms: Callable[[], int], step_timeout_s: float,
                 events: list[str]) -> None:
        self.ids = list(ids)
        self.ground = ground
        self.radio = radio
        self.clock_ms = clock_ms
        self.step_timeout_s = step_timeout_s
        self.events = events
        self.live: set[int] = set()
        self.dead: set[int] = set()
        self.step = -1  # for event messages
        self.genes: dict[int, float] = {}  # uav -> speed gene of its last decision (as reported)
        self._gene_bits: dict[int, dict[str, int]] = {}
        self.sync_n = 0  # the last prepare/land/tick sync's number

    # -- connection ----------------------------------------------------------------------------
    def connected(self, i: int) -> bool:
        """Planner ``i`` is on both the ground and the radio links."""
        return i in self.ground.links and i in self.radio.links

    def _digest_of(self, i: int) -> int | None:
        for m in self.ground.replies.get(i, []):
            if codec.sync_name(m) == codec.SYNC_CFG:
                return int(m.value)
        return None

    def wait_connected(self, ids: list[int], timeout_s: float, expected: dict[int, int]) -> None:
        """Wait (wall ``timeout_s``) until every planner in ``ids`` is on both links and said its digest.

        Raises:
            ExternalPlannerError: one never came, or runs another scenario/seed.
        """
        deadline = time.monotonic() + timeout_s
        waiting = list(ids)
        while waiting:
            self.ground.service()
            self.radio.service()
            for i in list(waiting):
                if not self.connected(i):
                    continue
                d = self._digest_of(i)
                if d is None:
                    continue
                if d != expected[i]:
                    raise ExternalPlannerError(
                        f"the external planner of UAV {i} runs another scenario, seed or set of overrides "
                        f"(config digest {d} != {expected[i]}); start it with the command printed above")
                self.ground.replies[i] = [m for m in self.ground.replies[i] if codec.sync_name(m) != codec.SYNC_CFG]
                waiting.remove(i)
                self.live.add(i)
                self.dead.discard(i)
            if waiting and time.monotonic() > deadline:
                raise ExternalPlannerError(
                    f"external planners for UAV(s) {waiting} did not connect within {timeout_s:g} s "
                    f"(sitl.external_timeout_s / --external-timeout); start them with the commands printed above")
            if waiting:
                time.sleep(0.01)

    def rejoining(self) -> list[int]:
        """Dead planners' UAVs whose planner connected again (both links, digest said)."""
        out = []
        if not self.dead:
            return out
        self.ground.service()
        self.radio.service()
        for i in sorted(self.dead):
            if self.connected(i) and self._digest_of(i) is not None:
                self.ground.replies[i] = [m for m in self.ground.replies[i] if codec.sync_name(m) != codec.SYNC_CFG]
                self.dead.discard(i)
                self.live.add(i)
                self.events.append(f"step {self.step}: external planner {i} connected again")
                out.append(i)
        return out

    # -- sync ----------------------------------------------------------------------------------
    def kill(self, i: int, why: str) -> None:
        """Handle planner ``i`` as killed: close its links; its UAV is left to its failsafe."""
        if i not in self.live:
            return
        self._drop(i)
        self.events.append(f"step {self.step}: external planner {i} {why}: handled as a killed planner")

    def _drop(self, i: int) -> None:
        self.live.discard(i)
        self.dead.add(i)
        self.ground.drop(i)
        self.radio.drop(i)

    def send(self, ids, phase: str, value: int) -> tuple[list[int], int]:
        """Send sync ``phase`` to the live planners among ``ids``; returns (those reached, time ms)."""
        t_ms = self.clock_ms()
        msg = codec.sync_message(phase, value, t_ms)
        sent = []
        for i in ids:
            if i in self.live:
                if self.ground.send_to(i, msg):
                    sent.append(i)
                else:
                    self.kill(i, "closed its link")
        return sent, t_ms

    def wait(self, ids: list[int], phase: str, value: int, t_ms: int) -> dict[int, str]:
        """Wait for each planner's answer to sync (phase, value, t_ms): ``{i: phase | 'done'}``.

        Silent (``step_timeout_s``), leaving or disconnected planners are killed and left out.

        Raises:
            PlannerError: a planner said its planner failed (``plan_err``): the run fails, as with
                a hosted planner (that planner has landed its own vehicle and left).
        """
        deadline = time.monotonic() + self.step_timeout_s
        pending = [i for i in ids if i in self.live]
        got: dict[int, str] = {}
        while pending:
            self.ground.service()
            for i in list(pending):
                box = self.ground.replies.get(i, [])
                while box:
                    m = box.pop(0)
                    name = codec.sync_name(m)
                    if name in _GENE:
                        bits = self._gene_bits.setdefault(i, {})
                        bits[name] = int(m.value) & 0xFFFFFFFF
                        if len(bits) == 2:
                            self.genes[i] = _bits_to_float(bits["gene_hi"], bits["gene_lo"])
                            self._gene_bits[i] = {}
                        continue
                    if name == codec.SYNC_PLANNER_ERROR:
                        self._drop(i)
                        raise PlannerError(f"UAV {i}'s external planner (survnet plan) failed: "
                                           "its planner raised or returned a decision no vehicle may fly "
                                           "(its own output names which); it landed its vehicle")
                    if name in _LEAVING:
                        self.kill(i, "said " + name)
                        break
                    if (name == phase or name in _ANSWERS) and int(m.value) == value and int(m.time_boot_ms) == t_ms:
                        got[i] = name
                        break
                if i in got or i not in self.live:
                    pending.remove(i)
                elif i not in self.ground.links:
                    self.kill(i, "closed its link")
                    pending.remove(i)
            if not pending:
                break
            if time.monotonic() > deadline:
                for i in pending:
                    self.kill(i, f"silent for {self.step_timeout_s:g} s")
                break
            socks = [self.ground.links[i].sock for i in pending if i in self.ground.links]
            if socks:
                select.select(socks, [], [], 0.01)
        return got

    def sync(self, ids, phase: str, value: int) -> dict[int, str]:
        """:meth:`send` then :meth:`wait`."""
        sent, t_ms = self.send(ids, phase, value)
        return self.wait(sent, phase, value, t_ms)

    def drive(self, tasks: list, ext: list[int], phase: str, tick: Callable[[], None],
              max_ticks: int = 10_000_000) -> None:
        """:func:`~bridge.sitl.vehicle.client.drive` of the hosted ``tasks``, with planners ``ext``
        outside doing their round too: ``phase`` (prepare/land) starts their task; after that each
        ``tick`` is followed by a ``tick`` sync, and the world waits for every answer before the
        next tick (each sync numbered by :attr:`sync_n`, counting over the whole run)."""
        self.sync_n += 1
        sent, t_ms = self.send(ext, phase, self.sync_n)
        live = [t for t in tasks if advance_task(t)]
        running = [i for i, a in self.wait(sent, phase, self.sync_n, t_ms).items() if a != "done"]
        for _ in range(max_ticks):
            if not live and not running:
                return
            tick()
            self.sync_n += 1
            sent, t_ms = self.send(running, "tick", self.sync_n)
            live = [t for t in live if advance_task(t)]
            running = [i for i, a in self.wait(sent, "tick", self.sync_n, t_ms).items() if a != "done"]
        raise RuntimeError("drive: tasks did not finish")

    def end(self) -> None:
        """Tell every live planner the mission is over (they close and exit)."""
        self.send(sorted(self.live), "end", max(self.step, 0))


# ------------------------------------------------------------------------------------------------
# The planner's side: `survnet plan`


class _WorldClock:
    """Seconds of the world clock, as the last sync said (ms, converted as the fleet's us are)."""

    def __init__(self) -> None:
        self.ms = 0

    def __call__(self) -> float:
        return (self.ms * 1000) * 1e-6


def run_plan(scenario, uav: int, autopilot_url: str, radio_url: str, ground_url: str,
             tlog_path=None, connect_timeout_s: float = 30.0, log: Callable[[str], None] = print) -> int:
    """Run planner ``uav`` of ``scenario`` alone, over its three links, until the world ends the mission.

    Its planner settings and random stream are those a hosted planner of the same scenario and seed
    gets (``spawn_streams(seed, n_uavs).planners[uav]``), so the run is the same run.

    Returns:
        exit status: 0 mission ended, 1 failure (link lost, GCS sequence refused; or its planner
        raised or decided what no vehicle may fly: LAND sent, the world told, links closed),
        130 interrupted (LAND sent, the world told, links closed).
    """
    sc = scenario
    s = sc.sitl
    n = sc.uav.n_uavs
    if not 0 <= uav < n:
        raise ValueError(f"--uav {uav}: the scenario has UAVs 0..{n - 1}")
    if s.autopilots:
        raise ValueError("survnet plan follows a lockstep world (bundled mocks); sitl.autopilots must be empty")
    clock = _WorldClock()
    origin = geodetic_origin(sc)
    rng = spawn_streams(sc.seed, n).planners[uav]
    core = PlannerCore(uav, build_planner(sc.planner, rng), s.tracking, mission_geometry(sc))
    tlog = TlogWriter(tlog_path, int(time.time() * 1e6)) if tlog_path else None
    ccfg = ClientConfig.from_scenario(sc, origin)
    node = None
    heartbeat_every = max(1, int(round(1.0 / sc.dt_s)))
    try:
        link = connect(autopilot_url, codec.PLANNER_SYSID, codec.PLANNER_COMPID, clock, connect_timeout_s, tlog)
        client = VehicleClient(link, clock, ccfg)
        key = signing.scenario_key(sc)
        signing.sign_planner_links(key, link, None, None)
        node = join_world(core, client, ground_url, radio_url, clock, origin, key,
                          NodeConfig(lockstep=True, marker_timeout_s=s.external_step_timeout_s), connect_timeout_s)
        ground = node.ground
        ground.send(codec.sync_message(codec.SYNC_CFG, config_digest(sc, uav), 0))
        client.send_heartbeat()
        log(f"planner {uav}: connected (autopilot {autopilot_url}, ground {ground_url}, radio {radio_url})")
        task = None
        last_hb, value = 0.0, -1
        while True:
            m = _next_sync(node)
            clock.ms = int(m.time_boot_ms)
            name, value = codec.sync_name(m), int(m.value)
            reply = name
            if name in ("prepare", "land", "tick"):
                if name == "prepare":
                    task, last_hb = client.prepare(), clock()
                elif name == "land":
                    task = client.land()
                elif clock() - last_hb >= 1.0:  # as the hosted startup tick: a GCS heartbeat every second
                    last_hb = clock()
                    client.send_heartbeat()
                if name == "tick" and task is None:
                    client.keep_alive()  # a setpoint stream (PX4) goes on while the others start
                try:
                    if task is None or not advance_task(task):
                        task, reply = None, codec.SYNC_DONE
                except (VehicleError, LinkError) as exc:
                    log(f"planner {uav}: {exc}")
                    ground.send(codec.sync_message(codec.SYNC_FAILED, value, clock.ms))
                    return 1
            elif name == "view":
                node.view_phase(value, value * sc.dt_s)
            elif name == "decide":
                d = node.decide_phase(value, value * sc.dt_s, clock())
                if d.genes.size:
                    hi, lo = _float_to_bits(d.genes[0])
                    ground.send(codec.sync_message("gene_hi", hi, clock.ms))
                    ground.send(codec.sync_message("gene_lo", lo, clock.ms))
                if value % heartbeat_every == 0:
                    client.send_heartbeat()
            elif name == "resend":
                node.pump()
                node.service_setpoint(clock())
            elif name == "end":
                log(f"planner {uav}: mission ended at step {value}")
                return 0
            else:
                continue
            ground.send(codec.sync_message(reply, value, clock.ms))
    except KeyboardInterrupt:
        # Land: the world owns the clock, so LAND is sent and the world told we leave; the vehicle
        # lands as the world keeps time (it handles us as a killed planner).
        _land_and_leave(node, codec.SYNC_BYE, 0, clock.ms)
        log(f"planner {uav}: interrupted: LAND sent")
        return 130
    except PlannerError as exc:
        # no setpoint was built from it (call_planner checks before the node encodes one); the
        # vehicle lands and the world fails the run, as it does for a hosted planner
        _land_and_leave(node, codec.SYNC_PLANNER_ERROR, value, clock.ms)
        log(f"planner {uav}: failed at step {value + 1}: PlannerError: {exc}; LAND sent")
        return 1
    except (LinkError, VehicleError) as exc:
        log(f"planner {uav}: {exc}")
        return 1
    finally:
        if node is not None:
            node.close()
        if tlog is not None:
            tlog.close()


def _land_and_leave(node, say: str, value: int, time_ms: int) -> None:
    """LAND this planner's vehicle (DO_SET_MODE, not awaited: the world owns the clock) and tell the world ``say``."""
    if node is None:
        return
    try:
        node.client.send_mode(FlightMode.LAND)
        node.ground.send(codec.sync_message(say, value, time_ms))
    except LinkError:
        pass


def _next_sync(node) -> object:
    """Pump the node's links until the world's next sync message (blocks; the world may be slow)."""
    while True:
        if node.syncs:
            return node.syncs.popleft()
        select.select([node.ground.sock, node.radio.sock, node.client.link.sock], [], [], 0.5)
        try:
            node.pump()
        except LinkClosed:
            # the world may close the other links right after its last sync ("end"): read it first
            if not node.ground.closed:
                node.pump_ground()
            if not node.syncs:
                raise


__all__ = ["ExternalPlannerError", "RemotePlanners", "config_digest", "run_plan"]

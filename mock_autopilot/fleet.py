"""MockFleet: many mock ArduCopters in one process, on real sockets, in lockstep or real time.

Lockstep (deterministic, faster than real time)::

    fleet = MockFleet(4, base_port=0, lockstep=True)
    fleet.start()
    fleet.endpoints()            # [{'sysid': 1, 'serial0': 'tcp:127.0.0.1:…', …}, …]
    fleet.advance(1.0)           # drain every received byte, simulate 1 s, write every due message
    fleet.close()

Real time (wall clock times ``speedup``): ``MockFleet(..., lockstep=False, speedup=10)``;
``start()`` runs the loop in a background thread (or call ``serve_forever()`` yourself).

Simulated time advances in physics substeps (20 ms at SIM_PHYS_RATE 50); the autopilot logic
runs at 10 Hz; stream messages go out at their exact due times (ms resolution) carrying the
state of the latest substep, as a real autopilot's scheduler samples its state.
"""

from __future__ import annotations

import dataclasses
import math
import os
import selectors
import threading
import time

import numpy as np

from mock_autopilot import boot as boot_profiles
from mock_autopilot import dynamics as dyn
from mock_autopilot import geodesy
from mock_autopilot.firmware import FirmwareError, Instance, resolve
from mock_autopilot.params import ParamError, ParamFileError, ParamStore, check_param_file, file_lines, load_file
from mock_autopilot.px4.link import Px4Ports
from mock_autopilot.transport import ControlServer, Readiness, UdpOutSpec
from mock_autopilot.vehicle import Vehicle

#: ArduPilot SITL's default home (CMAC, Canberra).
DEFAULT_HOME = (-35.363261, 149.165230, 584.0)
LOGIC_RATE_HZ = 10
#: Fixed SYSTEM_TIME epoch in lockstep (2025-01-01T00:00:00Z), so runs are reproducible.
LOCKSTEP_EPOCH_US = 1_735_689_600_000_000


class FleetError(RuntimeError):
    """Misuse of the fleet API (e.g. advance() on a real-time fleet)."""


class MockFleet:
    """N mock vehicles sharing one vectorised dynamics state and one event loop.

    All vehicles share one geodetic origin (``home``, the NED origin their LOCAL_POSITION_NED is
    relative to, like an EKF origin set with SET_GPS_GLOBAL_ORIGIN); ``start_ned_m`` (n, 3) places
    vehicle i at that offset from it (default: all at the origin). Each vehicle's HOME_POSITION is
    where it gets its position fix, as in ArduCopter.
    """

    def __init__(self, n_instances: int = 1, base_port: int = 5760, lockstep: bool = False,
                 speedup: float = 1.0, home: tuple[float, float, float] = DEFAULT_HOME,
                 params_file: str | None = None, outs: list[str] | tuple[str, ...] = (),
                 param_overrides: dict[str, float] | None = None, host: str = "127.0.0.1",
                 epoch_unix_us: int | None = None, start_ned_m=None,
                 boot: "str | boot_profiles.BootProfile | None" = None,
                 firmware: "str | list[str] | tuple[str, ...]" = "ardupilot",
                 px4_ports: Px4Ports | None = None) -> None:
        """See the module doc.

        ``firmware``: "ardupilot" (ArduCopter 4.7, the default), "px4" (PX4 v1.15.2 SIH: UDP
        links, mock_autopilot.px4) or one name per instance for a mixed fleet. ``boot``: None
        (each firmware's default: "fast" for ArduPilot, PX4's measured "px4" boot with its 35 s
        health gate), "fast" (short boot for sweeps, both), "ardupilot" (ArduCopter SITL's
        measured boot: EKF origin at ~20 s, GUIDED armable at ~42 s, the flight-mode switch read
        0.2 s after "ArduPilot Ready"; mock_autopilot.boot) or "px4". ``px4_ports``: the PX4
        links' ports (default as PX4 SITL: 14580+i -> 14540+i and 18570+i -> 14550;
        ``base_port=0`` makes them ``Px4Ports.free()``)."""
        if n_instances < 1:
            raise FleetError("n_instances must be >= 1")
        if not (speedup > 0 and math.isfinite(speedup)):
            raise FleetError("speedup must be a finite number > 0")
        self.n = int(n_instances)
        if px4_ports is None:
            px4_ports = Px4Ports.free() if int(base_port) == 0 else Px4Ports()
        self.px4_ports = px4_ports
        try:
            self.firmwares = resolve(firmware, self.n, boot, px4_ports)
        except FirmwareError as exc:
            raise FleetError(str(exc)) from None
        ap = [f for f in self.firmwares if f.name == "ardupilot"]
        #: the ArduPilot boot profile (None in a PX4-only fleet)
        self.boot = ap[0].boot if ap else None
        start = np.zeros((self.n, 3)) if start_ned_m is None else np.array(start_ned_m, dtype=float)
        if start.shape != (self.n, 3) or not np.all(np.isfinite(start)) or np.any(start[:, 2] > 0.0):
            raise FleetError("start_ned_m: finite (n, 3) metres from the origin, on or above the ground (z <= 0)")
        self.start_ned_m = start
        self.base_port = int(base_port)
        last = max(fw.last_port(self.base_port, i) for i, fw in enumerate(self.firmwares))
        if self.base_port < 0 or (self.base_port and last > 65535):
            raise FleetError(f"base port {self.base_port} with {self.n} instance(s) needs ports up to "
                             f"{last}; ports are 1..65535 (0 = any free port)")
        self.lockstep = bool(lockstep)
        self.speedup = float(speedup)
        self.host = host
        self.origin = geodesy.GeoOrigin(*home)
        try:
            self.out_specs = [UdpOutSpec.parse(o) for o in outs]
        except ValueError as exc:
            raise FleetError(str(exc)) from None
        self.params_file = params_file
        self.param_overrides = dict(param_overrides or {})
        self.epoch_unix_us = epoch_unix_us if epoch_unix_us is not None else (
            LOCKSTEP_EPOCH_US if lockstep else int(time.time() * 1e6))
        self.now_us = 0
        self.instances: list[Instance] = []
        self.control: ControlServer | None = None
        self._thread: threading.Thread | None = None
        self._running = False
        self._started = False
        self._readiness = Readiness()
        self._build()

    # ---- construction ------------------------------------------------------------------

    def _param_store(self, i: int) -> ParamStore:
        """Instance i's parameters: defaults < params file < overrides; sysid i+1 unless set.

        With ``params_file`` F, instance 0 loads and saves F and instance i > 0 uses F.i
        (first run: F's values, without its sysid). Parameters are the instance's firmware's
        (ArduCopter's or PX4's names); an override only its firmware knows applies to that
        firmware's vehicles.
        """
        fw = self.firmwares[i]
        sysid = fw.sysid_param
        values: dict[str, float] = {sysid: i + 1}
        path = None
        lines: list[str] = []
        if self.params_file:
            path = self.params_file if i == 0 else f"{self.params_file}.{i}"
            try:
                check_param_file(path)
            except ParamFileError as exc:
                raise FleetError(str(exc)) from None
            if os.path.exists(path):
                values.update(load_file(path, fw.table))
                lines = file_lines(path)
            elif i > 0 and os.path.exists(self.params_file):
                shared = load_file(self.params_file, fw.table)
                shared.pop(sysid, None)
                values.update(shared)
        for name, value in self.param_overrides.items():
            if name not in fw.table.by_name and any(name in f.table.by_name for f in self.firmwares):
                continue  # another firmware's parameter in a mixed fleet
            values[name] = float(value) + (i if name == sysid else 0)
        try:
            store = ParamStore(values, path=path, defaults=fw.param_defaults, table=fw.table)
            store.file_lines = lines
            return store
        except ParamError as exc:
            raise FleetError(f"unknown parameter {exc.args[0]}") from None
        except ValueError as exc:
            raise FleetError(str(exc)) from None

    def _build(self) -> None:
        stores = [self._param_store(i) for i in range(self.n)]
        # The physics rate is fleet-wide; each vehicle keeps the dead time it starts with (the
        # ring buffer is sized for the longest one: ArduCopter's and PX4's differ).
        base = self.firmwares[0].dynamics(stores[0])
        self.kin_params = base
        self._start_delay_s = [fw.dynamics(st).delay_s for fw, st in zip(self.firmwares, stores)]
        self.dt_us = int(round(1e6 / base.physics_rate_hz))
        longest = dataclasses.replace(base, delay_s=max(self._start_delay_s))
        self.state = dyn.initial_state(self.start_ned_m, params=longest)
        self.target = dyn.velocity_target(np.zeros((self.n, 3)))
        self.target.climb_limit_m_s = np.full(self.n, np.inf)
        self.target.descent_limit_m_s = np.full(self.n, np.inf)
        self.target.motors_off = np.zeros(self.n, dtype=bool)
        self.target.disturbance_m_s2 = np.zeros((self.n, 3))   # wind (mock_autopilot/wind.py)
        for i, store in enumerate(stores):
            try:
                self.instances.append(self.firmwares[i].build(self, i, store))
            except FirmwareError as exc:
                raise FleetError(str(exc)) from None
        self.next_logic_us = 0
        self.phys_us = 0
        self._vehicles = [inst.vehicle for inst in self.instances]
        self._dyn_params_seen: tuple[list, bool] | None = None

    @property
    def vehicles(self) -> list[Vehicle]:
        return list(self._vehicles)

    @property
    def sim_time_s(self) -> float:
        return self.now_us * 1e-6

    def start(self, lockstep_port: int | None = None, background: bool = True) -> None:
        """Open every socket; in real time also start the loop thread (unless not background).

        Args:
            lockstep_port: also listen for a line-based lockstep controller on this port
                (0 = any free port); serve_forever() then answers it.
            background: real time only; False leaves serve_forever() to the caller.
        """
        if self._started:
            return
        self._started = True
        try:
            for i, inst in enumerate(self.instances):
                inst.firmware.open(self, i, inst)
            if lockstep_port is not None:
                self.control = ControlServer(self.host, lockstep_port)
        except Exception:
            self.close()
            raise
        if not self.lockstep and background:
            self._thread = threading.Thread(target=self.serve_forever, name="mock_autopilot",
                                            daemon=True)
            self._thread.start()

    def endpoints(self) -> list[dict[str, object]]:
        """Per instance: sysid, firmware, its endpoint strings and ``url`` (what a client opens:
        ``tcp:HOST:PORT`` for ArduPilot's SERIAL0, ``udpout:HOST:PORT`` for PX4's offboard link)."""
        return [inst.firmware.endpoint(i, inst) for i, inst in enumerate(self.instances)]

    def describe(self) -> list[str]:
        """One human-readable line per instance."""
        return [inst.firmware.describe(e) for inst, e in zip(self.instances, self.endpoints())]

    # ---- I/O ---------------------------------------------------------------------------

    def _drain(self) -> None:
        """Read and process every message already received, instance by instance.

        One ``poll()`` tells which sockets have anything (a pending connection, bytes, a
        hang-up); only those are read, so an idle port costs no accept()/recv() each turn.
        """
        fds: list[int] = []
        for inst in self.instances:
            for srv in inst.servers:
                fds += srv.fds()
            fds += [u.fd for u in inst.udp]
        ready = self._readiness.snapshot(tuple(fds))
        for inst in self.instances:
            v = inst.vehicle
            v.now_us = self.now_us
            for srv in inst.servers:
                if ready is not None and not srv.clients and srv.fd not in ready:
                    continue  # no client and nobody connecting: read() would find nothing
                for msg in srv.read(ready):
                    v.handle(msg, srv.channel)
            for u in inst.udp:
                if ready is None or u.fd in ready:
                    for msg in u.read():
                        v.handle(msg, u.channel)

    def _flush(self) -> None:
        for inst in self.instances:
            for srv in inst.servers:
                srv.flush()
            for u in inst.udp:
                u.flush()

    # ---- simulation core ---------------------------------------------------------------

    def _next_stream_us(self) -> int | None:
        best = None
        for v in self._vehicles:
            for ch in v.channels:
                if ch.sinks and ch.next_due_us:
                    t = min(ch.next_due_us.values())
                    if best is None or t < best:
                        best = t
        return best

    def _same_dyn_params(self, vehicles: list[Vehicle]) -> bool:
        """All vehicles' dynamics parameters equal (compared again only when one is replaced)."""
        current = [v.dyn_params for v in vehicles]
        cached = self._dyn_params_seen
        if cached is None or any(a is not b for a, b in zip(cached[0], current)):
            p0 = current[0]
            self._dyn_params_seen = cached = (current, all(p == p0 for p in current))
        return cached[1]

    def _physics_to(self, t_us: int) -> None:
        nsteps = (t_us - self.phys_us) // self.dt_us
        if nsteps <= 0:
            return
        duration = nsteps * self.dt_us * 1e-6
        vehicles = self.vehicles
        p0 = vehicles[0].dyn_params
        if self._same_dyn_params(vehicles) and len(set(self._start_delay_s)) == 1:
            dyn.advance_in_place(self.state, self.target, duration, self._kin(p0, 0))  # (vehicles read it via a closure)
        else:
            for i, v in enumerate(vehicles):
                sub = _take(self.state, i)
                tg = _take_target(self.target, i)
                sub = dyn.advance(sub, tg, duration, self._kin(v.dyn_params, i))
                _put(self.state, i, sub)
        self.phys_us += nsteps * self.dt_us

    def _kin(self, p: dyn.DynamicsParams, i: int) -> dyn.DynamicsParams:
        """Vehicle i's parameters with the fleet's physics rate and its own starting dead time
        (SIM_PHYS_RATE and SIM_VEL_DELAY are read once at start)."""
        delay = self._start_delay_s[i]
        if p.physics_rate_hz == self.kin_params.physics_rate_hz and p.delay_s == delay:
            return p
        return dataclasses.replace(p, physics_rate_hz=self.kin_params.physics_rate_hz, delay_s=delay)

    def _run_until(self, t_end_us: int) -> None:
        logic_dt = 1_000_000 // LOGIC_RATE_HZ
        while True:
            t_next = min(self.next_logic_us, t_end_us)
            ts = self._next_stream_us()
            if ts is not None and ts < t_next:
                t_next = ts
            t_next = max(t_next, self.now_us)
            self._physics_to(t_next)
            self.now_us = t_next
            if t_next >= self.next_logic_us:
                for v in self._vehicles:
                    v.tick(t_next, logic_dt)
                self.next_logic_us += logic_dt
            for v in self._vehicles:
                v.now_us = t_next
                for ch in v.channels:
                    due = ch.next_due_us
                    # nothing due on a channel: send_due_streams would do nothing at all
                    if ch.sinks and due and min(due.values()) <= t_next:
                        v.send_due_streams(ch, t_next)
            if t_next >= t_end_us and self.next_logic_us > t_end_us:
                break

    # ---- public stepping ---------------------------------------------------------------

    def advance(self, seconds: float) -> int:
        """Lockstep: drain all input, simulate ``seconds``, write every due message.

        Returns the simulated time in microseconds after the step.
        """
        if not self.lockstep:
            raise FleetError("advance() is for lockstep fleets; this one runs in real time")
        if not self._started:
            raise FleetError("call start() first")
        seconds = float(seconds)
        if not seconds >= 0.0 or seconds > 1e7:
            raise FleetError(f"bad step {seconds!r}")
        self._drain()
        self._flush()
        self._run_until(self.now_us + int(round(seconds * 1e6)))
        self._flush()
        return self.now_us

    def serve_forever(self) -> None:
        """Run until close(): real time (scaled) or, with a control port, lockstep."""
        self._running = True
        sel = selectors.DefaultSelector()
        try:
            if self.lockstep:
                self._serve_lockstep(sel)
            else:
                self._serve_realtime(sel)
        finally:
            sel.close()

    def _register_all(self, sel: selectors.BaseSelector, include_clients: bool) -> None:
        for key in list(sel.get_map().values()):
            sel.unregister(key.fileobj)
        for inst in self.instances:
            for srv in inst.servers:
                sel.register(srv.sock, selectors.EVENT_READ)
                if include_clients:
                    for c in srv.clients:
                        if not c.closed:
                            sel.register(c.sock, selectors.EVENT_READ)
            if include_clients:
                for u in inst.udp:
                    sel.register(u.sock, selectors.EVENT_READ)
        if self.control is not None:
            writers = set(self.control.writers())
            for s in self.control.fileno_list():
                sel.register(s, selectors.EVENT_READ | (selectors.EVENT_WRITE if s in writers else 0))

    def _warm_up(self) -> None:
        """Run the dynamics kernel once on a throw-away copy before the real-time clock
        starts: its first call compiles or loads the numba kernel (up to ~1 s without a
        cache), which the clock would otherwise catch up as a jump of simulated time."""
        dyn.advance(_take(self.state, 0), _take_target(self.target, 0), self.dt_us * 1e-6,
                    self._kin(self.vehicles[0].dyn_params, 0))

    def _serve_realtime(self, sel: selectors.BaseSelector) -> None:
        self._warm_up()
        wall0 = time.monotonic()
        sim0 = self.now_us
        while self._running:
            target = sim0 + int((time.monotonic() - wall0) * self.speedup * 1e6)
            self._run_until(target)
            self._drain()
            self._flush()
            nxt = min(self.next_logic_us, self._next_stream_us() or self.next_logic_us)
            wait_s = max(0.0, (nxt - self.now_us) / self.speedup * 1e-6)
            self._register_all(sel, include_clients=True)
            sel.select(min(wait_s, 0.02))

    def _serve_lockstep(self, sel: selectors.BaseSelector) -> None:
        while self._running:
            self._register_all(sel, include_clients=False)
            busy = self.control is not None and self.control.has_pending_lines()
            sel.select(0.0 if busy else 0.05)
            for inst in self.instances:
                for srv in inst.servers:
                    srv.accept()
            if self.control is None:
                continue
            for sock, line in self.control.poll():
                if not self._running:
                    break
                self.control.reply(sock, self.handle_control_line(line))
            self.control.flush()

    def handle_control_line(self, line: str) -> str:
        """One lockstep control command -> reply line (without newline)."""
        words = line.split()
        if not words:
            return "err empty command"
        cmd = words[0].lower()
        try:
            if cmd == "step" and len(words) == 2:
                return f"ok {self.advance(float(words[1]))}"
            if cmd == "time" and len(words) == 1:
                return f"ok {self.now_us}"
            if cmd == "quit" and len(words) == 1:
                self._running = False
                return f"ok {self.now_us}"
        except (ValueError, FleetError) as exc:
            return f"err {exc}"
        return f"err unknown command {line[:40]!r}"

    def stop(self) -> None:
        """Make serve_forever() return at its next turn (safe from a signal handler)."""
        self._running = False

    def close(self) -> None:
        """Stop the loop and close every socket (idempotent)."""
        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._thread = None
        for inst in self.instances:
            for srv in inst.servers:
                srv.close()
            for u in inst.udp:
                u.close()
            inst.servers = []
            inst.udp = []
        if self.control is not None:
            self.control.close()
            self.control = None

    def __enter__(self) -> "MockFleet":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _take(state: dyn.DynamicsState, i: int) -> dyn.DynamicsState:
    return dyn.DynamicsState(*(np.array(getattr(state, f)[i:i + 1]) for f in
                               state.__dataclass_fields__))


def _put(state: dyn.DynamicsState, i: int, sub: dyn.DynamicsState) -> None:
    for f in state.__dataclass_fields__:
        getattr(state, f)[i:i + 1] = getattr(sub, f)


def _take_target(t: dyn.Target, i: int) -> dyn.Target:
    def sl(a):
        return None if a is None else np.array(a[i:i + 1])
    return dyn.Target(sl(t.velocity_ned_m_s), sl(t.position_ned_m), sl(t.yaw_rad),
                      sl(t.yaw_rate_rad_s), sl(t.speed_limit_m_s), sl(t.climb_limit_m_s),
                      sl(t.descent_limit_m_s), sl(t.motors_off), sl(t.disturbance_m_s2))

"""How much the mock holds: instances per core at 10 Hz telemetry in real time, and the
highest lockstep speed-up for 4 instances (LOCAL_POSITION_NED at 4 Hz, 1 s steps, a 1 Hz
velocity setpoint and GCS heartbeat per vehicle, as the SITL engine drives it).

    .venv/bin/python benchmarks/mock_capacity.py [--lockstep-seconds 2000] [--max-instances 64]
    .venv/bin/python benchmarks/mock_capacity.py --firmware px4 [--lockstep-seconds 300]

With ``--firmware px4``: the lockstep speed-up of 4 PX4-profile vehicles with a client each,
streaming what PX4 sends unasked (no rates asked for), and the bytes they send.
"""

from __future__ import annotations

import argparse
import select
import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot import MockFleet


class Client:
    def __init__(self, port: int, sysid: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port))
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.setblocking(False)
        self.mav = m.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = m.MAVLink(None)
        self.parser.robust_parsing = True
        self.target = sysid
        self.count = 0

    def send(self, msg) -> None:
        self.sock.sendall(msg.pack(self.mav))

    def drain(self, parse: bool = True) -> None:
        while True:
            r, _, _ = select.select([self.sock], [], [], 0)
            if not r:
                return
            data = self.sock.recv(1 << 20)
            if not data:
                return
            if parse:
                self.count += len(self.parser.parse_buffer(data) or [])


def lockstep_speedup(n: int, sim_s: int, rate_hz: float) -> tuple[float, float]:
    """(speed-up, us of mock time per vehicle-second) for n vehicles over sim_s seconds."""
    fleet = MockFleet(n, base_port=0, lockstep=True)
    fleet.start()
    clients = [Client(e["serial0_port"], e["sysid"]) for e in fleet.endpoints()]
    fleet.advance(3.0)
    for c in clients:
        c.send(m.MAVLink_command_long_message(c.target, 1, 511, 0, 32, 1e6 / rate_hz, 0, 0, 0, 0, 0))
        c.send(m.MAVLink_command_long_message(c.target, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0))
        c.send(m.MAVLink_command_long_message(c.target, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        c.send(m.MAVLink_command_long_message(c.target, 1, 22, 0, 0, 0, 0, 0, 0, 0, 10))
    fleet.advance(15.0)
    t0 = time.perf_counter()
    for k in range(sim_s):
        for c in clients:
            c.send(m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
            c.send(m.MAVLink_set_position_target_local_ned_message(
                0, c.target, 1, 1, 3527, 0, 0, 0, 2.0 if (k // 20) % 2 else -2.0, 1.0, 0,
                0, 0, 0, 0, 0))
        fleet.advance(1.0)
        for c in clients:
            c.drain(parse=False)
    mock_wall = time.perf_counter() - t0
    fleet.close()
    return sim_s / mock_wall, mock_wall / (sim_s * n) * 1e6


def px4_lockstep_speedup(n: int, sim_s: int) -> tuple[float, float]:
    """(speed-up, kB sent per vehicle-second) of n PX4-profile vehicles, one UDP client each."""
    fleet = MockFleet(n, base_port=0, lockstep=True, firmware="px4", boot="fast")
    fleet.start()
    socks = []
    for e in fleet.endpoints():
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        s.sendto(m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(m.MAVLink(None, 255, 190)),
                 ("127.0.0.1", e["offboard_port"]))
        socks.append(s)
    fleet.advance(1.0)
    got = 0
    t0 = time.perf_counter()
    for _ in range(sim_s):
        fleet.advance(1.0)
        for s in socks:
            while select.select([s], [], [], 0)[0]:
                got += len(s.recv(1 << 20))
    wall = time.perf_counter() - t0
    fleet.close()
    return sim_s / wall, got / 1000.0 / (sim_s * n)


def realtime_load(n: int, seconds: float = 3.0) -> float:
    """Fraction of one core the real-time loop uses for n vehicles at 10 Hz x 4 messages."""
    fleet = MockFleet(n, base_port=0, lockstep=False, speedup=1.0)
    fleet.start()
    clients = [Client(e["serial0_port"], e["sysid"]) for e in fleet.endpoints()]
    time.sleep(2.2)
    for c in clients:
        for mid in (32, 33, 30, 74):
            c.send(m.MAVLink_command_long_message(c.target, 1, 511, 0, mid, 100000, 0, 0, 0, 0, 0))
    time.sleep(0.5)
    import resource
    ru0 = resource.getrusage(resource.RUSAGE_THREAD if hasattr(resource, "RUSAGE_THREAD")
                             else resource.RUSAGE_SELF)
    cpu0 = time.process_time()
    t0 = time.monotonic()
    end = t0 + seconds
    while time.monotonic() < end:
        for c in clients:
            c.drain(parse=False)
        time.sleep(0.01)
    # process_time counts the client drains too; they are small next to the mock.
    load = (time.process_time() - cpu0) / (time.monotonic() - t0)
    fleet.close()
    del ru0
    return load


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--lockstep-seconds", type=int, default=2000)
    ap.add_argument("--max-instances", type=int, default=256)
    ap.add_argument("--firmware", choices=("ardupilot", "px4"), default="ardupilot")
    args = ap.parse_args()
    if args.firmware == "px4":
        sp, kb = px4_lockstep_speedup(4, args.lockstep_seconds)
        print(f"lockstep 4 PX4-profile instances, PX4's unasked streams: {sp:.1f}x real time, "
              f"{kb:.1f} kB/s per vehicle")
        return
    for rate in (4.0, 10.0):
        sp, per = lockstep_speedup(4, args.lockstep_seconds, rate)
        print(f"lockstep 4 instances, LOCAL_POSITION_NED {rate:g} Hz, 1 s steps: "
              f"{sp:.0f}x real time ({per:.0f} us per vehicle-second); "
              f"22000 s run ~ {22000 / sp:.0f} s")
    n = 1
    best = 0
    while n <= args.max_instances:
        load = realtime_load(n)
        print(f"real time, {n:3d} instances x 4 msgs at 10 Hz: {100 * load:.0f}% of a core")
        if load < 0.9:
            best = n
        else:
            break
        n *= 2
    print(f"instances one core holds at 10 Hz telemetry in real time: >= {best}")


if __name__ == "__main__":
    main()

"""Start, watch and stop one ArduCopter SITL (``arducopter``) per UAV.

Each instance runs in its own working directory (it writes ``eeprom.bin``, ``logs/`` and
``terrain/`` there) with its output kept in ``arducopter.log``, on ports chosen free at start:
``--base-port P`` puts SERIAL0 on tcp P, SERIAL1/2 on P+2/P+3 (given before ``-I``, so ``-I`` no
longer shifts it), and ``--rc-in-port`` moves the simulated RC input off the shared 5501+10i.

ArduPilot SITL does not boot until a client connects to SERIAL0, and binds SERIAL1/2 only then.
Starts of several instances at once used to exit within seconds of that first connection: the
free ports had been chosen in the kernel's ephemeral range, and an outgoing connection took
SERIAL2's port meanwhile ("bind failed ... Address already in use"). Ports are now chosen
outside that range (:func:`_candidate_ports`). As a guard against anything else,
:meth:`ArduPilotFleet.start` connects a probe to each, waits for a HEARTBEAT and for SERIAL1 to
listen, and starts an instance again, up to ``retries`` times, saying which one died and the
tail of its output.
"""

from __future__ import annotations

import os
import random
import signal
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.launch import LaunchError, bindable, start_all, tail

#: survnet's own minimal SITL defaults (bridge/sitl/ardupilot_defaults.parm), used when neither
#: ``sitl.ardupilot.defaults`` nor a ``copter.parm`` beside the binary is there.
OWN_DEFAULTS = Path(__file__).with_name("ardupilot_defaults.parm")


def resolve_defaults(binary: str | Path, configured: str = "") -> Path:
    """The ``--defaults`` file: the configured one, else ``copter.parm`` beside the binary, else survnet's own.

    Raises:
        LaunchError: a configured file that does not exist.
    """
    if configured:
        path = Path(configured).expanduser()
        if not path.is_file():
            raise LaunchError(f"sitl.ardupilot.defaults: no such file: {configured}")
        return path.resolve()
    beside = Path(binary).expanduser().resolve().parent / "copter.parm"
    return beside if beside.is_file() else OWN_DEFAULTS


def command_line(binary: str, instance: int, sysid: int, home: str, speedup: float, defaults: Path,
                 base_port: int | None = None, rc_in_port: int | None = None) -> list[str]:
    """The arducopter argument list for one UAV (``--base-port`` before ``-I``, as SITL requires)."""
    cmd = [str(binary), "--model", "quad", "--speedup", f"{speedup:g}", "--defaults", str(defaults)]
    if base_port is not None:
        cmd += ["--base-port", str(base_port)]
    if rc_in_port is not None:
        cmd += ["--rc-in-port", str(rc_in_port)]
    return cmd + ["-I", str(instance), "--sysid", str(sysid), "--home", home, "-w"]


#: where free ports are looked for when the kernel's ephemeral range cannot be read (Linux's default)
_EPHEMERAL_DEFAULT = (32768, 60999)


def _ephemeral_range() -> tuple[int, int]:
    """The kernel's range for outgoing connections' local ports (``ip_local_port_range``)."""
    try:
        lo, hi = (int(x) for x in Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split())
    except (OSError, ValueError):
        return _EPHEMERAL_DEFAULT
    return lo, hi


def _candidate_ports() -> list[tuple[int, int]]:
    """Port ranges ``[lo, hi]`` outside the ephemeral range (and above the well-known and SITL defaults).

    Why: arducopter binds SERIAL1 and SERIAL2 only once a client has connected to SERIAL0, seconds
    after start. A port of the ephemeral range that was free when chosen can be taken meanwhile
    as the local port of any outgoing connection, ours included (survnet connects to the other
    instances and its servers in that time); arducopter then prints "bind failed" and exits
    (seen: about 1 start of 4 instances in 25). Ports outside that range are only ever taken
    on purpose.
    """
    lo, hi = _ephemeral_range()
    ranges = [(10000, lo - 4)] if lo - 4 > 10000 else []
    if hi + 1 < 65532:
        ranges.append((hi + 1, 65532))
    return ranges or [(10000, 65532)]


def _free_ports(offsets: tuple[int, ...], kind: int, taken: set[int] | None) -> int:
    """A port P with P + each offset free now and not in ``taken``, outside the ephemeral range.

    The chosen ports are added to ``taken``, so the instances of one start (none of which has
    bound anything yet) never get overlapping blocks. Random within the ranges, so two survnet
    runs starting at once are unlikely to pick the same block.
    """
    ranges, taken = _candidate_ports(), taken if taken is not None else set()
    pick = random.SystemRandom()  # port choice has no part in a run's numbers (not the run's seed)
    for _ in range(500):
        lo, hi = pick.choice(ranges)
        base = pick.randint(lo, hi - max(offsets))
        block = [base + o for o in offsets]
        if not taken.intersection(block) and all(bindable(p, kind) for p in block):
            taken.update(block)
            return base
    raise LaunchError("no free block of ports for arducopter")


def _free_block(taken: set[int] | None = None) -> int:
    """A base port P with tcp P, P+2, P+3 free (the instance's three serial ports); see :func:`_candidate_ports`."""
    return _free_ports((0, 2, 3), socket.SOCK_STREAM, taken)


def _free_udp_port(taken: set[int] | None = None) -> int:
    """A UDP port for ``--rc-in-port`` (free, outside the ephemeral range)."""
    return _free_ports((0,), socket.SOCK_DGRAM, taken)


def _listening(port: int) -> bool:
    """Something listens on tcp ``port`` (Linux: read /proc/net/tcp, connecting would take the port)."""
    want = f":{port:04X}"
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        if any(f.split()[1].endswith(want) and f.split()[3] == "0A" for f in lines):
            return True
    return False


@dataclass
class Instance:
    """One running arducopter."""

    index: int
    proc: subprocess.Popen
    workdir: Path
    port: int

    @property
    def url(self) -> str:
        """SERIAL0 as a link URL."""
        return f"tcp:127.0.0.1:{self.port}"

    @property
    def log(self) -> Path:
        """Its stdout and stderr."""
        return self.workdir / "arducopter.log"


class ArduPilotFleet:
    """One arducopter per UAV, started cold, watched, and stopped.

    Args:
        binary: path to ``arducopter``.
        homes: one ``LAT,LON,ALT,YAW`` per UAV (its start corner).
        speedup: SITL ``--speedup``.
        workdir: each instance runs in ``workdir/uav<i>``.
        defaults: the ``--defaults`` parameter file.
        base_port: 0 = free ports; else instance i on P + 10 i (ArduPilot's own scheme).
        retries: starts of one instance before giving up.
        boot_timeout_s: wall seconds for an instance's first HEARTBEAT and SERIAL1.
        uavs: the UAV id of each home (default 0, 1, ...: all of them): instance k runs in
            ``workdir/uav<uavs[k]>`` with sysid ``uavs[k] + 1`` (a mixed fleet's ArduPilot part).
    """

    def __init__(self, binary: str | Path, homes: list[str], speedup: float, workdir: Path, defaults: Path,
                 base_port: int = 0, retries: int = 3, boot_timeout_s: float = 30.0,
                 uavs: list[int] | None = None) -> None:
        self.binary = str(Path(binary).expanduser())
        if not (os.path.isfile(self.binary) and os.access(self.binary, os.X_OK)):
            raise LaunchError(f"--ardupilot: {binary} is not an executable file (an arducopter SITL binary)")
        self.homes = homes
        self.speedup = speedup
        self.workdir = Path(workdir)
        self.defaults = defaults
        self.base_port = base_port
        self.retries = retries
        self.boot_timeout_s = boot_timeout_s
        self.uavs = list(range(len(homes))) if uavs is None else list(uavs)
        self.instances: list[Instance | None] = [None] * len(homes)
        self.events: list[str] = []
        self._taken: set[int] = set()  # ports given to this fleet's instances (none bound at first)
        self._taken_udp: set[int] = set()

    def start(self) -> list[str]:
        """Start every instance (all at once, then each probed); returns their SERIAL0 URLs.

        Raises:
            LaunchError: an instance died or gave no HEARTBEAT ``retries`` times.
        """
        start_all(self.instances, self._spawn, self._probe, self._stop, lambda i: f"arducopter instance {i}",
                  self.retries, self.events)
        return [inst.url for inst in self.instances]

    def _spawn(self, i: int) -> Instance:
        wd = self.workdir / f"uav{self.uavs[i]}"
        wd.mkdir(parents=True, exist_ok=True)
        base = _free_block(self._taken) if self.base_port == 0 else self.base_port + 10 * i
        rc_in = _free_udp_port(self._taken_udp) if self.base_port == 0 else None
        cmd = command_line(self.binary, i, self.uavs[i] + 1, self.homes[i], self.speedup, self.defaults, base, rc_in)
        (wd / "command.txt").write_text(" ".join(cmd) + "\n")
        with open(wd / "arducopter.log", "ab") as log:
            proc = subprocess.Popen(cmd, cwd=wd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    start_new_session=True)  # Ctrl-C goes to survnet, which stops them
        return Instance(i, proc, wd, base)

    def _probe(self, inst: Instance) -> str | None:
        """Connect to SERIAL0 (which boots it), wait for a HEARTBEAT and SERIAL1; None if it is up."""
        deadline = time.monotonic() + self.boot_timeout_s
        sock = None
        try:
            while sock is None:
                if inst.proc.poll() is not None:
                    return f"exited with code {inst.proc.returncode} before listening: {tail(inst.log)}"
                try:
                    sock = socket.create_connection(("127.0.0.1", inst.port), timeout=0.5)
                except OSError:
                    if time.monotonic() > deadline:
                        return f"nothing listens on tcp {inst.port} after {self.boot_timeout_s:g} s: {tail(inst.log)}"
                    time.sleep(0.05)
            parser = mavlink.MAVLink(None)
            parser.robust_parsing = True
            sock.settimeout(0.2)
            heartbeat = False
            while not (heartbeat and _listening(inst.port + 2)):
                if inst.proc.poll() is not None:
                    return f"exited with code {inst.proc.returncode} during boot: {tail(inst.log)}"
                if time.monotonic() > deadline:
                    return (f"no {'SERIAL1' if heartbeat else 'HEARTBEAT'} within {self.boot_timeout_s:g} s: "
                            f"{tail(inst.log)}")
                try:
                    data = sock.recv(4096)
                except socket.timeout:
                    continue
                except OSError as exc:
                    return f"SERIAL0 closed during boot ({exc}): {tail(inst.log)}"
                if not data:
                    return f"SERIAL0 closed during boot: {tail(inst.log)}"
                msgs = parser.parse_buffer(data) or []
                heartbeat = heartbeat or any(m.get_type() == "HEARTBEAT" for m in msgs)
            # The deaths seen upstream happen within seconds of the first client: stay a moment.
            time.sleep(min(1.0, 5.0 / max(self.speedup, 1.0)))
            if inst.proc.poll() is not None:
                return f"exited with code {inst.proc.returncode} just after boot: {tail(inst.log)}"
            return None
        finally:
            if sock is not None:
                sock.close()

    def died(self) -> list[str]:
        """One line for each instance that has exited (index, code, tail of its output)."""
        return [f"arducopter {inst.index} exited with code {inst.proc.returncode}: {tail(inst.log)}"
                for inst in self.instances if inst is not None and inst.proc.poll() is not None]

    def _stop(self, inst: Instance | None) -> None:
        if inst is None or inst.proc.poll() is not None:
            return
        inst.proc.send_signal(signal.SIGTERM)  # ArduPilot SITL prints "Exitting" and exits 0
        try:
            inst.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            inst.proc.kill()
            inst.proc.wait(timeout=5.0)

    def stop(self) -> None:
        """Stop every instance (SIGTERM, then SIGKILL after 5 s); idempotent."""
        for inst in self.instances:
            self._stop(inst)

"""Start, watch and stop one PX4 SITL (SIH quad, ``px4``) per UAV.

Measured on PX4 v1.15.2 SIH (../shared/px4/README.md): ``PX4_SYS_AUTOSTART=10040
PX4_SIM_MODEL=sihsim_quadx px4 -i N -d ETC`` in an empty working folder (PX4 links its rootfs as
``./etc`` and writes its parameters and logs there) boots headless; instance N sends MAVLink over
UDP to the offboard API port 14540+N (and to a ground station on 14550) and listens on 14580+N,
18570+N, 14280+N and 13030+N; its sysid is N+1. PX4 picks those ports from N, so survnet picks N:
the lowest instances whose ports are free now and not given to another UAV of this run (PX4 sends
all offboard traffic to 14549 from N = 10 on, so N stays below 10). SIH's home is its built-in
one unless ``PX4_HOME_LAT``/``PX4_HOME_LON`` are given, in units of 1e-7 degree on this build
(``PX4_HOME_ALT`` had no effect: altitudes are taken above PX4's own home, see
bridge/sitl/vehicle/telemetry.py). ``PX4_SIM_SPEED_FACTOR`` sets its clock's speed, and PX4's rcS
then sets COM_OF_LOSS_T to 0.5 x that factor; it is left unset at 1x, so the offboard-loss timeout
stays PX4's default 1 s. SIGINT to its process group stops it with exit code 0.

Each instance runs in ``workdir/uav<i>`` with its output kept in ``px4.log``; saved parameters are
removed first, so every start is cold. :meth:`Px4Fleet.start` waits for each one's HEARTBEAT on
its offboard port and starts an instance that died or stayed silent again, up to ``retries``
times, saying why.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.launch import LaunchError, bindable, start_all, tail

#: PX4 SITL's offboard API destination port of instance 0 (MAVSDK and MAVROS listen there)
OFFBOARD_PORT = 14540
#: UDP ports PX4 instance N binds (px4-rc.mavlink: offboard, GCS, onboard payload, gimbal links), + N
BOUND_PORTS = (14580, 18570, 14280, 13030)
#: instances 0..9 have their own offboard port (PX4 sends to 14549 from 10 on)
MAX_INSTANCES = 10
#: the SIH quad (airframe 10040)
SIH_ENV = {"PX4_SYS_AUTOSTART": "10040", "PX4_SIM_MODEL": "sihsim_quadx"}


def etc_dir(binary: str | Path) -> Path:
    """PX4's rootfs ``etc/`` beside the binary's ``bin/`` (as PX4's build leaves them)."""
    return Path(binary).expanduser().resolve().parent.parent / "etc"


def environment(home: tuple[float, float, float], speedup: float) -> dict[str, str]:
    """The variables one instance starts with: the SIH quad, its home (degrees, m AMSL), its speed."""
    env = dict(SIH_ENV, PX4_HOME_LAT=str(int(round(home[0] * 1e7))), PX4_HOME_LON=str(int(round(home[1] * 1e7))),
               PX4_HOME_ALT=f"{home[2]:g}")
    if speedup != 1.0:
        env["PX4_SIM_SPEED_FACTOR"] = f"{speedup:g}"
    return env


def command_line(binary: str | Path, instance: int) -> list[str]:
    """The px4 argument list of instance ``instance`` (no shell: ``-d``; the rootfs last)."""
    return [str(binary), "-i", str(instance), "-d", str(etc_dir(binary))]


def offboard_url(instance: int) -> str:
    """Where instance ``instance`` sends its offboard API traffic, as a link URL."""
    return f"udpin:127.0.0.1:{OFFBOARD_PORT + instance}"


def free_instance(taken: set[int]) -> int:
    """The lowest PX4 instance number not in ``taken`` whose UDP ports are free now (added to ``taken``)."""
    for n in range(MAX_INSTANCES):
        ports = [OFFBOARD_PORT + n] + [p + n for p in BOUND_PORTS]
        if n not in taken and all(bindable(p, socket.SOCK_DGRAM) for p in ports):
            taken.add(n)
            return n
    raise LaunchError(f"no free PX4 instance: instances 0..{MAX_INSTANCES - 1} all have ports in use "
                      f"(another PX4 or survnet run?)")


def stop(proc: subprocess.Popen) -> None:
    """Stop one px4 started in its own session: SIGINT to its process group (PX4 shuts down and
    exits 0), SIGKILL after 10 s."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=10.0)
    except (subprocess.TimeoutExpired, ProcessLookupError):
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=5.0)


@dataclass
class Px4Instance:
    """One running px4."""

    uav: int
    instance: int
    proc: subprocess.Popen
    workdir: Path

    @property
    def url(self) -> str:
        """Its offboard API link (survnet listens where PX4 sends)."""
        return offboard_url(self.instance)

    @property
    def log(self) -> Path:
        """Its stdout and stderr."""
        return self.workdir / "px4.log"


class Px4Fleet:
    """One px4 per UAV, started cold, watched, and stopped.

    Args:
        binary: path to ``px4`` (its ``etc/`` beside ``bin/``).
        uavs: the UAV ids flown by PX4; homes: each one's start corner (lat deg, lon deg, alt m AMSL).
        speedup: ``PX4_SIM_SPEED_FACTOR`` (``sitl.speedup``).
        workdir: each instance runs in ``workdir/uav<i>``.
        retries: starts of one instance before giving up; boot_timeout_s: wall seconds to its HEARTBEAT.
    """

    def __init__(self, binary: str | Path, uavs: list[int], homes: list[tuple[float, float, float]],
                 speedup: float, workdir: Path, retries: int = 3, boot_timeout_s: float = 30.0) -> None:
        self.binary = str(Path(binary).expanduser())
        if not (os.path.isfile(self.binary) and os.access(self.binary, os.X_OK)):
            raise LaunchError(f"--px4: {binary} is not an executable file (a PX4 SITL px4 binary)")
        if not etc_dir(self.binary).is_dir():
            raise LaunchError(f"--px4: no {etc_dir(self.binary)} beside {binary} (PX4's build leaves etc/ there)")
        self.uavs, self.homes = list(uavs), list(homes)
        self.speedup = speedup
        self.workdir = Path(workdir)
        self.retries = retries
        self.boot_timeout_s = boot_timeout_s
        self.instances: list[Px4Instance | None] = [None] * len(self.uavs)
        self.events: list[str] = []
        self._taken: set[int] = set()

    def start(self) -> dict[int, str]:
        """Start every instance (all at once, then each awaited); ``{uav: offboard URL}``.

        Raises:
            LaunchError: an instance died or gave no HEARTBEAT ``retries`` times.
        """
        def spawn(k: int) -> Px4Instance:  # a restart keeps its instance number (its ports are free again)
            old = self.instances[k]
            return self._spawn(k, old.instance if old is not None else free_instance(self._taken))

        start_all(self.instances, spawn, self._probe, self._stop,
                  lambda k: f"px4 {self.uavs[k]} (instance {self.instances[k].instance})", self.retries, self.events)
        return {inst.uav: inst.url for inst in self.instances}

    def _spawn(self, k: int, instance: int) -> Px4Instance:
        uav = self.uavs[k]
        wd = self.workdir / f"uav{uav}"
        wd.mkdir(parents=True, exist_ok=True)
        for saved in ("parameters.bson", "parameters_backup.bson", "dataman"):
            (wd / saved).unlink(missing_ok=True)  # a cold start: no parameters or missions of a run before
        cmd = command_line(self.binary, instance)
        env = environment(self.homes[k], self.speedup)
        (wd / "command.txt").write_text(" ".join(f"{k}={v}" for k, v in env.items()) + " " + " ".join(cmd) + "\n")
        with open(wd / "px4.log", "ab") as log:
            proc = subprocess.Popen(cmd, cwd=wd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    env={**os.environ, **env},
                                    start_new_session=True)  # Ctrl-C goes to survnet, which stops them
        return Px4Instance(uav, instance, proc, wd)

    def _probe(self, inst: Px4Instance) -> str | None:
        """Listen on its offboard port until a HEARTBEAT comes; None if it is up."""
        deadline = time.monotonic() + self.boot_timeout_s
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            try:
                sock.bind(("127.0.0.1", OFFBOARD_PORT + inst.instance))
            except OSError as exc:
                return f"cannot listen on udp {OFFBOARD_PORT + inst.instance}: {exc.strerror}"
            sock.settimeout(0.2)
            while True:
                if inst.proc.poll() is not None:
                    return f"exited with code {inst.proc.returncode} during boot: {tail(inst.log)}"
                if time.monotonic() > deadline:
                    return f"no HEARTBEAT on udp {OFFBOARD_PORT + inst.instance} within {self.boot_timeout_s:g} s: " \
                           f"{tail(inst.log)}"
                try:
                    data = sock.recv(65536)
                except socket.timeout:
                    continue
                except OSError:
                    continue
                if any(m.get_type() == "HEARTBEAT" for m in parser.parse_buffer(data) or []):
                    return None

    def died(self) -> list[str]:
        """One line for each instance that has exited (UAV, instance, code, tail of its output)."""
        return [f"px4 {inst.uav} (instance {inst.instance}) exited with code {inst.proc.returncode}: {tail(inst.log)}"
                for inst in self.instances if inst is not None and inst.proc.poll() is not None]

    @staticmethod
    def _stop(inst: Px4Instance | None) -> None:
        if inst is not None:
            stop(inst.proc)

    def stop(self) -> None:
        """Stop every instance (SIGINT to its process group, then SIGKILL after 10 s); idempotent."""
        for inst in self.instances:
            self._stop(inst)

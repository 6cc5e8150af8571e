"""The fleet's firmware profiles: everything the fleet does differently per autopilot family.

One object per firmware (:class:`ArduPilotFirmware`, :class:`Px4Firmware`), chosen per instance
with ``MockFleet(..., firmware="ardupilot" | "px4" | [..per instance..])``. Each says which
parameter table and boot profile its vehicles use, builds a vehicle with its channels, opens its
sockets and describes its endpoints. The fleet's loop (drain, physics, logic, streams, flush) is
the same for all: vehicles of either kind answer ``handle``, ``tick`` and ``send_due_streams``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot import boot as boot_profiles
from mock_autopilot import dynamics as dyn
from mock_autopilot.channel import Channel
from mock_autopilot.params import ARDUPILOT_TABLE, ParamStore, ParamTable
from mock_autopilot.px4 import boot as px4_boot
from mock_autopilot.px4 import params as px4_params
from mock_autopilot.px4.link import Px4Ports, Px4UdpLink
from mock_autopilot.px4.mavlink import GCS_LINK_STREAMS, ONBOARD_STREAMS, default_streams
from mock_autopilot.px4.vehicle import Px4Vehicle
from mock_autopilot.signing import Signing, SigningKeyFileError
from mock_autopilot.transport import TcpServer, UdpOut
from mock_autopilot.vehicle import Vehicle

#: SERIAL0, SERIAL1, SERIAL2 port offsets from 5760 + 10 * instance, as ArduPilot SITL.
SERIAL_OFFSETS = (0, 2, 3)
NAMES = ("ardupilot", "px4")


class FirmwareError(ValueError):
    """A firmware or boot profile that does not exist, or that does not fit the firmware."""


@dataclass
class Instance:
    """One vehicle and its sockets."""

    vehicle: object
    servers: list = field(default_factory=list)
    udp: list = field(default_factory=list)
    firmware: "ArduPilotFirmware | Px4Firmware | None" = None


class ArduPilotFirmware:
    """ArduCopter 4.7 SITL: TCP serial ports 5760+10i (+2, +3), signing, ArduCopter parameters."""

    name = "ardupilot"
    table: ParamTable = ARDUPILOT_TABLE
    sysid_param = "SYSID_THISMAV"

    def __init__(self, boot: "str | boot_profiles.BootProfile | None") -> None:
        try:
            self.boot = boot_profiles.profile("fast" if boot is None else boot)
        except ValueError as exc:
            raise FirmwareError(str(exc)) from None

    @property
    def param_defaults(self) -> dict[str, float]:
        return self.boot.param_defaults

    @staticmethod
    def dynamics(store: ParamStore) -> dyn.DynamicsParams:
        return dyn.DynamicsParams.from_arducopter(store.as_dict())

    def build(self, fleet, i: int, store: ParamStore) -> Instance:
        """Vehicle i with a channel per serial port and per ``--out``; SIM_SPEEDUP is the fleet's
        speed-up, as SITL sets it from ``--speedup``."""
        if not fleet.lockstep and "SIM_SPEEDUP" not in fleet.param_overrides:
            store.set("SIM_SPEEDUP", fleet.speedup, save=False)
        sysid = int(store[self.sysid_param])
        try:
            signing = Signing(f"{store.path}.key" if store.path else None)
        except SigningKeyFileError as exc:
            raise FirmwareError(str(exc)) from None
        names = [f"SERIAL{k}" for k in range(len(SERIAL_OFFSETS))]
        names += [f"UDP{k}" for k in range(len(fleet.out_specs))]
        channels = [Channel(name, sysid, link_index=k, signing=signing) for k, name in enumerate(names)]
        for ch in channels:
            ch.set_interval(mavlink2.MAVLINK_MSG_ID_HEARTBEAT, 1_000_000, 0)   # HEARTBEAT 1 Hz, unasked
        v = Vehicle(i, store, fleet.origin, channels, lambda: fleet.state, fleet.target,
                    fleet.epoch_unix_us, boot=self.boot, signing=signing)
        return Instance(v, firmware=self)

    def last_port(self, base_port: int, i: int) -> int:
        return base_port + 10 * i + max(SERIAL_OFFSETS)

    def open(self, fleet, i: int, inst: Instance) -> None:
        """SERIAL0..2 listening on base+10i (+2, +3) (base 0: free ports) and the UDP outputs."""
        v = inst.vehicle
        for k, off in enumerate(SERIAL_OFFSETS):
            port = 0 if fleet.base_port == 0 else fleet.base_port + 10 * i + off
            inst.servers.append(TcpServer(fleet.host, port, v.channels[k]))
        for k, spec in enumerate(fleet.out_specs):
            inst.udp.append(UdpOut(spec, v.channels[len(SERIAL_OFFSETS) + k], fleet.host))

    def endpoint(self, i: int, inst: Instance) -> dict[str, object]:
        d: dict[str, object] = {"instance": i, "sysid": inst.vehicle.sysid, "firmware": self.name}
        for k, srv in enumerate(inst.servers):
            d[f"serial{k}"] = srv.endpoint
            d[f"serial{k}_port"] = srv.port
        if inst.servers:
            d["url"] = inst.servers[0].endpoint
        d["udp"] = [u.endpoint for u in inst.udp]
        return d

    @staticmethod
    def describe(e: dict[str, object]) -> str:
        parts = [f"{e[f'serial{k}']} (SERIAL{k})" for k in range(len(SERIAL_OFFSETS)) if f"serial{k}" in e]
        parts += [f"{u} (out)" for u in e["udp"]]  # type: ignore[union-attr]
        return f"instance {e['instance']} sysid {e['sysid']}: " + " ".join(parts)


class Px4Firmware:
    """PX4 v1.15.2 SITL (SIH quad): UDP links as px4-rc.mavlink lays them out, PX4 parameters."""

    name = "px4"
    table: ParamTable = px4_params.TABLE
    sysid_param = px4_params.SYSID_PARAM

    def __init__(self, boot: "str | px4_boot.Px4BootProfile | None", ports: Px4Ports) -> None:
        try:
            self.boot = px4_boot.profile(boot)
        except ValueError as exc:
            raise FirmwareError(str(exc)) from None
        self.ports = ports

    @property
    def param_defaults(self) -> dict[str, float]:
        return self.boot.param_defaults

    @staticmethod
    def dynamics(store: ParamStore) -> dyn.DynamicsParams:
        return dyn.DynamicsParams.from_px4(store.as_dict())

    def build(self, fleet, i: int, store: ParamStore) -> Instance:
        """Vehicle i with its offboard (onboard-mode streams) and, if any, GCS (normal) link.

        A real-time fleet at a speed-up X is PX4 run with PX4_SIM_SPEED_FACTOR=X, whose rcS then sets
        COM_OF_LOSS_T to 0.5 x X (measured: 2.5 s of PX4's clock at 5x); unless it is set otherwise."""
        if not fleet.lockstep and fleet.speedup != 1.0 and "COM_OF_LOSS_T" not in fleet.param_overrides:
            store.set("COM_OF_LOSS_T", 0.5 * fleet.speedup, save=False)
        sysid = int(store[self.sysid_param])
        links = {"OFFBOARD": ONBOARD_STREAMS}
        if self.ports.gcs:
            links["GCS"] = GCS_LINK_STREAMS
        channels = [Channel(name, sysid, link_index=k) for k, name in enumerate(links)]
        v = Px4Vehicle(i, store, fleet.origin, channels, lambda: fleet.state, fleet.target,
                       fleet.epoch_unix_us, boot=self.boot)
        for ch, rates in zip(channels, links.values()):
            default_streams(ch, rates, v.mavlink_start_us())
            v.link_streams[ch.name] = rates
        return Instance(v, firmware=self)

    def last_port(self, base_port: int, i: int) -> int:
        p = self.ports
        return max(p.offboard_local_base + i if p.offboard_local_base else 0,
                   p.gcs_local_base + i if p.gcs and p.gcs_local_base else 0)

    def open(self, fleet, i: int, inst: Instance) -> None:
        """The offboard link on 14580+i sending to 14540+i, the GCS link on 18570+i sending to
        14550 (free ports and no destination with ``Px4Ports.free()``)."""
        p, v = self.ports, inst.vehicle
        local = p.offboard_local_base + i if p.offboard_local_base else 0
        inst.udp.append(Px4UdpLink(v.channels[0], fleet.host, local, p.offboard_remote(i)))
        if p.gcs:
            local = p.gcs_local_base + i if p.gcs_local_base else 0
            inst.udp.append(Px4UdpLink(v.channels[1], fleet.host, local, p.gcs_remote))

    def endpoint(self, i: int, inst: Instance) -> dict[str, object]:
        d: dict[str, object] = {"instance": i, "sysid": inst.vehicle.sysid, "firmware": self.name}
        names = ("offboard", "gcs")
        for name, link in zip(names, inst.udp):
            d[name] = link.endpoint
            d[f"{name}_port"] = link.port
            d[f"{name}_remote"] = None if link.partner is None else f"udp:{link.partner[0]}:{link.partner[1]}"
        if inst.udp:
            # a client sends here first (pymavlink udpout:, MAVSDK udpout://) and is answered
            d["url"] = f"udpout:{inst.udp[0].host}:{inst.udp[0].port}"
        d["udp"] = []
        return d

    @staticmethod
    def describe(e: dict[str, object]) -> str:
        parts = []
        for name in ("offboard", "gcs"):
            if name in e:
                to = e[f"{name}_remote"]
                parts.append(f"{e[name]} ({name}" + (f", sends to {to})" if to else ")"))
        return f"instance {e['instance']} sysid {e['sysid']} px4: " + " ".join(parts)


def resolve(firmware: "str | list[str] | tuple[str, ...]", n: int, boot, px4_ports: Px4Ports) -> list:
    """One firmware object per instance from a name or a per-instance list of names."""
    names = [firmware] * n if isinstance(firmware, str) else list(firmware)
    if len(names) != n:
        raise FirmwareError(f"firmware: {len(names)} names for {n} instance(s)")
    bad = [x for x in names if str(x).lower() not in NAMES]
    if bad:
        raise FirmwareError(f"firmware must be one of {list(NAMES)}, got {bad[0]!r}")
    made: dict[str, object] = {}
    out = []
    for x in names:
        key = str(x).lower()
        if key not in made:
            made[key] = ArduPilotFirmware(_boot_for(boot, key)) if key == "ardupilot" \
                else Px4Firmware(_boot_for(boot, key), px4_ports)
        out.append(made[key])
    return out


def _boot_for(boot, firmware: str):
    """A fleet-wide boot choice for one firmware: None = that firmware's default ("fast" for
    ArduPilot, "px4" for PX4); "fast" for both; "measured" each its own measured one; "ardupilot" /
    "px4" only for their own."""
    if boot is None or isinstance(boot, (boot_profiles.BootProfile, px4_boot.Px4BootProfile)):
        if isinstance(boot, boot_profiles.BootProfile) and firmware != "ardupilot" or \
                isinstance(boot, px4_boot.Px4BootProfile) and firmware != "px4":
            raise FirmwareError(f"boot profile {boot.name!r} is not a {firmware} boot profile")
        return boot
    key = str(boot).lower()
    if key == "fast":
        return key
    if key == "measured":  # each firmware's own measured boot (a mixed fleet)
        return "ardupilot" if firmware == "ardupilot" else "px4"
    if key == firmware or (key in boot_profiles.PROFILES and firmware == "ardupilot"):
        return key
    allowed = sorted(set(boot_profiles.PROFILES) | set(px4_boot.PROFILES))
    if key not in allowed:
        raise FirmwareError(f"boot profile must be one of {allowed}, got {boot!r}")
    raise FirmwareError(f"boot profile {key!r} is not for {firmware} vehicles (use \"fast\" or \"{firmware}\")")

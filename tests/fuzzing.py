"""Hostile MAVLink input and the receive paths it is thrown at (tests/test_fuzz_receive.py,
benchmarks/fuzz_campaign.py).

Frames are built straight from each message's wire layout (pymavlink's ``unpacker`` format), so
any field can take any value its type can hold, NaN, +-inf and extremes included, with the right
CRC: the receivers see well-formed frames carrying hostile values, not just noise. The mix
(:class:`FrameGen`): random bytes, valid frames with random or extreme fields, truncated frames,
interleaved frames, MAVLink 1.

Each receive path is a :class:`Target`: ``feed(bytes)`` hands it hostile bytes the way it gets
them in a run and raises :class:`Crash` on anything that would stop or corrupt it (an exception,
a handler error the mock swallowed and counted, a NaN let through where the bridge filters
them, a non-finite vehicle state); ``answering()`` checks it still does its job for a valid
client afterwards.
"""

from __future__ import annotations

import math
import random
import re
import socket
import threading
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as m

try:
    from fastcrc.crc16 import mcrf4xx
except ImportError:  # pragma: no cover
    def mcrf4xx(data: bytes) -> int:
        return m.x25crc(data).crc

#: Float values that break careless code (NaN, infinities, huge, denormal, signed zero).
WEIRD_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 3.4e38, -3.4e38, 1e-45, 1e9, -1e9,
                21196.0, 176.0, 400.0, 0.5, 65535.0, 2.0 ** 31)
_INT_RANGES = {"b": (-128, 127), "B": (0, 255), "h": (-2 ** 15, 2 ** 15 - 1), "H": (0, 2 ** 16 - 1),
               "i": (-2 ** 31, 2 ** 31 - 1), "I": (0, 2 ** 32 - 1), "q": (-2 ** 63, 2 ** 63 - 1),
               "Q": (0, 2 ** 64 - 1)}
_CODE = re.compile(r"(\d*)([a-zA-Z])")


class Crash(AssertionError):
    """A receive path failed on hostile input (what a campaign counts as a crash)."""


def layout(cls) -> list[tuple[str, int]]:
    """The payload's struct codes in wire order: (code, count); ``s`` with count = one string."""
    return [(c, int(n) if n else 1) for n, c in _CODE.findall(cls.unpacker.format[1:])]


def payload(cls, values: list) -> bytes:
    """Pack ``values`` (one per struct item of :func:`layout`, strings as bytes) into a payload."""
    return cls.unpacker.pack(*values)


def v2_frame(msgid: int, body: bytes, sysid: int = 77, compid: int = 1, seq: int = 0, crc_extra: int | None = None,
             truncate: bool = True) -> bytes:
    """An unsigned MAVLink 2 frame with a good CRC (trailing zero bytes cut as MAVLink 2 senders do)."""
    if truncate:
        body = body.rstrip(b"\0") or body[:1]
    hdr = bytes((len(body), 0, 0, seq & 0xFF, sysid & 0xFF, compid & 0xFF, msgid & 0xFF, (msgid >> 8) & 0xFF,
                 msgid >> 16))
    extra = m.mavlink_map[msgid].crc_extra if crc_extra is None else crc_extra
    crc = mcrf4xx(hdr + body + bytes((extra,)))
    return b"\xfd" + hdr + body + bytes((crc & 0xFF, crc >> 8))


def v1_frame(msgid: int, body: bytes, sysid: int = 77, compid: int = 1, seq: int = 0) -> bytes:
    """A MAVLink 1 frame (msgid < 256) with a good CRC."""
    hdr = bytes((len(body), seq & 0xFF, sysid & 0xFF, compid & 0xFF, msgid))
    crc = mcrf4xx(hdr + body + bytes((m.mavlink_map[msgid].crc_extra,)))
    return b"\xfe" + hdr + body + bytes((crc & 0xFF, crc >> 8))


def heartbeat(sysid: int = 255, compid: int = 190) -> bytes:
    """A valid GCS HEARTBEAT frame."""
    return m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(m.MAVLink(None, srcSystem=sysid, srcComponent=compid))


# ---- the numpy generator of the campaign ------------------------------------------------------

class FrameGen:
    """Hostile frames, fast (Python's ``random.Random``, no pymavlink objects).

    Args:
        seed: the generator's seed (the campaign is reproducible).
        msg_ids: message ids the valid frames are drawn from (the receiver's interesting ones),
            with a share of any id of the dialect mixed in.
        sysids: sender ids to pick from (a receiver may only act on some).
    """

    KINDS = ("random_bytes", "random_fields", "extreme_fields", "truncated", "interleaved", "mavlink1")
    WEIGHTS = (0.15, 0.30, 0.25, 0.10, 0.10, 0.10)

    def __init__(self, seed: int, msg_ids, sysids=(77,), signers=()) -> None:
        self.rng = random.Random(seed)
        # LinkSigning objects; with any, 60% of valid frames are signed by one of them (the right
        # key and a wrong one, for a path that requires signatures): no RNG drawn without them
        self.signers = list(signers)
        self.ids = [i for i in msg_ids if i in m.mavlink_map] or sorted(m.mavlink_map)
        self.v1_ids = [i for i in self.ids if i < 256] or [0]
        self.all_ids = sorted(m.mavlink_map)
        self.sysids = list(sysids)
        self.counts = dict.fromkeys(self.KINDS, 0)
        self._layouts: dict = {}

    def _cls(self):
        r = self.rng
        pool = self.ids if r.random() < 0.8 else self.all_ids
        return m.mavlink_map[r.choice(pool)]

    def _value(self, code: str, n: int):
        r = self.rng
        if code == "s":
            return r.randbytes(r.randint(0, n))
        if code in "fd":
            if r.random() < 0.6:
                return r.choice(WEIRD_FLOATS)
            return r.gauss(0.0, 10.0 ** r.randint(0, 7))
        lo, hi = _INT_RANGES[code]
        if r.random() < 0.3:
            return r.choice((lo, hi, 0, 1, -1 if lo < 0 else 2))
        return r.randint(lo, hi)

    def extreme(self) -> bytes:
        """A valid frame, every field from the type's extremes, NaN/inf or a wide random draw."""
        cls = self._cls()
        lay = self._layouts.get(cls)
        if lay is None:
            lay = self._layouts[cls] = layout(cls)
        vals = []
        for code, n in lay:
            if code == "s":
                vals.append(self._value(code, n))
            else:
                vals.extend(self._value(code, 1) for _ in range(n))
        return self._wrap(cls, payload(cls, vals))

    def random_fields(self) -> bytes:
        """A valid frame whose payload is random bytes (any length up to the message's)."""
        cls = self._cls()
        return self._wrap(cls, self.rng.randbytes(self.rng.randint(1, cls.unpacker.size)))

    def _wrap(self, cls, body: bytes) -> bytes:
        r = self.rng
        sysid = r.choice(self.sysids) if r.random() < 0.9 else r.randrange(256)
        frame = v2_frame(cls.id, body, sysid, r.randrange(256), r.randrange(256), cls.crc_extra)
        if self.signers and r.random() < 0.6:
            frame = r.choice(self.signers).sign(frame)
        return frame

    def one(self) -> tuple[str, bytes]:
        """One item of the mix: (kind, bytes)."""
        r = self.rng
        kind = r.choices(self.KINDS, self.WEIGHTS)[0]
        self.counts[kind] += 1
        if kind == "random_bytes":
            out = r.randbytes(r.randint(1, 300))
            if r.random() < 0.5:  # a plausible magic first, so the parser commits to a length
                out = r.choice((b"\xfd", b"\xfe")) + out
            return kind, out
        if kind == "random_fields":
            return kind, self.random_fields()
        if kind == "extreme_fields":
            return kind, self.extreme()
        if kind == "truncated":
            f = self.extreme() if r.random() < 0.5 else self.random_fields()
            return kind, f[:r.randint(1, len(f) - 1)]
        if kind == "interleaved":
            a, b = self.extreme(), self.random_fields()
            cut = r.randint(1, len(a) - 1)
            return kind, a[:cut] + b + a[cut:]  # b inside a: a is broken, b must survive
        cls = m.mavlink_map[r.choice(self.v1_ids)]
        body = r.randbytes(cls.unpacker.size)
        return kind, v1_frame(cls.id, body, r.randrange(256), r.randrange(256), r.randrange(256))

    def chunk(self, n: int) -> bytes:
        """``n`` items of the mix, back to back."""
        return b"".join(self.one()[1] for _ in range(n))


# ---- receive paths ---------------------------------------------------------------------------

class Target:
    """One receive path: ``feed`` hostile bytes, ``answering`` afterwards, ``close``."""

    name = "target"
    #: message ids worth aiming at (what the path acts on)
    msg_ids: tuple[int, ...] = ()
    sysids: tuple[int, ...] = (77,)
    signers: tuple = ()  # for FrameGen: who signs the valid frames (signed paths)

    def feed(self, data: bytes) -> None:
        raise NotImplementedError

    def settle(self) -> None:
        """Let the path's time pass (ticks, service loops) after a batch."""

    def answering(self) -> bool:
        raise NotImplementedError

    def close(self) -> None:
        """Release sockets and threads."""


def _nan_free(msg) -> bool:
    from bridge.sitl.mavlink import codec

    if msg.get_type() == "ADSB_BATCH":
        f = msg.fields()  # integers only; must decode
        return len(f.icao) == len(msg)
    return codec._finite_fields(msg)  # noqa: SLF001 - the bridge's own rule


class DecoderTarget(Target):
    """``bridge.sitl.mavlink.codec.FastDecoder.feed``, the bytes split anywhere (signed: with a required key)."""

    msg_ids = (m.MAVLINK_MSG_ID_ADSB_VEHICLE, m.MAVLINK_MSG_ID_LOCAL_POSITION_NED, m.MAVLINK_MSG_ID_NAMED_VALUE_INT,
               m.MAVLINK_MSG_ID_SYSTEM_TIME, m.MAVLINK_MSG_ID_HEARTBEAT, m.MAVLINK_MSG_ID_COMMAND_ACK,
               m.MAVLINK_MSG_ID_STATUSTEXT, m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, m.MAVLINK_MSG_ID_HOME_POSITION,
               m.MAVLINK_MSG_ID_SYS_STATUS, m.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)

    def __init__(self, signed: bool = False, seed: int = 0) -> None:
        from bridge.forms.key_file import passphrase_to_key
        from bridge.sitl.mavlink import codec, signing

        self.name = "decoder-signed" if signed else "decoder"
        self.dec = codec.FastDecoder()
        self._rng = np.random.default_rng(seed)
        self._signer = None
        if signed:
            key = passphrase_to_key("fuzz-campaign-key-0123456789")
            self.dec.signing = signing.LinkSigning(key, 0, require=True)
            self._signer = signing.LinkSigning(key, 5)
            # the right key (on two streams) and a wrong one sign the campaign's valid frames
            self.signers = (signing.LinkSigning(key, 6), signing.LinkSigning(key, 7),
                            signing.LinkSigning(passphrase_to_key("a-wrong-key-for-the-fuzzer"), 6))
        self.messages = 0

    def feed(self, data: bytes) -> None:
        cuts = np.sort(self._rng.integers(0, len(data) + 1, 3)) if data else []
        start = 0
        for c in list(cuts) + [len(data)]:
            for msg in self.dec.feed(data[start:c]):
                self.messages += 1
                if not _nan_free(msg):
                    raise Crash(f"{self.name}: a non-finite field got through: {msg}")
            start = c

    def answering(self) -> bool:
        hb = heartbeat()
        if self._signer is not None:
            hb = self._signer.sign(hb)
        # enough heartbeats to outlast any partial frame left in the buffer (<= 280 bytes)
        frames = hb + b"".join((self._signer.sign(heartbeat()) if self._signer else hb) for _ in range(16))
        return any(x.get_type() == "HEARTBEAT" for x in self.dec.feed(frames))


class MockVehicleTarget(Target):
    """The mock's receive path: one SERIAL0 connection's parser and the vehicle's handlers (in-process,
    the same calls its TCP server makes), the fleet ticking; a real TCP GCS checks it still answers.

    SERIAL0 so that a fuzzed SETUP_SIGNING (random key) cannot blind the rest of the campaign:
    SERIAL0 accepts unsigned frames by design.
    """

    name = "mock-vehicle"

    def __init__(self) -> None:
        from mock_autopilot import MockFleet
        from mock_autopilot import codec as mcodec
        from mock_autopilot.dispatch import INCOMING

        self.msg_ids = tuple(sorted(INCOMING.keys()))
        self.sysids = (255, 77, 1)
        self._parse = mcodec.parse
        self.fleet = MockFleet(1, base_port=0, lockstep=True, boot="fast")
        self.fleet.start()
        self.v = self.fleet.vehicles[0]
        self.ch = self.v.channels[0]
        self.parser = self.ch.new_parser()
        self.gcs = socket.create_connection(("127.0.0.1", self.fleet.endpoints()[0]["serial0_port"]), timeout=5)
        self.gcs.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.gcs.setblocking(False)
        self.gcs_parser = m.MAVLink(None)
        self.gcs_parser.robust_parsing = True
        self.gcs_mav = m.MAVLink(None, srcSystem=255, srcComponent=190)
        self._n = 0
        self.fleet.advance(3.0)
        self._drain()

    def _drain(self) -> list:
        out = []
        while True:
            try:
                data = self.gcs.recv(1 << 20)
            except (BlockingIOError, InterruptedError):
                return out
            if not data:
                raise Crash("mock-vehicle: the checker's connection was closed")
            out += [x for x in (self.gcs_parser.parse_buffer(data) or []) if x.get_type() != "BAD_DATA"]

    def feed(self, data: bytes) -> None:
        errors = self.v.handler_errors
        for msg in self._parse(self.parser, data):
            self.v.handle(msg, self.ch)
        if self.v.handler_errors != errors:
            raise Crash(f"mock-vehicle: {self.v.handler_errors - errors} handler error(s) (swallowed by the mock)")

    def settle(self) -> None:
        self._n += 1
        self.fleet.advance(0.05)
        st = self.fleet.state
        if not (np.isfinite(st.position_ned_m).all() and np.isfinite(st.velocity_ned_m_s).all()):
            raise Crash("mock-vehicle: non-finite vehicle state")
        if self._n % 20 == 0:
            self._drain()  # keep the checker's socket from filling

    def answering(self) -> bool:
        """A broadcast COMMAND_LONG REQUEST_MESSAGE(AUTOPILOT_VERSION) is ACKed and HEARTBEATs flow,
        within 60 s of simulated time (a fuzzed reboot command takes a few seconds)."""
        self._drain()
        ok_ack = ok_hb = False
        for _ in range(600):
            if not ok_ack:
                self.gcs.sendall(m.MAVLink_command_long_message(0, 0, m.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0,
                                                                0).pack(self.gcs_mav))
            self.fleet.advance(0.1)
            for x in self._drain():
                if x.get_type() == "COMMAND_ACK" and x.command == m.MAV_CMD_REQUEST_MESSAGE:
                    ok_ack = True
                elif x.get_type() == "HEARTBEAT":
                    ok_hb = True
            if ok_ack and ok_hb:
                return True
        return False

    def close(self) -> None:
        self.gcs.close()
        self.fleet.close()


class _ServerTarget(Target):
    """A world server (ground station or radio hub) with one identified and one anonymous fuzzing
    client over loopback TCP; ``service()`` after every batch, as the engine calls it each step."""

    sysids = (1, 2, 77)

    def __init__(self) -> None:
        self.reconnects = 0
        self.fuzz_known = self._fuzz_client(True)
        self.fuzz_anon = self._fuzz_client(False)
        self._flip = False

    def _fuzz_client(self, identified: bool) -> socket.socket:
        s = socket.create_connection(("127.0.0.1", self.srv.server.port))
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        if identified:  # as UAV 0's planner: its messages reach the handlers
            s.sendall(heartbeat(1, 191))
            self._wait_service(lambda: 0 in self.srv.links)
        return s

    def _wait_service(self, done, timeout_s: float = 5.0) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self._service()
            if done():
                return True
            time.sleep(0.002)
        return done()

    def _service(self) -> None:
        self.srv.service()

    def feed(self, data: bytes) -> None:
        self._flip = not self._flip
        sock = self.fuzz_known if self._flip else self.fuzz_anon
        try:
            sock.sendall(data)
        except OSError:
            # By design a HEARTBEAT from UAV k's sysid on another link replaces UAV k's link (a
            # restarted planner), closing the old one: what an unsigned world allows anyone to do
            # and a signed one only key holders. Not a crash: the fuzzing client reconnects.
            sock.close()
            self.reconnects += 1
            sock = self._fuzz_client(self._flip)
            if self._flip:
                self.fuzz_known = sock
            else:
                self.fuzz_anon = sock
            sock.sendall(data)  # the batch the old connection lost
        self._service()

    def settle(self) -> None:
        self._service()

    def _client(self, sysid: int):
        from bridge.sitl.mavlink import codec
        from bridge.sitl.mavlink.link import connect

        return connect(self.srv.url, sysid, codec.PLANNER_COMPID, time.monotonic, 5.0)

    def close(self) -> None:
        self.fuzz_known.close()
        self.fuzz_anon.close()
        self.srv.close()


class GroundStationTarget(_ServerTarget):
    """``bridge.sitl.ground_station.GroundStation`` (planners' HEARTBEAT, NAMED_VALUE_INT replies)."""

    name = "ground-station"
    msg_ids = (m.MAVLINK_MSG_ID_HEARTBEAT, m.MAVLINK_MSG_ID_NAMED_VALUE_INT, m.MAVLINK_MSG_ID_SYSTEM_TIME)

    def __init__(self) -> None:
        from bridge.sitl.ground_station import GroundStation

        self.srv = GroundStation(None, None, time.monotonic)  # model/origin: only publish() needs them
        super().__init__()

    def answering(self) -> bool:
        """A new planner (UAV 7) joins, its reply is kept, and what the station sends reaches it."""
        from bridge.sitl.mavlink import codec

        link = self._client(8)
        try:
            link.send(codec.heartbeat_gcs())
            link.send(codec.sync_message(codec.SYNC_CFG, 42, 0))
            if not self._wait_service(lambda: any(r.value == 42 for r in self.srv.replies.get(7, []))):
                return False
            self.srv.send_to(7, codec.marker_message(1234))
            end = time.monotonic() + 5.0
            while time.monotonic() < end:
                if any(x.get_type() == "SYSTEM_TIME" for x in link.poll(0.01)):
                    return True
            return False
        finally:
            link.close()
            self.srv.drop(7)
            self.srv.replies.pop(7, None)


class RadioHubTarget(_ServerTarget):
    """``bridge.sitl.radio_hub.RadioHub`` (planners' broadcasts: LOCAL_POSITION_NED + NAMED_VALUE_INT)."""

    name = "radio-hub"
    msg_ids = (m.MAVLINK_MSG_ID_HEARTBEAT, m.MAVLINK_MSG_ID_NAMED_VALUE_INT, m.MAVLINK_MSG_ID_LOCAL_POSITION_NED)

    def __init__(self) -> None:
        from bridge.sitl.radio_hub import RadioHub

        self.srv = RadioHub(None, time.monotonic)  # model: only relay() needs it
        super().__init__()

    def settle(self) -> None:
        self._service()
        self.srv.inbox.clear()  # relay() empties it each step (its model is not needed here)

    def answering(self) -> bool:
        """A new planner (UAV 7) joins and its broadcast pair is collected."""
        from bridge.sitl.mavlink import codec, framing

        link = self._client(8)
        try:
            link.send(codec.heartbeat_gcs())
            link.send_frames([framing.pack(link._enc, x)  # noqa: SLF001
                              for x in codec.broadcast_messages(5000, np.array([1.0, 2.0]), np.zeros(2), 10.0, 3)])
            return self._wait_service(lambda: self.srv.inbox.get(7, (None,))[0] == 5000)
        finally:
            link.close()
            self.srv.drop(7)


class LockstepPortTarget(Target):
    """The mock's lockstep control port (line protocol over TCP, ``serve_forever`` in a thread)."""

    name = "lockstep-port"

    WORDS = ("step", "time", "quit", "STEP", "step step", "", " ", "\t", "\r", "\x00", "ok", "err")
    NUMBERS = ("nan", "inf", "-inf", "-1", "0", "0.001", "0.05", "1e400", "1e8", "9e18", "-0", "0x10", "1_0",
               "\u0661", "0.1", "1e-320", "", "abc")

    def __init__(self, seed: int = 0) -> None:
        from mock_autopilot import MockFleet

        self.rng = np.random.default_rng(seed)
        self.fleet = MockFleet(1, base_port=0, lockstep=True, boot="fast")
        self.fleet.start(lockstep_port=0)
        self.port = self.fleet.control.port
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()
        self.sock = None
        self.reconnects = -1
        self._connect()

    def _serve(self) -> None:
        try:
            self.fleet.serve_forever()
        except BaseException as exc:  # noqa: BLE001 - recorded as the crash
            self.error = exc

    def _connect(self) -> None:
        if self.sock is not None:
            self.sock.close()
        self.sock = socket.create_connection(("127.0.0.1", self.port), timeout=5)
        self.sock.setblocking(False)
        self.reconnects += 1

    def lines(self, n: int) -> bytes:
        """``n`` hostile lines (garbage, edge numbers, valid small steps; no 'quit')."""
        r = self.rng
        out = []
        for _ in range(n):
            u = r.random()
            if u < 0.3:
                raw = bytes(r.integers(0, 256, int(r.integers(0, 80)), dtype=np.uint8)).replace(b"\n", b" ")
                out.append(raw)
            elif u < 0.9:
                w = self.WORDS[int(r.integers(len(self.WORDS)))]
                if w.strip().lower() == "quit":
                    w = "quit now"  # 'quit' alone would end the loop: a valid command, not a fuzz case
                words = [w] + [self.NUMBERS[int(r.integers(len(self.NUMBERS)))] for _ in range(int(r.integers(0, 3)))]
                out.append(" ".join(words).encode("utf-8", "replace"))
            else:
                out.append(f"step {float(r.choice([0.0, 0.001, 0.02, 0.1])):g}".encode())
        return b"\n".join(out) + b"\n"

    def feed(self, data: bytes) -> None:
        if self.error is not None or not self.thread.is_alive():
            raise Crash(f"lockstep-port: serve loop died: {self.error!r}")
        try:
            self.sock.sendall(data)
            self._read()
        except OSError:
            self._connect()  # dropped (junk, not reading): a new controller, as a client would

    def _read(self) -> None:
        while True:
            try:
                if not self.sock.recv(1 << 16):
                    raise ConnectionResetError
            except (BlockingIOError, InterruptedError):
                return

    def answering(self) -> bool:
        """A new controller's ``time`` is answered ``ok N`` within 5 wall s."""
        if self.error is not None or not self.thread.is_alive():
            return False
        with socket.create_connection(("127.0.0.1", self.port), timeout=5) as s:
            s.sendall(b"time\n")
            buf = b""
            end = time.monotonic() + 5.0
            while b"\n" not in buf and time.monotonic() < end:
                try:
                    buf += s.recv(256)
                except socket.timeout:
                    break
            return buf.startswith(b"ok ")

    def close(self) -> None:
        self.fleet.stop()
        self.thread.join(timeout=5)
        if self.sock is not None:
            self.sock.close()
        self.fleet.close()


def rss_kib() -> int:
    """This process's resident set size (KiB), from /proc (0 where there is none)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


__all__ = ["Crash", "FrameGen", "DecoderTarget", "MockVehicleTarget", "GroundStationTarget", "RadioHubTarget",
           "LockstepPortTarget", "layout", "payload", "v2_frame", "v1_frame", "heartbeat", "rss_kib"]

"""MAVLink 2 signing of the bridge's links: the key file, frame signing and signature checks.

Key file (``survnet keys new FILE``, ``sitl.signing.key_file``): one line, a passphrase of 16-200
printable ASCII characters without spaces; the 32-byte secret key is its SHA-256, exactly what
MAVProxy's ``signing`` module does with ``signing setup PASSPHRASE`` / ``signing key PASSPHRASE``
(``passphrase_to_key``). ``survnet keys new`` writes 64 random hex digits (256 bits), mode 0600,
and never overwrites a file. A user flies the same vehicle from MAVProxy with
``signing key $(cat FILE)``.

Frames (:class:`LinkSigning`): every frame a signed link sends is signed at the link (so the
ground station's pre-packed ADSB_VEHICLE frames are signed too): incompat flag 0x01, CRC
recomputed, link id, a 48-bit timestamp in 10 us units since 2015-01-01 00:00 UTC (wall time,
strictly increasing per link), and the first 6 bytes of SHA-256(key + frame). Received frames
are checked as ArduPilot's ``mavlink_signature_check`` does (pymavlink's ``check_signature``):
right key, and a timestamp newer than the last one seen on that (link id, sysid, compid) stream,
or, for a new stream, at most one minute older than this link's own timestamp. Unlike pymavlink,
the stream's timestamp is updated only *after* the signature matched, so a forged frame with a
far-future timestamp cannot lock out the real sender.

Where it is required: the world's servers (ground station, radio hub) and the planners' ground
and radio links require signatures from the first frame; the autopilot link signs from the first
frame but accepts unsigned frames until :func:`setup_autopilot` (called from
``VehicleClient.prepare`` right after the first HEARTBEAT, before any command) has sent
SETUP_SIGNING and seen a validly signed frame come back; from then on it requires them too.
"""

from __future__ import annotations

import hashlib
import struct
import time
from typing import Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.forms.key_file import read_key
from mock_autopilot.codec import mcrf4xx  # CRC-16/MCRF4XX: the one copy (fastcrc, pymavlink's fallback)

#: 2015-01-01 00:00:00 UTC as Unix seconds: the MAVLink 2 signing epoch.
EPOCH_2015_UNIX_S = 1420070400
#: A new stream's timestamp may lag this link's own by at most this (10 us units = 60 s).
NEW_STREAM_WINDOW = 6000 * 1000
#: Streams (link id, sysid, compid) one link tracks at most (the oldest is forgotten); one link has
#: one or two senders, so a full table means a key holder forging identities (the fuzz campaign grew
#: an unbounded table by ~4 MB per million frames).
MAX_STREAMS = 64
#: Link ids (the signature's link byte) of the bridge's three kinds of link.
LINK_ID_AUTOPILOT, LINK_ID_GROUND, LINK_ID_RADIO = 0, 1, 2


def timestamp_now() -> int:
    """Now as a MAVLink 2 signing timestamp (10 us units since 2015-01-01 UTC)."""
    return max(0, int((time.time() - EPOCH_2015_UNIX_S) * 100_000))


_TS = struct.Struct("<Q")


class LinkSigning:
    """One link's signing: signs what it sends, checks what it receives.

    Args:
        key: the 32-byte secret key.
        link_id: the link byte of outgoing signatures (``LINK_ID_*``).
        require: drop unsigned and badly signed frames (else accept them, checking any signature
            only to learn :attr:`peer_signed`).

    Attributes:
        timestamp: the last timestamp sent (10 us units since 2015).
        peer_signed: a frame with a valid signature has arrived.
        rejected: frames dropped for their signature (unsigned, wrong key, replayed).
    """

    def __init__(self, key: bytes, link_id: int, require: bool = True) -> None:
        if len(key) != 32:
            raise ValueError("a MAVLink 2 signing key is 32 bytes")
        self.key = bytes(key)
        self._keyed = hashlib.sha256(self.key)  # copied per frame: the key's block hashed once
        self.link_id = link_id & 0xFF
        self.require = require
        self.timestamp = timestamp_now()
        self.streams: dict[tuple[int, int, int], int] = {}
        self.peer_signed = False
        self.rejected = 0

    def next_timestamp(self) -> int:
        """A timestamp later than every one sent before, and not behind the wall clock."""
        self.timestamp = max(self.timestamp + 1, timestamp_now())
        return self.timestamp

    def sign(self, frame: bytes) -> bytes:
        """The signed form of one unsigned MAVLink 2 frame (already signed frames pass unchanged)."""
        if frame[0] != 0xFD or frame[2] & 0x01:
            return frame
        ln = frame[1]
        msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
        body = bytearray(frame[:10 + ln])
        body[2] |= 0x01
        crc = mcrf4xx(bytes(body[1:]) + bytes([_crc_extra(msgid)]))
        body += bytes((crc & 0xFF, crc >> 8, self.link_id))
        body += _TS.pack(self.next_timestamp())[:6]
        h = self._keyed.copy()
        h.update(body)
        body += h.digest()[:6]
        return bytes(body)

    def accept(self, frame) -> bool:
        """Whether a received whole frame (CRC already good) may be used; updates the stream table.

        A signed frame is valid with the right key and a fresh timestamp (module doc); invalid or
        unsigned frames are accepted only when not :attr:`require`.
        """
        if frame[0] == 0xFD and frame[2] & 0x01 and len(frame) >= 25:
            if self._valid(frame):
                self.peer_signed = True
                return True
        if self.require:
            self.rejected += 1
            return False
        return True

    def _valid(self, frame) -> bool:
        sig = bytes(frame[-6:])
        h = self._keyed.copy()
        h.update(frame[:-6])
        if h.digest()[:6] != sig:
            return False
        ts = _TS.unpack(bytes(frame[-12:-6]) + b"\0\0")[0]
        stream = (frame[-13], frame[5], frame[6])
        last = self.streams.get(stream)
        if last is not None:
            if ts <= last:
                return False
        elif ts + NEW_STREAM_WINDOW < self.timestamp:
            return False
        elif len(self.streams) >= MAX_STREAMS:
            # Full: forget the oldest stream rather than refuse the new one (ArduPilot refuses,
            # which lets a key holder forging identities lock the real peer out; only key holders
            # can add streams here, as the signature is checked first).
            del self.streams[next(iter(self.streams))]
        self.streams[stream] = ts
        return True


def _crc_extra(msgid: int) -> int:
    cls = mavlink.mavlink_map.get(msgid)
    if cls is None:
        raise ValueError(f"cannot sign message id {msgid}: not in the dialect")
    return cls.crc_extra


def crc_ok(frame) -> bool:
    """True when a whole MAVLink 2 frame's CRC (with its message's crc_extra) is right."""
    cls = mavlink.mavlink_map.get(frame[7] | (frame[8] << 8) | (frame[9] << 16))
    if cls is None:
        return False
    ln = frame[1]
    return mcrf4xx(bytes(frame[1:10 + ln]) + bytes([cls.crc_extra])) == frame[10 + ln] | (frame[11 + ln] << 8)


class SigningSetupError(RuntimeError):
    """The autopilot cannot be made to sign with our key (armed, or another key on SERIAL1/2)."""


def setup_autopilot(client) -> Iterator[None]:
    """Give the autopilot our key (SETUP_SIGNING) and require signed frames from it from then on.

    Called from ``VehicleClient.prepare`` after the first HEARTBEAT and before any command, so
    the vehicle is still disarmed (ArduPilot refuses SETUP_SIGNING when armed). An autopilot whose
    frames already carry our signature (a planner restarted mid-flight) is only required to keep
    doing so. SETUP_SIGNING carries no ACK: it is re-sent each second of autopilot time until a
    validly signed frame arrives, up to ``command_timeout_s``. Send it on SERIAL0 (TCP 5760+10i),
    which accepts unsigned frames; SERIAL1/2 accept it only signed with the key already set.

    Raises:
        SigningSetupError: armed and not signing with our key, or no signed frame in time.
    """
    sig: LinkSigning | None = client.link.signing
    if sig is None:
        return
    if sig.peer_signed:
        sig.require = True
        return
    if client.armed:
        raise SigningSetupError(f"{client.link.name}: the autopilot is armed and does not sign with our key; "
                                "ArduPilot refuses SETUP_SIGNING while armed (land and disarm first)")
    deadline = client.autopilot_now() + client.cfg.command_timeout_s
    while not sig.peer_signed:
        client.link.send(mavlink.MAVLink_setup_signing_message(client.target_system, 0, list(sig.key),
                                                               sig.next_timestamp()))
        resend = client.autopilot_now() + 1.0
        while not sig.peer_signed and client.autopilot_now() < resend:
            yield
            client.pump()
        if not sig.peer_signed and client.autopilot_now() > deadline:
            texts = f" (last text {client.statustext[-1]!r})" if client.statustext else ""
            raise SigningSetupError(f"{client.link.name}: no frame signed with our key within "
                                    f"{client.cfg.command_timeout_s:g} s of SETUP_SIGNING{texts}; on SERIAL1/2 "
                                    "with another key set, connect to SERIAL0 (TCP 5760+10i) or clear the key")
    sig.require = True


def scenario_key(scenario) -> bytes | None:
    """The secret key of ``sitl.signing.key_file`` (None: the run's links are unsigned)."""
    path = scenario.sitl.signing.key_file
    return read_key(path) if path else None


def sign_planner_links(key: bytes | None, autopilot, ground, radio) -> None:
    """Sign one planner's three links (any may be None): the autopilot link requires signatures
    only after :func:`setup_autopilot`, the world's links from the first frame."""
    if key is None:
        return
    if autopilot is not None:
        autopilot.sign_with(key, LINK_ID_AUTOPILOT, require=False)
    if ground is not None:
        ground.sign_with(key, LINK_ID_GROUND)
    if radio is not None:
        radio.sign_with(key, LINK_ID_RADIO)


def sign_world_servers(key: bytes | None, ground_station, radio_hub) -> None:
    """Make the ground station's and the radio hub's servers sign and require signatures."""
    if key is None:
        return
    ground_station.server.sign_with(key, LINK_ID_GROUND)
    radio_hub.server.sign_with(key, LINK_ID_RADIO)

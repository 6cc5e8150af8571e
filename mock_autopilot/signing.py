"""MAVLink 2 signing as ArduPilot does it (libraries/GCS_MAVLink/GCS_Signing.cpp).

* SETUP_SIGNING (from any link, while disarmed) stores the 32-byte key and the initial
  timestamp and loads them on every link; an all-zero key with timestamp 0 turns signing
  off. Armed: refused with "ERROR: Won't setup signing when armed" (severity WARNING).
* With a key, every link signs what it sends (link id = channel index, timestamp starting
  at the key's timestamp + 60 s, in 10 us units since 2015-01-01).
* Received frames must carry a valid signature: right key, and a timestamp newer than the
  last one seen on that (link id, sysid, compid) stream, or for a new stream at most one
  minute older than the vehicle's timestamp (``mavlink_signature_check``; pymavlink's
  ``check_signature`` implements the same rules). Unsigned, wrong-key and replayed frames
  are dropped before any handler sees them, except on SERIAL0 (channel 0), which accepts
  them by design (``accept_unsigned_callback``), and RADIO_STATUS / RADIO on any link.
* The stream table is shared by all links of the vehicle (ArduPilot's static
  ``signing_streams``), so a frame replayed on another link or connection is still old.
* The key is kept with the parameters: ``<params file>.key`` ("HEX_KEY TIMESTAMP"), read at
  start; without a parameter file it lives as long as the fleet.
"""

from __future__ import annotations

import os
import re

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot.params import replace_file

#: GCS_Signing.cpp load_signing_key: timestamp = saved + 60 s (10 us units).
LOAD_TIMESTAMP_MARGIN = 60 * 100 * 1000
#: Largest timestamp kept (48 bits, what a signature carries), less the load margin.
MAX_TIMESTAMP = (1 << 48) - 1 - LOAD_TIMESTAMP_MARGIN
#: Accepted unsigned on every link (accept_list in GCS_Signing.cpp).
ACCEPT_UNSIGNED = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS, mavlink2.MAVLINK_MSG_ID_RADIO})
_KEY_LINE = re.compile(r"^[0-9a-fA-F]{64} \d+$")


class SigningKeyFileError(ValueError):
    """A key file path that holds something other than a key."""


def _accept_unsigned(mav, msg_id: int) -> bool:
    """SERIAL0 takes anything; elsewhere only the radio messages."""
    return getattr(mav, "link_index", None) == 0 or msg_id in ACCEPT_UNSIGNED


class Signing:
    """One vehicle's signing state: the key and the receive-side checks of all its links."""

    def __init__(self, key_path: str | None = None) -> None:
        self.key_path = key_path
        self.secret_key: bytes | None = None
        self.timestamp = 0
        # One receive-side state shared by every parser of every link of this vehicle.
        self.incoming = mavlink2.MAVLinkSigning()
        self.incoming.allow_unsigned_callback = _accept_unsigned
        self._packers: list[tuple[int, object]] = []
        if key_path:
            self._load(key_path)

    @property
    def enabled(self) -> bool:
        return self.secret_key is not None

    def attach_parser(self, parser, link_index: int) -> None:
        """Make ``parser`` (one connection of link ``link_index``) check signatures."""
        parser.signing = self.incoming
        parser.link_index = link_index

    def attach_packer(self, packer, link_index: int) -> None:
        """Make ``packer`` (link ``link_index``) sign what it sends once a key is set."""
        self._packers.append((link_index, packer))
        self._apply_packer(link_index, packer)

    def setup(self, secret_key: bytes, initial_timestamp: int) -> None:
        """SETUP_SIGNING accepted: store (and save) the key, load it on every link."""
        key = bytes(secret_key)[:32].ljust(32, b"\0")
        # The signature carries 48 bits of timestamp; a larger initial_timestamp (fuzzing found
        # 2**64-1) overflowed pymavlink's packer and silenced every link of the vehicle.
        self.timestamp = min(max(int(initial_timestamp), 0), MAX_TIMESTAMP)
        off = self.timestamp == 0 and not any(key)
        self.secret_key = None if off else key
        self._save()
        self._apply()

    def _apply(self) -> None:
        self.incoming.secret_key = self.secret_key
        self.incoming.timestamp = self.timestamp + LOAD_TIMESTAMP_MARGIN
        self.incoming.stream_timestamps = {}
        for link_index, packer in self._packers:
            self._apply_packer(link_index, packer)

    def _apply_packer(self, link_index: int, packer) -> None:
        s = packer.mav.signing
        s.secret_key = self.secret_key
        s.sign_outgoing = self.secret_key is not None
        s.link_id = link_index & 0xFF
        s.timestamp = max(s.timestamp, self.timestamp + LOAD_TIMESTAMP_MARGIN)

    # ---- persistence ---------------------------------------------------------------------

    def _load(self, path: str) -> None:
        if os.path.isdir(path):
            raise SigningKeyFileError(f"signing key file {path}: is a directory")
        if not os.path.exists(path):
            return
        try:
            with open(path, encoding="ascii") as fh:
                text = fh.read().strip()
        except (OSError, UnicodeDecodeError) as exc:
            raise SigningKeyFileError(f"signing key file {path}: {exc}") from None
        if not text:
            return
        if not _KEY_LINE.match(text):
            raise SigningKeyFileError(f"signing key file {path}: not 'HEX_KEY TIMESTAMP'; "
                                      "refusing to use or overwrite it")
        hex_key, ts = text.split()
        self.secret_key = bytes.fromhex(hex_key)
        self.timestamp = min(int(ts), MAX_TIMESTAMP)
        self._apply()

    def _save(self) -> None:
        if not self.key_path:
            return
        # a secret: a new key file is readable by its owner only, as `survnet keys new` makes one
        text = f"{self.secret_key.hex()} {self.timestamp}\n" if self.secret_key is not None else ""
        replace_file(self.key_path, text, mode=0o600)

"""Link URLs as pymavlink users write them, parsed without opening anything (no sockets, no pymavlink).

Forms (semantics: :mod:`bridge.sitl.mavlink.link`): ``tcp:HOST:PORT``, ``tcpin:HOST:PORT``,
``udpin:HOST:PORT`` (``udp:`` is the same), ``udpout:HOST:PORT``, and a serial
``DEVICE[:BAUD]`` or ``DEVICE,BAUD``. The config checks ``sitl.autopilots`` here, so a bad URL is
refused before anything starts.
"""

from __future__ import annotations

import ipaddress
import os
import stat
from dataclasses import dataclass

try:  # POSIX only; serial URLs are refused without it
    import termios
except ImportError:  # pragma: no cover - Windows
    termios = None  # type: ignore[assignment]


URL_FORMS = ("tcp:HOST:PORT, tcpin:HOST:PORT, udpin:HOST:PORT (or udp:HOST:PORT), udpout:HOST:PORT, "
             "or a serial DEVICE[:BAUD] / DEVICE,BAUD (e.g. /dev/ttyUSB0:921600)")
#: Baud rate of a serial URL without one (mavutil's default).
DEFAULT_BAUD = 115200
_NET_SCHEMES = {"tcp": "tcp", "tcpin": "tcpin", "udp": "udpin", "udpin": "udpin", "udpout": "udpout"}
#: Serial rates this platform's termios knows (bits/s -> termios speed constant).
SERIAL_BAUDS: dict[int, int] = {} if termios is None else {
    int(name[1:]): getattr(termios, name) for name in dir(termios)
    if name.startswith("B") and name[1:].isdigit() and int(name[1:]) > 0}


class LinkUrlError(ValueError):
    """A link URL that cannot be used: one line naming the URL, the reason and the accepted forms."""

    def __init__(self, url: str, reason: str) -> None:
        self.url, self.reason = url, reason
        super().__init__(f"bad link URL {url!r}: {reason}; expected {URL_FORMS}")


@dataclass(frozen=True)
class LinkUrl:
    """A parsed link URL (see the module doc for the semantics of each scheme).

    Attributes:
        scheme: ``tcp``, ``tcpin``, ``udpin`` (also for ``udp:``), ``udpout`` or ``serial``.
        host: network host ("" for serial).
        port: network port, 1..65535 (0 for serial).
        device: serial device path ("" for network links).
        baud: serial rate in bits/s (0 for network links).
    """

    scheme: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    @property
    def is_serial(self) -> bool:
        """True for a serial port."""
        return self.scheme == "serial"

    @property
    def url(self) -> str:
        """The canonical spelling (``udp:`` becomes ``udpin:``, a serial port always has its baud)."""
        if self.is_serial:
            return f"{self.device}:{self.baud}"
        return f"{self.scheme}:{self.host}:{self.port}"

    def __str__(self) -> str:
        return self.url


def _parse_port(url: str, text: str) -> int:
    text = text.strip()
    if not text.isdigit():  # also refuses "-5", "+5", " 5 ", "5.0"
        raise LinkUrlError(url, f"port {text!r} is not a number 1..65535")
    port = int(text)
    if not 1 <= port <= 65535:
        raise LinkUrlError(url, f"port {port} is outside 1..65535")
    return port


def parse_url(url: str, check_device: bool = True) -> LinkUrl:
    """Parse and validate a link URL (no socket is opened).

    Args:
        url: e.g. ``tcp:127.0.0.1:5760``, ``udpin:0.0.0.0:14550``, ``/dev/ttyACM0:921600``.
        check_device: for serial URLs, also require that the device exists and is a character
            device (so a typo is refused before anything starts).

    Raises:
        LinkUrlError: (a ValueError) naming the URL, the reason and the accepted forms.
    """
    if not isinstance(url, str) or not url.strip():
        raise LinkUrlError(str(url), "empty")
    text = url.strip()
    if text.startswith(("/", "./", "../")):
        return _parse_serial(url, text, check_device)
    scheme, sep, rest = text.partition(":")
    if not sep or scheme.lower() not in _NET_SCHEMES:
        raise LinkUrlError(url, f"unknown scheme {scheme!r}" if sep else "no scheme")
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        raise LinkUrlError(url, "expected HOST:PORT after the scheme")
    if ":" in host or any(c.isspace() for c in host):
        raise LinkUrlError(url, f"bad host {host!r} (IPv6 addresses are not supported)")
    return LinkUrl(_NET_SCHEMES[scheme.lower()], host=host, port=_parse_port(url, port))


def split_urls(text: str) -> list[str]:
    """Split a comma-separated list of link URLs (``sitl.autopilots``, ``--autopilot``).

    A serial ``DEVICE,BAUD`` holds a comma itself: a piece that is only digits and follows a
    device path without a baud is that device's baud (``/dev/ttyUSB0,57600,udpin:0.0.0.0:14551``
    is two URLs). Empty pieces are dropped.
    """
    out: list[str] = []
    for piece in (p.strip() for p in text.split(",")):
        if not piece:
            continue
        prev = out[-1] if out else ""
        if piece.isdigit() and prev.startswith(("/", "./", "../")) and "," not in prev \
                and not prev.rpartition(":")[2].isdigit():
            out[-1] = f"{prev},{piece}"
        else:
            out.append(piece)
    return out


def parse_urls(text: str, check_device: bool = True) -> list[LinkUrl]:
    """:func:`parse_url` of every URL in a comma-separated list (see :func:`split_urls`)."""
    return [parse_url(u, check_device) for u in split_urls(text)]


def _parse_serial(url: str, text: str, check_device: bool) -> LinkUrl:
    if "," in text:  # MAVProxy's DEVICE,BAUD
        device, _, baud_text = text.rpartition(",")
        if not baud_text.strip():
            raise LinkUrlError(url, "empty baud rate after ','")
    elif os.path.exists(text):  # a path that itself holds ':' (/dev/serial/by-path/...:1.0)
        device, baud_text = text, ""
    else:
        head, sep, tail = text.rpartition(":")
        device, baud_text = (head, tail) if sep and head else (text, "")
    baud = DEFAULT_BAUD
    if baud_text:
        baud_text = baud_text.strip()
        if not baud_text.isdigit():
            raise LinkUrlError(url, f"baud rate {baud_text!r} is not a number")
        baud = int(baud_text)
    if not device:
        raise LinkUrlError(url, "no serial device")
    if termios is None:
        raise LinkUrlError(url, "serial links need a POSIX system (termios)")
    if baud not in SERIAL_BAUDS:
        raise LinkUrlError(url, f"baud rate {baud} is not one of this system's rates "
                                f"({', '.join(str(b) for b in sorted(SERIAL_BAUDS) if b >= 9600)})")
    if check_device:
        try:
            st = os.stat(device)
        except OSError as exc:
            raise LinkUrlError(url, f"serial device {device}: {exc.strerror}") from None
        if not stat.S_ISCHR(st.st_mode):
            raise LinkUrlError(url, f"{device} is not a serial (character) device")
    return LinkUrl("serial", device=device, baud=baud)


# -- transports --------------------------------------------------------------------------------
# Each transport is non-blocking and offers: ``selectable`` (what select() waits on), ``recv()``
# (bytes, or None when nothing is waiting; raises _Gone when the peer is gone for good),
# ``write(frames)`` and ``close()``. Streams queue and flush bytes; datagrams send frame by frame.


def gcs_url_problem(url: str) -> str | None:
    """Why ``url`` is not a valid ``sitl.gcs_out`` (None if it is; ``""`` means off and is valid)."""
    if url == "":
        return None
    parts = url.strip().split(":")
    example = "expected udp:HOST:PORT, e.g. udp:127.0.0.1:14550 (or \"\" for off)"
    if len(parts) != 3 or parts[0] != "udp" or not parts[2].isdigit():
        return f"{url!r}: {example}"
    if not 1 <= int(parts[2]) <= 65535:
        return f"{url!r}: port {parts[2]} is not in 1..65535"
    if parts[1] != "localhost":
        try:
            ipaddress.IPv4Address(parts[1])
        except ValueError:
            return f"{url!r}: host {parts[1]!r} is not an IPv4 address or localhost"
    return None

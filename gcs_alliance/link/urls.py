"""Connection URLs in pymavlink and MAVSDK syntax, parsed into one frozen :class:`LinkUrl`.

Accepted forms (docs/mavlink.md "Connection strings"):

pymavlink (``mavutil.mavlink_connection``)
    ``udpin:H:P`` listen; ``udpout:H:P`` send first; ``udp:H:P`` and bare ``H:P`` = udpin;
    ``udpbcast:H:P`` udpout to a broadcast address; ``tcp:H:P`` client; ``tcpin:H:P`` server;
    a serial device path (``/dev/ttyUSB0``, ``COM3``) with ``,BAUD`` (mavutil's form) or
    ``:BAUD``, also written ``serial:/dev/ttyUSB0:57600`` (default 115200, pymavlink's default).
MAVSDK
    ``udpin://H:P`` (empty host = 0.0.0.0), ``udpout://H:P``, ``tcpin://H:P``, ``tcpout://H:P``,
    ``serial:///dev/ttyUSB0:57600`` and ``serial_flowcontrol:///dev/ttyUSB0:57600`` (RTS/CTS;
    default baud 57600); the deprecated ``udp://`` and ``tcp://`` listen when the host is empty
    or ``0.0.0.0`` and connect out otherwise.

A ``:`` after a device path starts a baud rate only if what follows has no ``.``, ``-`` or
``/``: ``/dev/serial/by-path/pci-0000:00:14.0-usb-0:2:1.0-port0`` is one device name.

Port 0 is allowed for the listening kinds (the OS picks a free port, handy for tests).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from gcs_alliance.errors import LinkError

LinkKind = Literal["udpin", "udpout", "tcpout", "tcpin", "serial"]

ACCEPTED_FORMS = (
    "udpin:HOST:PORT, udpout:HOST:PORT, udp:HOST:PORT, HOST:PORT, udpbcast:HOST:PORT, "
    "tcp:HOST:PORT, tcpin:HOST:PORT, /dev/DEVICE[,BAUD], serial:/dev/DEVICE[:BAUD] "
    "(pymavlink); udpin://HOST:PORT, "
    "udpout://HOST:PORT, udp://[HOST]:PORT, tcpin://HOST:PORT, tcpout://HOST:PORT, "
    "tcp://[HOST]:PORT, serial:///dev/DEVICE[:BAUD], serial_flowcontrol:///dev/DEVICE[:BAUD] "
    "(MAVSDK)"
)

PYMAVLINK_DEFAULT_BAUD = 115200
MAVSDK_DEFAULT_BAUD = 57600
MAX_BAUD = 20_000_000
#: The rates every serial driver and telemetry radio supports (a UART may refuse others).
STANDARD_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1500000)
_LISTEN_ALL = "0.0.0.0"
_LISTENING: frozenset[str] = frozenset({"udpin", "tcpin"})


@dataclass(frozen=True)
class LinkUrl:
    """A parsed connection URL.

    ``host``/``port`` are set for the network kinds, ``device``/``baud`` for ``serial``;
    ``broadcast`` marks ``udpbcast:`` (a udpout with SO_BROADCAST), ``flow_control`` a serial
    link with RTS/CTS (MAVSDK's ``serial_flowcontrol://``); ``original`` is the text the user
    gave.
    """

    kind: LinkKind
    host: str | None
    port: int | None
    device: str | None
    baud: int | None
    original: str
    broadcast: bool = False
    flow_control: bool = False

    @property
    def listening(self) -> bool:
        return self.kind in _LISTENING

    def __str__(self) -> str:
        """Canonical pymavlink form: ``udpin:0.0.0.0:14550``, ``tcp:H:P``, ``/dev/ttyS0,57600``."""
        if self.kind == "serial":
            return f"{self.device},{self.baud}"
        kind = "udpbcast" if self.broadcast else "tcp" if self.kind == "tcpout" else self.kind
        return f"{kind}:{_host_text(self.host)}:{self.port}"


def _host_text(host: str | None) -> str:
    return f"[{host}]" if host is not None and ":" in host else str(host)


def _fail(url: str, what: str) -> LinkError:
    return LinkError(f"bad connection URL {url!r}: {what}; accepted forms: {ACCEPTED_FORMS}")


def _split_host_port(url: str, text: str, *, host_required: bool) -> tuple[str, int]:
    """``H:P`` or ``[v6]:P`` -> (host, port); host may be empty unless required."""
    if text.startswith("["):
        close = text.find("]")
        if close < 0 or text[close + 1 : close + 2] != ":":
            raise _fail(url, "an IPv6 host must be written [ADDR]:PORT")
        host, port_text = text[1:close], text[close + 2 :]
    else:
        host, sep, port_text = text.rpartition(":")
        if not sep:
            raise _fail(url, "missing ':PORT'")
        if ":" in host:
            raise _fail(url, f"too many ':' in {text!r} (write an IPv6 host as [ADDR])")
    if host_required and not host:
        raise _fail(url, "missing host")
    if not port_text:
        raise _fail(url, "missing port")
    if not port_text.isdigit():
        raise _fail(url, f"port {port_text!r} is not a number")
    port = int(port_text)
    if port > 65535:
        raise _fail(url, f"port {port} is out of range 0..65535")
    if any(c.isspace() for c in host):
        raise _fail(url, f"host {host!r} contains whitespace")
    return host, port


def _network(url: str, kind: LinkKind, text: str, *, broadcast: bool = False) -> LinkUrl:
    host, port = _split_host_port(url, text, host_required=kind not in _LISTENING)
    if port == 0 and kind not in _LISTENING:
        raise _fail(url, f"port 0 is only valid for a listening link, not {kind}")
    return LinkUrl(kind, host or _LISTEN_ALL, port, None, None, url, broadcast)


def _in_or_out(url: str, proto: str, text: str) -> LinkUrl:
    """MAVSDK's deprecated ``udp://`` and ``tcp://``: empty host or 0.0.0.0 listens."""
    host, _ = _split_host_port(url, text, host_required=False)
    listen = host in ("", _LISTEN_ALL)
    kinds: dict[tuple[str, bool], LinkKind] = {
        ("udp", True): "udpin",
        ("udp", False): "udpout",
        ("tcp", True): "tcpin",
        ("tcp", False): "tcpout",
    }
    kind = kinds[(proto, listen)]
    return _network(url, kind, text)


def _baud(url: str, text: str) -> int:
    if not text.isdigit() or int(text) <= 0:
        raise _fail(url, f"baud rate {text!r} is not a positive integer (e.g. 57600, 115200)")
    if int(text) > MAX_BAUD:
        raise _fail(url, f"baud rate {text} is above {MAX_BAUD} (e.g. 57600, 115200)")
    return int(text)


def _looks_like_device(text: str) -> bool:
    return text.startswith("/") or (text[:3].upper() == "COM" and text[3:4].isdigit())


def _baud_suffix(tail: str, sep: str) -> bool:
    """Is ``tail`` (after the last ``sep``) meant as a baud rate? Always after ``,``; after
    ``:`` unless it holds ``.``, ``-`` or ``/`` (then it is part of a device name, as in
    ``/dev/serial/by-path/pci-0000:00:14.0-usb-0:2:1.0``)."""
    return sep == "," or not any(c in tail for c in "./-")


def _serial(
    url: str, text: str, *, default_baud: int, separators: str, flow_control: bool = False
) -> LinkUrl:
    device, baud = text, default_baud
    for sep in separators:
        head, found, tail = text.rpartition(sep)
        if found and head and _baud_suffix(tail, sep):
            device, baud = head, _baud(url, tail)
            break
    if not _looks_like_device(device):
        raise _fail(url, f"serial device {device!r} must be a path like /dev/ttyUSB0 or COM3")
    return LinkUrl("serial", None, None, device, baud, url, flow_control=flow_control)


_PYMAVLINK_PREFIX: dict[str, LinkKind] = {
    "udpin": "udpin",
    "udp": "udpin",
    "udpout": "udpout",
    "udpbcast": "udpout",
    "tcp": "tcpout",
    "tcpin": "tcpin",
}
_MAVSDK_SCHEME: dict[str, LinkKind] = {
    "udpin": "udpin",
    "udpout": "udpout",
    "tcpin": "tcpin",
    "tcpout": "tcpout",
}


def parse_url(url: str) -> LinkUrl:
    """Parse a connection URL of any accepted form; raise :class:`LinkError` naming the URL,
    what is wrong with it and the accepted forms."""
    text = url.strip()
    if not text:
        raise _fail(url, "empty URL")
    if "://" in text:
        scheme, _, rest = text.partition("://")
        scheme = scheme.lower()
        if scheme in _MAVSDK_SCHEME:
            return _network(url, _MAVSDK_SCHEME[scheme], rest)
        if scheme in ("udp", "tcp"):
            return _in_or_out(url, scheme, rest)
        if scheme in ("serial", "serial_flowcontrol"):
            if not rest:
                raise _fail(url, "missing serial device")
            return _serial(
                url,
                rest,
                default_baud=MAVSDK_DEFAULT_BAUD,
                separators=":",
                flow_control=scheme == "serial_flowcontrol",
            )
        raise _fail(url, f"unknown scheme {scheme + '://'!r}")
    if _looks_like_device(text):
        return _serial(url, text, default_baud=PYMAVLINK_DEFAULT_BAUD, separators=",:")
    prefix, sep, rest = text.partition(":")
    if sep and prefix.lower() in _PYMAVLINK_PREFIX:
        p = prefix.lower()
        return _network(url, _PYMAVLINK_PREFIX[p], rest, broadcast=p == "udpbcast")
    if sep and prefix.lower() == "serial":
        if not rest:
            raise _fail(url, "missing serial device")
        return _serial(url, rest, default_baud=PYMAVLINK_DEFAULT_BAUD, separators=",:")
    if sep and prefix.lower() == "mcast":
        raise _fail(url, "multicast links are not supported")
    if text.startswith("[") or ":" not in rest:
        return _network(url, "udpin", text)  # bare H:P, as mavutil: udpin
    raise _fail(url, f"unknown link type {prefix!r}")

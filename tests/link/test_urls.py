"""Connection URLs: every accepted form, and a clear error for each way of getting one wrong."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_alliance.errors import EXIT_BAD_INPUT, LinkError
from gcs_alliance.link.urls import LinkUrl, parse_url


@pytest.mark.parametrize(
    ("url", "kind", "host", "port"),
    [
        # pymavlink
        ("udpin:0.0.0.0:14550", "udpin", "0.0.0.0", 14550),
        ("udpin:127.0.0.1:0", "udpin", "127.0.0.1", 0),
        ("udpout:127.0.0.1:14551", "udpout", "127.0.0.1", 14551),
        ("udp:0.0.0.0:14550", "udpin", "0.0.0.0", 14550),
        ("udp::14550", "udpin", "0.0.0.0", 14550),
        ("127.0.0.1:14550", "udpin", "127.0.0.1", 14550),
        ("localhost:14550", "udpin", "localhost", 14550),
        ("[::1]:14550", "udpin", "::1", 14550),
        ("tcp:localhost:5760", "tcpout", "localhost", 5760),
        ("tcpin:0.0.0.0:5760", "tcpin", "0.0.0.0", 5760),
        ("UDPOUT:10.0.0.1:14550", "udpout", "10.0.0.1", 14550),
        # MAVSDK
        ("udpin://0.0.0.0:14540", "udpin", "0.0.0.0", 14540),
        ("udpin://:14540", "udpin", "0.0.0.0", 14540),
        ("udpout://10.0.0.2:14550", "udpout", "10.0.0.2", 14550),
        ("udp://:14540", "udpin", "0.0.0.0", 14540),
        ("udp://0.0.0.0:14540", "udpin", "0.0.0.0", 14540),
        ("udp://192.168.1.2:14540", "udpout", "192.168.1.2", 14540),
        ("tcp://:5760", "tcpin", "0.0.0.0", 5760),
        ("tcp://127.0.0.1:5760", "tcpout", "127.0.0.1", 5760),
        ("tcpin://0.0.0.0:5760", "tcpin", "0.0.0.0", 5760),
        ("tcpout://sitl.local:5762", "tcpout", "sitl.local", 5762),
        ("udpout://[fe80::1]:14550", "udpout", "fe80::1", 14550),
    ],
)
def test_network_forms(url: str, kind: str, host: str, port: int) -> None:
    u = parse_url(url)
    assert (u.kind, u.host, u.port, u.device, u.baud) == (kind, host, port, None, None)
    assert u.original == url
    assert u.broadcast is False
    assert u.listening == (kind in ("udpin", "tcpin"))
    assert parse_url(str(u)) == LinkUrl(kind, host, port, None, None, str(u))  # type: ignore[arg-type]


def test_udpbcast_is_a_broadcasting_udpout() -> None:
    u = parse_url("udpbcast:192.168.1.255:14550")
    assert (u.kind, u.host, u.port, u.broadcast) == ("udpout", "192.168.1.255", 14550, True)
    assert str(u) == "udpbcast:192.168.1.255:14550"


@pytest.mark.parametrize(
    ("url", "device", "baud"),
    [
        ("/dev/ttyUSB0", "/dev/ttyUSB0", 115200),
        ("/dev/ttyUSB0,57600", "/dev/ttyUSB0", 57600),
        ("/dev/ttyACM0:921600", "/dev/ttyACM0", 921600),
        (
            "/dev/serial/by-id/usb-ArduPilot_fmuv3-if00,115200",
            "/dev/serial/by-id/usb-ArduPilot_fmuv3-if00",
            115200,
        ),
        ("COM3", "COM3", 115200),
        ("COM12,57600", "COM12", 57600),
        ("serial:///dev/ttyUSB0:57600", "/dev/ttyUSB0", 57600),
        ("serial:///dev/ttyUSB0", "/dev/ttyUSB0", 57600),
        ("serial://COM4:115200", "COM4", 115200),
        ("serial:/dev/ttyUSB0:57600", "/dev/ttyUSB0", 57600),
        ("serial:/dev/ttyUSB0,57600", "/dev/ttyUSB0", 57600),
        ("serial:/dev/ttyUSB0", "/dev/ttyUSB0", 115200),
        ("serial:COM3:9600", "COM3", 9600),
        ("serial_flowcontrol:///dev/ttyACM0:921600", "/dev/ttyACM0", 921600),
        # a ':' followed by '.', '-' or '/' is part of the device name
        (
            "/dev/serial/by-path/pci-0000:00:14.0-usb-0:2:1.0-port0",
            "/dev/serial/by-path/pci-0000:00:14.0-usb-0:2:1.0-port0",
            115200,
        ),
        (
            "/dev/serial/by-path/pci-0000:00:14.0-usb-0:2:1.0-port0:57600",
            "/dev/serial/by-path/pci-0000:00:14.0-usb-0:2:1.0-port0",
            57600,
        ),
    ],
)
def test_serial_forms(url: str, device: str, baud: int) -> None:
    u = parse_url(url)
    assert (u.kind, u.device, u.baud, u.host, u.port) == ("serial", device, baud, None, None)
    assert str(u) == f"{device},{baud}"
    assert u.flow_control == url.startswith("serial_flowcontrol:")
    again = parse_url(str(u))  # the canonical form reads back as the same link
    assert (again.device, again.baud) == (device, baud)


@pytest.mark.parametrize(
    ("url", "what"),
    [
        ("", "empty URL"),
        ("   ", "empty URL"),
        ("udpin", "missing ':PORT'"),
        ("localhost", "missing ':PORT'"),
        ("udpin:0.0.0.0:", "missing port"),
        ("udpin:0.0.0.0:abc", "port 'abc' is not a number"),
        ("udpin:0.0.0.0:-1", "port '-1' is not a number"),
        ("udpin:0.0.0.0:70000", "port 70000 is out of range 0..65535"),
        ("udpout::14550", "missing host"),
        ("tcp::5760", "missing host"),
        ("udpout:127.0.0.1:0", "port 0 is only valid for a listening link"),
        ("tcpout://127.0.0.1:0", "port 0 is only valid for a listening link"),
        ("udp:1:2:3", "too many ':'"),
        ("udpin:[::1:14550", "an IPv6 host must be written [ADDR]:PORT"),
        ("udpin:my host:14550", "contains whitespace"),
        ("foo:1.2.3.4:5", "unknown link type 'foo'"),
        ("http://example.com:80", "unknown scheme 'http://'"),
        ("mcast:239.0.0.1:14550", "multicast links are not supported"),
        ("serial:", "missing serial device"),
        ("serial:ttyUSB0", "must be a path like /dev/ttyUSB0"),
        ("/dev/ttyUSB0:fast", "baud rate 'fast' is not a positive integer"),
        ("serial:/dev/ttyUSB0:5760O", "baud rate '5760O' is not a positive integer"),
        ("/dev/ttyUSB0,99999999999", "baud rate 99999999999 is above 20000000"),
        ("serial://", "missing serial device"),
        ("serial://ttyUSB0:57600", "must be a path like /dev/ttyUSB0"),
        ("/dev/ttyUSB0,fast", "baud rate 'fast' is not a positive integer"),
        ("/dev/ttyUSB0,0", "baud rate '0' is not a positive integer"),
        ("udpout://:14550", "missing host"),
    ],
)
def test_bad_urls_name_the_url_the_problem_and_the_forms(url: str, what: str) -> None:
    with pytest.raises(LinkError) as info:
        parse_url(url)
    text = str(info.value)
    assert text.startswith(f"bad connection URL {url!r}: ")
    assert what in text
    assert "accepted forms: udpin:HOST:PORT" in text and "serial:///dev/DEVICE[:BAUD]" in text
    assert "\n" not in text
    assert info.value.exit_code == EXIT_BAD_INPUT


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    kind=st.sampled_from(["udpin", "udpout", "udpbcast", "tcp", "tcpin"]),
    host=st.one_of(
        st.ip_addresses(v=4).map(str),
        st.from_regex(r"[a-z][a-z0-9-]{0,10}(\.[a-z][a-z0-9-]{0,8}){0,2}", fullmatch=True),
    ),
    port=st.integers(1, 65535),
)
def test_canonical_form_round_trips(kind: str, host: str, port: int) -> None:
    u = parse_url(f"{kind}:{host}:{port}")
    again = parse_url(str(u))
    assert (again.kind, again.host, again.port, again.broadcast) == (
        u.kind,
        u.host,
        u.port,
        u.broadcast,
    )


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.text(max_size=40))
def test_any_text_parses_or_raises_link_error(text: str) -> None:
    try:
        u = parse_url(text)
    except LinkError as exc:
        assert str(exc).startswith("bad connection URL")
    else:
        assert u.kind in ("udpin", "udpout", "tcpout", "tcpin", "serial")

"""Issue 10 item 9: a port already in use is one line that names the port and what to do
(the ground station's listening URLs, its web map, the mock's ports), exit 2."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Iterator

import pytest

from gcs_alliance.cli import main as cli
from gcs_alliance.errors import LinkError, UsageError
from gcs_alliance.link.transports import make_transport
from gcs_alliance.link.urls import parse_url
from gcs_alliance.ui.server import UiServer
from sitl_mock import Swarm, SwarmConfig

pytestmark = pytest.mark.network


def _hold(proto: str) -> Iterator[tuple[str, int]]:
    """A loopback port held by a socket of ours for the test (UDP bound, TCP listening)."""
    kind = socket.SOCK_DGRAM if proto == "udp" else socket.SOCK_STREAM
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        if proto == "tcp":
            s.listen(1)
        yield proto, int(s.getsockname()[1])


@pytest.fixture(params=["udp", "tcp"])
def taken(request: pytest.FixtureRequest) -> Iterator[tuple[str, int]]:
    yield from _hold(request.param)


@pytest.fixture
def udp_taken() -> Iterator[int]:
    for _, port in _hold("udp"):
        yield port


@pytest.fixture
def tcp_taken() -> Iterator[int]:
    for _, port in _hold("tcp"):
        yield port


async def test_a_listening_url_on_a_taken_port_names_it(taken: tuple[str, int]) -> None:
    proto, port = taken
    url = f"{'udpin' if proto == 'udp' else 'tcpin'}:127.0.0.1:{port}"
    transport = make_transport(parse_url(url), lambda data, peer: None)
    with pytest.raises(LinkError) as err:
        async with asyncio.timeout(10):
            await transport.open()
    text = str(err.value)
    assert f"port {port} on 127.0.0.1 is already in use" in text, text
    assert "another port in the URL" in text and "\n" not in text


def test_status_on_a_taken_port_is_exit_2(
    udp_taken: int, capsys: pytest.CaptureFixture[str]
) -> None:
    port = udp_taken
    assert cli.main(["status", f"udpin:127.0.0.1:{port}", "--once"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"UDP port {port}" in err, err


async def test_the_mocks_taken_port_names_it_and_the_option(udp_taken: int) -> None:
    port = udp_taken
    with pytest.raises(LinkError) as err:
        async with asyncio.timeout(10), Swarm(SwarmConfig(count=1, base_port=port)):
            pass
    text = str(err.value)
    assert f"UDP port {port} on 127.0.0.1 is already in use" in text, text
    assert "--base-port" in text


def test_the_mock_cli_on_a_taken_port_is_exit_2(
    udp_taken: int, capsys: pytest.CaptureFixture[str]
) -> None:
    port = udp_taken
    assert cli.main(["sitl", "--count", "1", "--base-port", str(port), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"port {port}" in err, err


def test_the_web_maps_taken_port_names_it(tcp_taken: int) -> None:
    port = tcp_taken
    with pytest.raises(UsageError) as err:
        UiServer(app=None, port=port).bind()  # type: ignore[arg-type]
    text = str(err.value)
    assert f"--ui-port {port}" in text and "already in use" in text and "--no-ui" in text

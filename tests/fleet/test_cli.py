"""``gcs-alliance status``: one-line errors, and the table against sitl_mock."""

from __future__ import annotations

import asyncio
import io
import re

import pytest

from gcs_alliance.cli.common import parse_origin
from gcs_alliance.cli.main import build_parser, main
from gcs_alliance.cli.status import run_status
from sitl_mock import Swarm, SwarmConfig


def args_of(*argv: str) -> object:
    return build_parser("status").parse_args(["status", *argv])


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["status", "nonsense"], "bad connection URL 'nonsense'"),
        (["status", "udpin:127.0.0.1:0", "tcp::1"], "bad connection URL 'tcp::1': missing host"),
        (["status", "udpin:127.0.0.1:0", "--origin", "1,x"], "--origin '1,x'"),
        (["status", "udpin:127.0.0.1:0", "--origin", "95,0"], "out of range"),
        (["status", "udpin:127.0.0.1:0", "--wait", "-1", "--once"], "--wait must be a positive"),
        (["status", "udpin:127.0.0.1:0", "--gcs-sysid", "0"], "--gcs-sysid must be 1..255"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err


def test_parse_origin() -> None:
    o = parse_origin("47.4,8.5,488")
    assert o is not None and (o.lat_deg, o.lon_deg, o.alt_m) == (47.4, 8.5, 488.0)
    assert parse_origin("47.4,8.5") is not None and parse_origin(None) is None


@pytest.mark.network
async def test_no_vehicle_is_exit_1(capsys: pytest.CaptureFixture[str]) -> None:
    out = io.StringIO()
    async with asyncio.timeout(10):
        code = await run_status(args_of("udpin:127.0.0.1:0", "--once", "--wait", "0.1"), out)  # type: ignore[arg-type]
    assert code == 1
    assert "no vehicle seen on udpin:127.0.0.1:0" in capsys.readouterr().err


@pytest.mark.network
@pytest.mark.parametrize(
    "mode", [("--once", "--wait", "1.0"), ("--duration", "1.0", "--refresh", "5")]
)
async def test_table_against_the_mock(mode: tuple[str, ...]) -> None:
    cfg = SwarmConfig(count=2, speedup=10.0, autopilot="px4")
    async with asyncio.timeout(20), Swarm(cfg) as swarm:
        urls = [swarm.urls(k)["mavsdk"] for k in swarm.keys]
        origin = ",".join(str(x) for x in cfg.origin)
        out = io.StringIO()
        code = await run_status(args_of(*urls, *mode, "--origin", origin), out)  # type: ignore[arg-type]
    text = out.getvalue()
    assert code == 0
    assert "2 vehicle(s) on 2 link(s)" in text
    for row in ("0:1", "1:2"):
        line = next(ln for ln in text.splitlines() if row in ln)
        assert "PX4" in line and "HOLD" in line and "disarmed" in line and "ok" in line
    row2 = next(ln for ln in text.splitlines() if "1:2" in ln)
    # 20 m east of vehicle 1 (WGS-84 against the mock's sphere: +0.3 %), on the ground
    assert " 20.1 " in row2 and " 0.0 " in row2 and "-0.0" not in row2
    assert "about origin" in text
    # under the table, every frame each link received (a clean mock: none malformed)
    for link, url in enumerate(urls):
        m = re.search(
            rf"link {link} {re.escape(url)}: rx (\d+) frames: (\d+) known, 0 unknown ids, "
            "0 malformed",
            text,
        )
        assert m and int(m.group(1)) == int(m.group(2)) > 0, text


@pytest.mark.network
async def test_status_over_two_networks_names_each_vehicle_by_network() -> None:
    cfg = SwarmConfig(count=6, networks=2, speedup=10.0)  # sysids 1..3 on each network
    async with asyncio.timeout(60), Swarm(cfg) as swarm:
        words = [f"--network={n['name']}={n['pymavlink']}" for n in swarm.network_urls()]
        out = io.StringIO()
        code = await run_status(args_of(*words, "--once", "--wait", "5"), out)  # type: ignore[arg-type]
    text = out.getvalue()
    assert code == 0
    assert "6 vehicle(s) on 2 link(s), 2 network(s)" in text and "network/sysid" in text
    for name in ("net1/1", "net1/2", "net1/3", "net2/1", "net2/2", "net2/3"):
        line = next(ln for ln in text.splitlines() if name in ln)
        assert "ArduPilot" in line and "disarmed" in line


def test_status_needs_a_url_or_a_network(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["status", "--once"]) == 2
    assert "give at least one URL or --network NAME=URL" in capsys.readouterr().err
    assert main(["status", "--network", "north"]) == 2
    assert "expected NAME=URL" in capsys.readouterr().err

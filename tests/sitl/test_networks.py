"""The mock serves several MAVLink networks (issue 13): one shared port each, sysids 1.. on each."""

from __future__ import annotations

import asyncio
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.errors import UsageError
from sitl_mock import Swarm, SwarmConfig

from .conftest import connect, until

pytestmark = pytest.mark.network
SITL = (sys.executable, "-m", "gcs_alliance", "sitl")


def test_count_split_across_networks() -> None:
    cfg = SwarmConfig(count=1000, networks=4)
    inits = cfg.vehicle_inits()
    assert [sum(1 for v in inits if v.network == k) for k in range(4)] == [250] * 4
    assert [v.sysid for v in inits if v.network == 2] == list(range(1, 251))
    keys = cfg.vehicle_keys()
    assert keys[:2] == [1, 2] and keys[250] == 1001 and keys[-1] == 3250
    assert len(set(keys)) == 1000
    # uneven: ceil(10 / 3) = 4 per network, the last has 2
    assert [v.network for v in SwarmConfig(count=10, networks=3).vehicle_inits()] == [
        0, 0, 0, 0, 1, 1, 1, 1, 2, 2
    ]  # fmt: skip


def test_too_many_per_network_says_how_many_networks() -> None:
    with pytest.raises(UsageError, match="more than 255 per network: give --networks 4"):
        SwarmConfig(count=1000, networks=3)
    with pytest.raises(UsageError, match=r"networks must be in 1\.\.64"):
        SwarmConfig(count=10, networks=0)


async def test_each_network_routes_its_own_sysids() -> None:
    async with Swarm(SwarmConfig(count=6, networks=2, speedup=20.0)) as swarm:
        nets = swarm.network_urls()
        assert [n["name"] for n in nets] == ["net1", "net2"]
        assert [n["vehicles"] for n in nets] == ["3", "3"]
        ports = {swarm.ports[k] for k in (1, 2, 3)}, {swarm.ports[k] for k in (1001, 1002, 1003)}
        assert len(ports[0]) == 1 and len(ports[1]) == 1 and ports[0] != ports[1]
        c = await connect(swarm, 1002)  # the port of network net2
        try:
            await swarm.wait_sim_time(swarm.sim_time + 2, timeout=10)
            await c.flush(swarm)
            heard = {m.get_srcSystem() for m in c.received if m.get_type() == "HEARTBEAT"}
            assert heard == {1, 2, 3}  # net2's three vehicles, and none of net1's
            before = swarm.counters(2)["commands"]
            ack = c.expect("COMMAND_ACK")
            c.send(mavlink.MAVLink_command_long_message(2, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))
            async with asyncio.timeout(10):
                assert (await ack).get_srcSystem() == 2
            await until(swarm, lambda: swarm.counters(1002)["commands"] >= 1)
            assert swarm.counters(2)["commands"] == before  # sysid 2 on net1 got nothing
            c.send(mavlink.MAVLink_command_long_message(7, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))
            await until(swarm, lambda: swarm.shared_counters["rx_wrong_target"] == 1)
        finally:
            c.close()


def test_cli_prints_one_url_per_network() -> None:
    args = ("--networks", "4", "--count", "1000", "--base-port", "0", "--duration", "0.5", "-q")
    out = subprocess.run(
        [*SITL, *args],
        capture_output=True,
        text=True,
        timeout=240,
        check=True,
    ).stdout
    lines = [ln for ln in out.splitlines() if ln.strip().startswith("network ")]
    assert len(lines) == 4
    assert all("250 vehicles, sysids 1..250: pymavlink udpout:127.0.0.1:" in ln for ln in lines)
    assert "sysid  " not in out  # no line per vehicle
    run = next(ln for ln in out.splitlines() if "gcs-alliance run" in ln)
    assert run.count("--network net") == 4


def test_cli_refuses_networks_that_do_not_fit() -> None:
    res = subprocess.run(
        [*SITL, "--networks", "2", "--count", "600"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2
    assert "give --networks 3 or more" in res.stderr and "Traceback" not in res.stderr


def test_lean_streams_flag_turns_the_unread_streams_off() -> None:
    from gcs_alliance.cli.main import build_parser
    from sitl_mock.cli import config_from_args
    from sitl_mock.config import LEAN_STREAM_RATES

    args = build_parser("sitl").parse_args(["sitl", "--count", "4", "--lean-streams"])
    cfg = config_from_args(args)
    assert cfg.stream_rates == LEAN_STREAM_RATES and cfg.stream_rates["ATTITUDE"] == 0.0
    plain = config_from_args(build_parser("sitl").parse_args(["sitl", "--count", "4"]))
    assert plain.stream_rates == {}

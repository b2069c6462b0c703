"""`status`, `mission upload` and `run` over serial links: real pseudo-terminals, each bridged
to sitl_mock over UDP on 127.0.0.1 by sitl_mock.serial_bridge at 57600 baud of vehicle time
(5760 B/s, as a SiK-style telemetry radio). The commands run in a thread with their own event
loop, exactly as from the command line; the mock and the bridges in the test's loop."""

from __future__ import annotations

import asyncio
import contextlib
import json
import re
import signal
import sys
from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from gcs_alliance.cli.main import main
from gcs_alliance.link.bandwidth import LINK_SHARE, line_bytes_per_s
from gcs_alliance.mission import Mission, load_mission
from gcs_alliance.mission.fallback import fallback_routes, vehicle_items
from gcs_alliance.mission.items import same_items
from sitl_mock import Swarm, SwarmConfig
from sitl_mock.serial_bridge import SerialBridge
from tests.missionproto.conftest import held_by
from tests.missionproto.test_mock_round_trip import stored

pytestmark = pytest.mark.network

MISSION = Path(__file__).with_name("serial_mission.yaml")
FIVE = Path(__file__).with_name("serial_mission_five.yaml")
SPEEDUP = 5.0
BAUD = 57600
LINE = line_bytes_per_s(BAUD)  # 5760 B/s


def mission() -> Mission:
    return load_mission(MISSION)


@contextlib.asynccontextmanager
async def serial_fleet(
    shared: bool, m: Mission | None = None
) -> AsyncIterator[tuple[Swarm, list[SerialBridge]]]:
    """The mission's mock vehicles behind 57600 baud pty links: one per vehicle, or all on
    one link (``shared``: a multipoint radio, the mock's one shared UDP port)."""
    cfg = SwarmConfig.from_mission(
        m or mission(), speedup=SPEEDUP, base_port=0, shared_port=shared, seed=3
    )
    async with Swarm(cfg) as swarm, contextlib.AsyncExitStack() as stack:
        ports = list(dict.fromkeys(swarm.ports[k] for k in swarm.keys))
        bridges = [
            await stack.enter_async_context(
                SerialBridge(
                    "127.0.0.1",
                    port,
                    baud=BAUD,
                    time_scale=SPEEDUP,
                    clock=lambda: swarm.sim_time,  # the line runs on the vehicles' clock
                )
            )
            for port in ports
        ]
        yield swarm, bridges


async def cli(*argv: str, timeout: float = 120.0) -> int:
    async with asyncio.timeout(timeout):
        return await asyncio.to_thread(main, list(argv))


async def test_status_over_one_57600_link(capsys: pytest.CaptureFixture[str]) -> None:
    async with asyncio.timeout(60):
        async with serial_fleet(shared=True) as (_swarm, [bridge]):
            code = await cli("status", bridge.url, "--once", "--wait", "2")
            out = capsys.readouterr()
            assert code == 0, out.err
            for sysid in (1, 2, 3):
                assert f"0:{sysid}" in out.out
            assert "ArduPilot" in out.out and "Traceback" not in out.err
            assert bridge.up.stats.frames > 0 and bridge.down.stats.dropped_frames == 0


async def test_mission_upload_over_serial_links(capsys: pytest.CaptureFixture[str]) -> None:
    async with asyncio.timeout(60):
        m = mission()
        routes = fallback_routes(m)
        async with serial_fleet(shared=False) as (swarm, bridges):
            code = await cli(
                "mission", "upload", str(MISSION), *(b.url for b in bridges), "--geodesy", "flat"
            )
            out = capsys.readouterr()
            assert code == 0, out.err
            assert out.out.count("│ OK") == 3
            for s in m.sysids:
                for mtype, items in vehicle_items(
                    m, routes[s], home_item=True, geodesy="flat"
                ).items():
                    kept = held_by(swarm, s, mtype, items)  # as ArduCopter keeps them
                    assert same_items(stored(swarm, s, mtype), kept), (s, mtype)


def _window_rate(samples: list[tuple[float, int]], span: float) -> float:
    """The highest bytes per vehicle second over any ``span`` s window of the samples."""
    best = 0.0
    for i, (t0, b0) in enumerate(samples):
        for t1, b1 in samples[i + 1 :]:
            if t1 - t0 >= span:
                best = max(best, (b1 - b0) / (t1 - t0))
                break
    return best


@pytest.mark.parametrize(
    ("file", "shared"),
    [
        pytest.param(MISSION, False, id="a-radio-each"),
        pytest.param(MISSION, True, id="three-on-one-radio"),
        pytest.param(FIVE, True, id="five-on-one-radio", marks=pytest.mark.slow),
    ],
)
async def test_run_over_57600_links(
    file: Path, shared: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    async with asyncio.timeout(300):
        out_dir = tmp_path / "run"
        m = load_mission(file)
        n = len(m.sysids)
        async with serial_fleet(shared, m) as (swarm, bridges):
            samples: list[tuple[float, int]] = []  # (vehicle s, bytes offered to the lines)

            async def sample() -> None:
                while True:
                    offered = sum(
                        line.stats.bytes + line.stats.dropped_bytes
                        for b in bridges
                        for line in (b.down, b.up)
                    )
                    samples.append((swarm.sim_time, offered))
                    await asyncio.sleep(0.2)

            sampler = asyncio.get_running_loop().create_task(sample())
            try:
                code = await cli(
                    "run", "--mission", str(file), *(b.url for b in bridges),
                    "--position-source", "local", "--discover-timeout", "20",
                    "--out", str(out_dir), "--no-plots",
                    timeout=240.0,
                )  # fmt: skip
            finally:
                sampler.cancel()
            out = capsys.readouterr()
            assert code == 0, out.out + out.err
            text = " ".join(out.err.split())  # the startup output; rich wraps long lines
            assert "57600 baud carries 5760 B/s; 70% of it, 4032 B/s both ways" in text
            summary = json.loads((out_dir / "summary.json").read_text())
            assert summary["mission_completed"] is True
            g = summary["gcs"]
            flight_s = summary["mission_time_s"]
            per_vehicle_hz = g["setpoints_sent"] / n / flight_s
            if not shared:  # the worst case until seen, then one vehicle's rates: 20 Hz positions
                assert text.count("1 vehicle(s) on it") == 3
                assert "requesting LOCAL_POSITION_NED 20 Hz and sending setpoints at 10 Hz" in text
                # at most the control rate; at least 4 Hz, which a ground station that keeps
                # up sends even when a loaded machine serves some samples late
                assert 4.0 <= per_vehicle_hz <= 10.5, per_vehicle_hz
            elif n == 3:  # positions lowered to 13.3 Hz, a setpoint still every control period
                assert "for 3 vehicle(s)" in text and "on it" not in text  # no second request
                assert (
                    "requesting LOCAL_POSITION_NED 13.3 Hz and sending setpoints at 10 Hz" in text
                )
                assert 4.0 <= per_vehicle_hz <= 10.5, per_vehicle_hz
            else:  # below the control rate: one setpoint per position sample, 6.1 Hz
                assert (
                    "requesting LOCAL_POSITION_NED 6.1 Hz and sending setpoints at 6.1 Hz" in text
                )
                assert 4.0 <= per_vehicle_hz <= 6.1 * 1.05, per_vehicle_hz
            # what the vehicles and the ground station put on each line fits its share
            per_link = _window_rate(samples, 10.0) / len(bridges)
            assert per_link <= LINK_SHARE * LINE * 1.05, per_link
            for b in bridges:
                assert b.down.stats.dropped_frames == 0 and b.up.stats.dropped_frames == 0


async def _line(proc: asyncio.subprocess.Process, pattern: str) -> re.Match[str]:
    """The first line of ``proc``'s stdout matching ``pattern`` (within 30 s)."""
    assert proc.stdout is not None
    async with asyncio.timeout(30):
        while line := (await proc.stdout.readline()).decode():
            if m := re.search(pattern, line):
                return m
    raise AssertionError(f"no line matching {pattern!r}")


async def test_users_serial_links_from_the_command_line(capsys: pytest.CaptureFixture[str]) -> None:
    """`gcs-alliance sitl --serial 57600` serves each vehicle on a pty; `python -m
    sitl_mock.serial_bridge` makes one for any UDP vehicle; `status` reads both."""
    async with asyncio.timeout(60):
        mock = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "sitl_mock", "--count", "2", "--base-port", "0",
            "--speedup", "5", "--serial", "57600", "--quiet",
            stdout=asyncio.subprocess.PIPE,
        )  # fmt: skip
        bridge = None
        try:
            udp2 = (await _line(mock, r"sysid +2 .*pymavlink (udpout:\S+)")).group(1)
            serial1 = (await _line(mock, r"sysid +1: serial (\S+)")).group(1)
            assert re.fullmatch(r"/dev/pts/\d+,57600", serial1)
            bridge = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "sitl_mock.serial_bridge", udp2, "--time-scale", "5",
                stdout=asyncio.subprocess.PIPE,
            )  # fmt: skip
            serial2 = (await _line(bridge, r"url (\S+)")).group(1)
            code = await cli("status", serial1, serial2, "--once", "--wait", "2")
            out = capsys.readouterr()
            assert code == 0, out.err
            assert "0:1" in out.out and "1:2" in out.out
        finally:
            for proc in (bridge, mock):
                if proc is not None and proc.returncode is None:
                    proc.send_signal(signal.SIGINT)
            for proc in (bridge, mock):
                if proc is not None:
                    async with asyncio.timeout(20):
                        assert await proc.wait() == 0

"""MAVProxy (the PyPI package) driven non-interactively through its stdin against the mock."""

from __future__ import annotations

import asyncio
import os
import re
import shutil
import sys
from pathlib import Path

import pytest

from sitl_mock import Swarm, SwarmConfig
from sitl_mock.config import VehicleInit

pytestmark = [pytest.mark.network, pytest.mark.mavproxy, pytest.mark.slow]


def mavproxy_exe() -> str:
    exe = Path(sys.executable).with_name("mavproxy.py")
    found = str(exe) if exe.exists() else shutil.which("mavproxy.py")
    if not found:
        pytest.skip("mavproxy.py not installed")
    return found


async def start_mavproxy(tmp_path: Path, master: str, *options: str) -> asyncio.subprocess.Process:
    """MAVProxy on ``master``, driven through its stdin, its output on stdout; its state and
    tlog in ``tmp_path``."""
    return await asyncio.create_subprocess_exec(
        sys.executable,
        mavproxy_exe(),
        f"--master={master}",
        *options,
        f"--state-basedir={tmp_path}",
        f"--logfile={tmp_path / 'mav.tlog'}",
        stdin=asyncio.subprocess.PIPE,
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.STDOUT,
        cwd=tmp_path,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


async def read_until(stream: asyncio.StreamReader, pattern: str, log: list[str]) -> re.Match[str]:
    rx = re.compile(pattern)
    while True:
        raw = await stream.readline()
        if not raw:
            raise AssertionError(f"the process exited before {pattern!r}; output:\n" + "".join(log))
        line = raw.decode(errors="replace")
        log.append(line)
        m = rx.search(line)
        if m:
            return m


COPTER = SwarmConfig(count=3, speedup=2.0, autopilot="ardupilot")
#: three ArduPlane vehicles: MAVProxy decodes their modes with ArduPlane's table (type 1)
PLANE = SwarmConfig(
    vehicles=[VehicleInit(k, (0.0, 20.0 * k, 0.0), "fixed_wing") for k in (1, 2, 3)],
    speedup=2.0, autopilot="ardupilot", fixed_wing="plane",
)  # fmt: skip


@pytest.mark.parametrize(
    ("cfg", "boot_mode", "param"),
    [(COPTER, "STABILIZE", r"WPNAV_SPEED\s+1250"), (PLANE, "MANUAL", r"AIRSPEED_CRUISE\s+22")],
    ids=["arducopter", "arduplane"],
)
async def test_mavproxy_sees_vehicle_params_and_switches_mode(
    tmp_path: Path, cfg: SwarmConfig, boot_mode: str, param: str
) -> None:
    async with Swarm(cfg) as swarm:
        port = swarm.ports[2]
        proc = await start_mavproxy(tmp_path, f"udpout:127.0.0.1:{port}", "--target-system=2")
        assert proc.stdin is not None and proc.stdout is not None
        log: list[str] = []
        try:
            async with asyncio.timeout(40):
                await read_until(proc.stdout, r"Detected vehicle 2:1", log)
                await read_until(proc.stdout, rf"Mode {boot_mode}", log)
                m = await read_until(proc.stdout, r"Received (\d+) parameters", log)
                n_params = len(swarm.vehicle(2).params)
                assert int(m.group(1)) == n_params
                proc.stdin.write(b"mode GUIDED\n")
                await proc.stdin.drain()
                await read_until(proc.stdout, r"Mode GUIDED", log)
                name = param.split("\\")[0]
                proc.stdin.write(f"param show {name}\n".encode())
                await proc.stdin.drain()
                await read_until(proc.stdout, param, log)
        finally:
            if proc.returncode is None:  # MAVProxy's own "exit" can linger on its threads
                proc.kill()
                async with asyncio.timeout(10):
                    await proc.wait()
        assert swarm.vehicle(2).mode.name == "GUIDED"
        assert not any("Traceback" in line for line in log), "".join(log)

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


async def test_mavproxy_sees_vehicle_params_and_switches_mode(tmp_path: Path) -> None:
    async with Swarm(SwarmConfig(count=3, speedup=2.0, autopilot="ardupilot")) as swarm:
        port = swarm.ports[2]
        proc = await start_mavproxy(tmp_path, f"udpout:127.0.0.1:{port}", "--target-system=2")
        assert proc.stdin is not None and proc.stdout is not None
        log: list[str] = []
        try:
            async with asyncio.timeout(40):
                await read_until(proc.stdout, r"Detected vehicle 2:1", log)
                await read_until(proc.stdout, r"Mode STABILIZE", log)
                m = await read_until(proc.stdout, r"Received (\d+) parameters", log)
                n_params = len(swarm.vehicle(2).params)
                assert int(m.group(1)) == n_params
                proc.stdin.write(b"mode GUIDED\n")
                await proc.stdin.drain()
                await read_until(proc.stdout, r"Mode GUIDED", log)
                proc.stdin.write(b"param show WPNAV_SPEED\n")
                await proc.stdin.drain()
                await read_until(proc.stdout, r"WPNAV_SPEED\s+1250", log)
        finally:
            if proc.returncode is None:  # MAVProxy's own "exit" can linger on its threads
                proc.kill()
                async with asyncio.timeout(10):
                    await proc.wait()
        assert swarm.vehicle(2).mode.name == "GUIDED"
        assert not any("Traceback" in line for line in log), "".join(log)

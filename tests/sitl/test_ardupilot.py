"""`gcs-alliance sitl --ardupilot PATH` (issue 10, item 7): the command lines, homes, defaults
files and URLs built for a mission (no ArduPilot on this machine), and the process management
with a fake executable standing in for the user's arducopter."""

from __future__ import annotations

import asyncio
import io
import os
import signal
import stat
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from gcs_alliance.cli import main as cli
from gcs_alliance.core.geodesy import geodetic_to_ned
from gcs_alliance.errors import UsageError
from gcs_alliance.mission import load_mission
from sitl_mock.ardupilot import SitlInstance, plan_instances, run_instances

ROOT = Path(__file__).resolve().parents[2]
COPTERS = ROOT / "configs" / "copters_five.yaml"
PAPER = ROOT / "configs" / "paper_drones2022.yaml"
FAKE = '#!/bin/sh\necho "fake sitl $*"\nexec sleep 600\n'


def _exe(path: Path, text: str = FAKE) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return path


def test_one_copter_instance_per_fleet_member(tmp_path: Path) -> None:
    binary = _exe(tmp_path / "bin" / "arducopter")
    mission = load_mission(COPTERS)
    plan = plan_instances(mission, binary, speedup=5, run_dir=tmp_path / "run")
    assert [s.sysid for s in plan] == [1, 2, 3, 4, 5]
    assert [s.instance for s in plan] == [0, 1, 2, 3, 4]
    assert [s.url for s in plan] == [f"tcp:127.0.0.1:{5760 + 10 * i}" for i in range(5)]
    s = plan[1]
    assert s.argv() == [
        str(binary),
        "-w",
        "--model",
        "quad",
        "--speedup",
        "5",
        "-I",
        "1",
        "--home",
        f"{s.home[0]:.7f},{s.home[1]:.7f},584.00,45",
        "--sysid",
        "2",
        "--defaults",
        str(tmp_path / "run" / "vehicle2" / "sysid2.parm"),
    ]
    assert "MAV_SYSID 2\n" in s.defaults_text()
    o = mission.origin
    for s, v in zip(plan, mission.fleet, strict=True):
        n, e, d = geodetic_to_ned(*s.home[:3], o.lat_deg, o.lon_deg, o.alt_m)
        np.testing.assert_allclose([float(n), float(e), float(d)], [*v.start_m, 0.0], atol=1e-3)


def test_a_checkout_gives_the_kinds_binary_and_its_defaults(tmp_path: Path) -> None:
    _exe(tmp_path / "ardupilot" / "build" / "sitl" / "bin" / "arduplane")
    parm = tmp_path / "ardupilot" / "Tools" / "autotest" / "default_params" / "plane.parm"
    parm.parent.mkdir(parents=True)
    parm.write_text("")
    plan = plan_instances(
        load_mission(PAPER), tmp_path / "ardupilot", speedup=1, run_dir=tmp_path, instance_base=3
    )
    assert {s.binary.name for s in plan} == {"arduplane"}
    assert plan[0].argv()[plan[0].argv().index("--model") + 1] == "plane"
    assert plan[0].instance == 3 and plan[0].port == 5790
    assert plan[0].argv()[-1] == f"{parm},{tmp_path / 'vehicle1' / 'sysid1.parm'}"


@pytest.mark.parametrize("case", ["missing", "not_executable", "wrong_kind", "empty_checkout"])
def test_a_bad_path_is_one_line_and_exit_2(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "arducopter"
    mission = COPTERS
    if case == "not_executable":
        path.write_text(FAKE)
    elif case == "wrong_kind":  # a plane mission, only arducopter given
        _exe(path)
        mission = PAPER
    elif case == "empty_checkout":
        path = tmp_path / "ardupilot"
        path.mkdir()
    with pytest.raises(UsageError):
        plan_instances(load_mission(mission), path, speedup=1, run_dir=tmp_path)
    rc = cli.main(["sitl", "--ardupilot", str(path), "--mission", str(mission), "-q"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and str(path) in err, err


def test_ardupilot_needs_a_mission(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    binary = _exe(tmp_path / "arducopter")
    assert cli.main(["sitl", "--ardupilot", str(binary)]) == 2
    assert "--mission" in capsys.readouterr().err


async def _wait_for(cond: Callable[[], bool], timeout: float = 30.0) -> None:
    async with asyncio.timeout(timeout):
        while not cond():
            await asyncio.sleep(0.05)


async def test_instances_run_log_and_stop(tmp_path: Path) -> None:
    binary = _exe(tmp_path / "bin" / "arducopter")
    plan = plan_instances(load_mission(COPTERS), binary, speedup=2, run_dir=tmp_path / "run")
    out, stop = io.StringIO(), asyncio.Event()
    async with asyncio.timeout(60):
        task = asyncio.create_task(run_instances(plan, out, stop))
        try:
            # Each fake writes its arguments to its log when it starts.
            await _wait_for(
                lambda: all(s.log_path.exists() and s.log_path.read_text() for s in plan)
            )
            for s in plan:
                assert s.log_path.read_text().strip() == "fake sitl " + " ".join(s.argv()[1:])
                assert s.defaults_path.read_text() == s.defaults_text()
            # the URLs are printed once every instance has started, which can be after the
            # fakes wrote their logs: wait for them too (a race seen on a loaded machine)
            await _wait_for(lambda: all(s.url in out.getvalue() for s in plan))
            pids = _children_of_log(plan)
        finally:
            stop.set()
        assert await task == 0
    for pid in pids:
        assert not _alive(pid), pid


async def test_an_instance_that_exits_is_reported(tmp_path: Path) -> None:
    binary = _exe(tmp_path / "bin" / "arducopter", "#!/bin/sh\necho bad build; exit 3\n")
    plan = plan_instances(load_mission(COPTERS), binary, speedup=1, run_dir=tmp_path / "run")
    out = io.StringIO()
    async with asyncio.timeout(60):
        assert await run_instances(plan, out, asyncio.Event()) == 1
    assert "exited with 3" in out.getvalue() and str(plan[0].workdir) in out.getvalue()


def _children_of_log(plan: list[SitlInstance]) -> list[int]:
    """The fakes' pids, found by their working directory (ours only)."""
    pids = []
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                cwd = os.readlink(f"/proc/{pid}/cwd")
            except OSError:
                continue
            if any(cwd == str(s.workdir) for s in plan):
                pids.append(int(pid))
    assert len(pids) == len(plan), pids
    return pids


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False


async def test_the_command_prints_the_urls_and_stops_on_ctrl_c(tmp_path: Path) -> None:
    """`gcs-alliance sitl --ardupilot FAKE --mission FILE` as a user runs it: the URLs on
    stdout, then SIGINT (Ctrl-C) stops every instance and the command exits 0."""
    binary = _exe(tmp_path / "bin" / "arducopter")
    run_dir = tmp_path / "run"
    argv = ["-m", "gcs_alliance", "sitl", "--ardupilot", str(binary), "--mission", str(COPTERS)]
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        *argv,
        "--run-dir",
        str(run_dir),
        "--speedup",
        "3",
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
    )
    try:
        assert proc.stdout is not None
        lines: list[str] = []
        async with asyncio.timeout(120):  # a cold interpreter on a loaded machine
            while not lines or not lines[-1].startswith("  run:"):
                line = (await proc.stdout.readline()).decode()
                assert line, "sitl exited before printing its URLs"
                lines.append(line)
        urls = [f"tcp:127.0.0.1:{5760 + 10 * i}" for i in range(5)]
        assert lines[-1].split()[-5:] == urls
        plan = plan_instances(load_mission(COPTERS), binary, speedup=3, run_dir=run_dir)
        async with asyncio.timeout(30):
            await _wait_for(lambda: all(s.log_path.read_text() for s in plan))
        pids = _children_of_log(plan)
        proc.send_signal(signal.SIGINT)
        async with asyncio.timeout(60):
            assert await proc.wait() == 0
        for pid in pids:
            assert not _alive(pid), pid
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()


async def test_a_binary_that_cannot_start_is_one_line(tmp_path: Path) -> None:
    binary = _exe(tmp_path / "bin" / "arducopter", "\x7fELF not really\n")
    plan = plan_instances(load_mission(COPTERS), binary, speedup=1, run_dir=tmp_path / "run")
    with pytest.raises(UsageError, match="cannot start"):
        async with asyncio.timeout(60):
            await run_instances(plan, io.StringIO(), asyncio.Event())

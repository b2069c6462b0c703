"""`gcs-alliance run` from the command line: bad URLs, missing vehicles and a refused step
are one-line errors with the documented exit codes; a mock in another process is reachable by
the URLs it prints; SIGINT interrupts it, even when it was started with SIGINT ignored (as a
background job of a non-interactive shell is: how the Ctrl-C test once saw a mission fly on);
SIGTERM stops it as SIGINT does (every vehicle brakes, the record says "terminated"), exit 143."""

from __future__ import annotations

import asyncio
import contextlib
import json
import re
import signal
import socket
import subprocess
import sys
from collections.abc import AsyncIterator, Iterator
from pathlib import Path

import pytest

from tests.e2e.conftest import PAPER
from tests.sitl.test_mavproxy import read_until

pytestmark = [pytest.mark.network]


def _ignore_sigint() -> None:
    """A child's start as a background job of a non-interactive shell: SIGINT ignored."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _disposition(pid: int, sig: int) -> str | None:
    """What process ``pid`` does with ``sig``: "ignored", "caught" (a handler), "default", or
    None where /proc does not say (not Linux)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    masks = dict(line.split(":\t", 1) for line in status.splitlines() if ":\t" in line)
    bit = 1 << (sig - 1)  # in /proc/PID/status's SigIgn and SigCgt masks
    if int(masks["SigIgn"], 16) & bit:
        return "ignored"
    return "caught" if int(masks["SigCgt"], 16) & bit else "default"


async def _handler_in_place(pid: int, sig: int = signal.SIGINT, within_s: float = 60.0) -> None:
    """Wait until ``pid`` has a handler of ``sig`` installed (the condition for a SIGINT to be
    Ctrl-C, for a SIGTERM to stop the flight rather than kill the process); on a system
    without /proc, return at once (the caller waited for a line that is printed inside
    ``asyncio.run`` already)."""
    async with asyncio.timeout(within_s):
        while (state := _disposition(pid, sig)) not in (None, "caught"):
            await asyncio.sleep(0.05)
    assert state in (None, "caught"), state


def _gcs(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcs_alliance", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_bad_url_is_exit_2_without_traceback(tmp_path: Path) -> None:
    p = _gcs("run", "--mission", str(PAPER), "udpout:127.0.0.1:notaport", "--out", str(tmp_path))
    assert p.returncode == 2
    assert "udpout:127.0.0.1:notaport" in p.stderr and "not a number" in p.stderr
    assert "Traceback" not in p.stderr


def test_missing_vehicles_are_named(tmp_path: Path) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))  # a port where nobody answers
        port = s.getsockname()[1]
        p = _gcs(
            "run",
            "--mission",
            str(PAPER),
            f"udpout:127.0.0.1:{port}",
            "--discover-timeout",
            "1",
            "--out",
            str(tmp_path),
            "--quiet",
        )
    assert p.returncode == 1
    assert "1, 2, 3, 4, 5" in p.stderr and "not seen" in p.stderr
    assert "Traceback" not in p.stderr


def test_without_a_terminal_run_prints_progress_within_10_s_of_silence(tmp_path: Path) -> None:
    """Issue 12, item 6: stderr is a pipe here; the ground station waits 12 s for vehicles that
    never come, and the progress timer (10 s of wall time without a line) prints the phase
    line before the wait ends (both are timers of one event loop: their order holds under
    load)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        p = _gcs(
            "run", "--mission", str(PAPER), f"udpout:127.0.0.1:{port}",
            "--discover-timeout", "12", "--out", str(tmp_path), "--no-ui", "--no-plots",
        )  # fmt: skip
    assert p.returncode == 1, p.stderr
    lines = p.stderr.splitlines()
    waiting = next(i for i, x in enumerate(lines) if "waiting for vehicles" in x)
    progress = [i for i, x in enumerate(lines) if "phase 1/6 preflight" in x]
    failed = next(i for i, x in enumerate(lines) if "not seen" in x)
    assert progress and waiting < progress[0] < failed, p.stderr


async def test_sigint_interrupts_run_even_when_started_with_sigint_ignored(
    tmp_path: Path,
) -> None:
    """`run` inherits SIGINT ignored (``cmd &`` in a script): it takes SIGINT back, and a
    SIGINT while it waits for vehicles is exit 130, "interrupted", long before the 60 s
    discovery timeout would end it with exit 1."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))  # a port where nobody answers
        port = s.getsockname()[1]
        gcs = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "gcs_alliance", "run", "--mission", str(PAPER),
            f"udpout:127.0.0.1:{port}", "--discover-timeout", "60", "--out", str(tmp_path),
            "--no-ui", "--no-plots",
            stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.PIPE,
            preexec_fn=_ignore_sigint,
        )  # fmt: skip
        log: list[str] = []
        try:
            async with asyncio.timeout(120):
                assert gcs.stderr is not None
                await read_until(gcs.stderr, r"waiting for", log)  # inside asyncio.run
                await _handler_in_place(gcs.pid)
                gcs.send_signal(signal.SIGINT)
                _, rest = await gcs.communicate()
        finally:
            if gcs.returncode is None:
                gcs.kill()
                await gcs.wait()
    err = "".join(log) + rest.decode(errors="replace")
    assert gcs.returncode == 130, err
    assert "gcs-alliance: interrupted" in err and "not seen" not in err, err
    assert "Traceback" not in err, err


@pytest.fixture
def mock_with_flat_battery() -> Iterator[list[str]]:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl_mock",
            "--mission",
            str(PAPER),
            "--base-port",
            "0",
            "--speedup",
            "20",
            "--fault",
            "3:battery_drain_per_s=1",
            "--quiet",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        urls: list[str] = []
        for line in proc.stdout:  # the mock prints its URLs at once, then goes quiet
            urls += re.findall(r"pymavlink (udpout:\S+)", line)
            if len(urls) == 5:
                break
        assert len(urls) == 5, proc.stderr.read() if proc.stderr else ""
        yield urls
    finally:
        proc.terminate()
        proc.communicate(timeout=20)  # drains and closes both pipes


def test_refused_arming_is_named_and_nothing_flies(
    mock_with_flat_battery: list[str], tmp_path: Path
) -> None:
    p = _gcs(
        "run",
        "--mission",
        str(PAPER),
        *mock_with_flat_battery,
        "--position-source",
        "local",
        "--out",
        str(tmp_path),
        "--quiet",
    )
    assert p.returncode == 1
    assert "vehicle 3: MAV_CMD_COMPONENT_ARM_DISARM refused: MAV_RESULT_FAILED" in p.stderr
    assert "none took off" in p.stderr
    assert "Traceback" not in p.stderr


async def test_ctrl_c_says_what_each_vehicle_was_commanded_and_fleet_brings_them_home(
    tmp_path: Path,
) -> None:
    """Issue 12: SIGINT to `run` mid-mission (stderr a pipe): every vehicle brakes, the run
    prints one line per vehicle and the `fleet` command to use next, exits 130; that command,
    run as printed, puts every vehicle in RTL (exit 0, five accepted). `run` starts with
    SIGINT ignored, as under a background job (the flake this test once showed: the signal
    ignored, the mission flown to the end, exit 0); the signal is sent once the mission flies
    and a SIGINT handler is in place."""
    async with _run_flying(tmp_path) as (gcs, log):
        await _handler_in_place(gcs.pid)
        gcs.send_signal(signal.SIGINT)
        _, rest = await gcs.communicate()
        err = "".join(log) + rest.decode(errors="replace")
        assert gcs.returncode == 130, err
        for s in range(1, 6):
            assert f"stopped: vehicle {s}: commanded BRAKE, now BRAKE, armed" in err, err
        m = re.search(r"next: gcs-alliance fleet rtl ((?:udpout:\S+ ?){5})", err)
        assert m, err
        assert "gcs-alliance: interrupted" in err and "Traceback" not in err
        fleet = await asyncio.create_subprocess_exec(
            *PY, "gcs_alliance", "fleet", "rtl", *m.group(1).split(),
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
        )  # fmt: skip
        out, ferr = await fleet.communicate()
        text = out.decode() + ferr.decode()
        assert fleet.returncode == 0, text
        assert "5 of 5 vehicle(s) accepted" in text
        assert text.count("MAV_RESULT_ACCEPTED") == 5


async def test_sigterm_stops_run_as_ctrl_c_does_and_exits_143(tmp_path: Path) -> None:
    """SIGTERM (systemd, ``docker stop``, plain ``kill``) to `run` mid-mission: every vehicle
    brakes as on Ctrl-C, summary.json says "terminated" with each vehicle's ack, stderr names
    the run directory, exit 143 (128 + 15). Before, Python's default for SIGTERM killed the
    process on the spot: no brake, no summary, the vehicles on their last setpoint. Sent once
    the mission flies and a SIGTERM handler is in place (the event loop's)."""
    async with _run_flying(tmp_path) as (gcs, log):
        await _handler_in_place(gcs.pid, signal.SIGTERM)
        gcs.send_signal(signal.SIGTERM)
        _, rest = await gcs.communicate()
    err = "".join(log) + rest.decode(errors="replace")
    assert gcs.returncode == 143, err
    for s in range(1, 6):
        assert f"stopped: vehicle {s}: commanded BRAKE, now BRAKE, armed" in err, err
    assert f"run terminated; run directory: {tmp_path}" in err, err
    assert "gcs-alliance: terminated (SIGTERM)" in err and "Traceback" not in err, err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["failure"] == "terminated" and not summary["mission_completed"], summary
    assert summary["aborted"]["commanded"] == {str(s): "OK" for s in range(1, 6)}, summary


PY = (sys.executable, "-m")


async def _mock() -> asyncio.subprocess.Process:
    """The paper's five vehicles in a mock of their own process, at 20x."""
    return await asyncio.create_subprocess_exec(
        *PY, "sitl_mock", "--mission", str(PAPER), "--base-port", "0", "--speedup", "20",
        "--quiet", stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.DEVNULL,
    )  # fmt: skip


async def _mock_urls(mock: asyncio.subprocess.Process) -> list[str]:
    assert mock.stdout is not None
    urls: list[str] = []
    while len(urls) < 5:
        urls += re.findall(r"pymavlink (udpout:\S+)", (await mock.stdout.readline()).decode())
    return urls


@contextlib.asynccontextmanager
async def _run_flying(
    out: Path,
) -> AsyncIterator[tuple[asyncio.subprocess.Process, list[str]]]:
    """The paper's mission flown by `run` (its stderr so far in the list) on a mock of its
    own, both in processes of their own, within 240 s of wall; both killed at the end if they
    still run."""
    mock = await _mock()
    gcs = None
    log: list[str] = []
    try:
        async with asyncio.timeout(240):
            gcs = await _run_on(await _mock_urls(mock), out, log)
            yield gcs, log
    finally:
        for p in (gcs, mock):
            if p is not None and p.returncode is None:
                p.kill()
                await p.wait()


async def _run_on(urls: list[str], out: Path, log: list[str]) -> asyncio.subprocess.Process:
    """`run` of the paper's mission on ``urls`` (started with SIGINT ignored, as a background
    job is), returned once its mission flies (its stderr lines so far in ``log``)."""
    gcs = await asyncio.create_subprocess_exec(
        *PY, "gcs_alliance", "run", "--mission", str(PAPER), *urls,
        "--position-source", "local", "--out", str(out), "--no-ui", "--no-plots",
        stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.PIPE,
        preexec_fn=_ignore_sigint,
    )  # fmt: skip
    assert gcs.stderr is not None
    try:
        await read_until(gcs.stderr, r"phase 2/6 cruise", log)  # the mission is flying
    except BaseException:
        gcs.kill()
        await gcs.wait()
        raise
    return gcs

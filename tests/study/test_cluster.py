"""`gcs-alliance study --address ray://HOST:PORT` against a Ray head this test starts on
loopback (`ray start --head --block`) and stops (its process group) afterwards."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.study.test_study import SMALL, WORKERS_AT_NICE_0

pytestmark = pytest.mark.slow
BIN = Path(sys.executable).parent


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket() for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def _wait_for_port(port: int, proc: subprocess.Popen[bytes], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"ray start exited with {proc.returncode}")
        with socket.socket() as s:
            s.settimeout(0.5)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise TimeoutError(f"the Ray head did not listen on port {port} in {timeout} s")


@pytest.fixture(scope="module")
def ray_head() -> Iterator[str]:
    gcs, client, node, obj, metrics, agent, runtime = _free_ports(7)
    temp = tempfile.mkdtemp(prefix="rayhd", dir="/tmp")  # short: Ray's socket paths
    # On SIGTERM `ray start --block` first asks the GCS to drain the node, and waits up to
    # RAY_GRACEFUL_SHUTDOWN_DRAIN_TIMEOUT_S (30 s by default) for it; the GCS got the same
    # SIGTERM (the whole group is signalled), and the teardown took 30.0 s in every run.
    # Nothing runs on this head by then: there is nothing to drain.
    env = {
        **os.environ,
        "RAY_USAGE_STATS_ENABLED": "0",
        "RAY_GRACEFUL_SHUTDOWN_DRAIN_TIMEOUT_S": "0",
        **dict([WORKERS_AT_NICE_0]),
    }
    cmd = [
        str(BIN / "ray"), "start", "--head", "--block",
        "--node-ip-address=127.0.0.1", f"--port={gcs}", f"--ray-client-server-port={client}",
        f"--node-manager-port={node}", f"--object-manager-port={obj}",
        f"--metrics-export-port={metrics}", f"--dashboard-agent-listen-port={agent}",
        f"--runtime-env-agent-port={runtime}", "--include-dashboard=false",
        "--num-cpus=2", f"--temp-dir={temp}", "--disable-usage-stats",
    ]  # fmt: skip
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    try:
        _wait_for_port(client, proc, 120.0)
        yield f"ray://127.0.0.1:{client}"
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


def test_the_same_study_runs_on_a_cluster_by_address(ray_head: str, tmp_path: Path) -> None:
    path = tmp_path / "study.yaml"
    # Two trials: the test is about reaching the cluster, the grid is tested in test_study.py.
    path.write_text(
        SMALL.replace("trials: 2", "trials: 1").replace("  latency_s: [0.0, 0.6]\n", "")
    )
    out = tmp_path / "out"
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    done = subprocess.run(
        [str(BIN / "gcs-alliance"), "study", str(path), "--out", str(out), "--address", ray_head],
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "2/2 stored" in done.stdout
    keys = pq.read_table(out / "rows").column("key").to_pylist()
    assert len(keys) == len(set(keys)) == 2
    assert (out / "loss.png").exists()

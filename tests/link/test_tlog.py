"""The tlog reads back with pymavlink exactly as MAVProxy's would."""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink import mavutil

from gcs_alliance.link import messages as m
from gcs_alliance.link.codec import Encoder
from gcs_alliance.link.tlog import TlogWriter, read_records


def test_tlog_round_trip_through_pymavlink(tmp_path: Path) -> None:
    path = tmp_path / "run" / "flight.tlog"
    enc = Encoder(1, 1)
    stamps = [1_700_000_000_000_000 + 100_000 * i for i in range(20)]
    with TlogWriter(path) as tlog:
        for i, t in enumerate(stamps):
            msg = m.set_position_target_local_ned(1, time_boot_ms=i, velocity=(float(i), 0.0, 0.0))
            tlog.write(enc.encode(msg), t)
        tlog.write_many([enc.encode(m.heartbeat()), enc.encode(m.heartbeat())], stamps[-1] + 1)
        assert tlog.records == 22
    conn = mavutil.mavlink_connection(str(path))
    got = []
    while (msg := conn.recv_match()) is not None:
        got.append(msg)
    conn.close()
    assert len(got) == 22
    assert [g.get_type() for g in got[:20]] == ["SET_POSITION_TARGET_LOCAL_NED"] * 20
    assert [g.vx for g in got[:20]] == [float(i) for i in range(20)]
    assert [round(g._timestamp * 1e6) for g in got[:20]] == stamps
    records = read_records(path)
    assert len(records) == 22 and records[0][0] == stamps[0]


def test_flush_interval_makes_records_visible_while_open(tmp_path: Path) -> None:
    path = tmp_path / "f.tlog"
    clock = [0.0]
    tlog = TlogWriter(path, flush_interval_s=1.0, flush_clock=lambda: clock[0])
    frame = Encoder(1, 1).encode(m.heartbeat())
    tlog.write(frame, 1)
    assert path.stat().st_size == 0  # buffered
    clock[0] = 1.5
    tlog.write(frame, 2)
    assert path.stat().st_size == 2 * (8 + len(frame))  # flushed as it goes
    tlog.close()
    tlog.write(frame, 3)  # after close: ignored, not an error
    assert len(read_records(path)) == 2


def test_mavlogdump_reads_it(tmp_path: Path) -> None:
    import subprocess
    import sys

    script = Path(sys.executable).parent / "mavlogdump.py"
    if not script.exists():
        pytest.skip("mavlogdump.py is not installed next to this Python")
    path = tmp_path / "f.tlog"
    enc = Encoder(1, 1)
    with TlogWriter(path) as tlog:
        for i in range(5):
            sp = m.set_position_target_local_ned(1, time_boot_ms=i, velocity=(float(i), 0.0, 0.0))
            tlog.write(enc.encode(sp), 1_700_000_000_000_000 + i * 1000)
        tlog.write(enc.encode(m.heartbeat()), 1_700_000_000_010_000)
    out = subprocess.run(
        [sys.executable, str(script), "--types", "SET_POSITION_TARGET_LOCAL_NED", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    lines = [ln for ln in out.splitlines() if "SET_POSITION_TARGET_LOCAL_NED" in ln]
    assert len(lines) == 5 and "vx : 4.0" in lines[4]

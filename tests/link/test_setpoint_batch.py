"""The batch SET_POSITION_TARGET_LOCAL_NED packer: byte for byte pymavlink's frames."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from gcs_alliance.fleet import VehicleKey, VehicleRef
from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.link import messages as m
from gcs_alliance.link.codec import (
    SETPOINT_FLOATS,
    Encoder,
    decode_all,
    pack_setpoints,
    setpoint_finite,
)
from tests.link.fake_vehicle import FakeVehicle
from tests.link.test_loopback import connect


def _pymavlink_frames(
    enc: Encoder,
    targets: np.ndarray,
    comps: np.ndarray,
    values: np.ndarray,
    t_ms: int,
    mask: int,
    frame: int,
) -> list[bytes]:
    out = []
    for ts, tc, row in zip(targets.tolist(), comps.tolist(), values.tolist(), strict=True):
        x, y, z, vx, vy, vz, ax, ay, az, yaw, yaw_rate = row
        msg = m.set_position_target_local_ned(
            ts, time_boot_ms=t_ms, position=(x, y, z), velocity=(vx, vy, vz),
            acceleration=(ax, ay, az), yaw=yaw, yaw_rate=yaw_rate, type_mask=mask, frame=frame,
            target_component=tc,
        )  # fmt: skip
        out.append(enc.encode(msg))
    return out


@pytest.mark.parametrize("frame", [1, 8, 0])
def test_batch_frames_are_pymavlinks_byte_for_byte(frame: int) -> None:
    """Random fields (with zeros, -0.0, NaN, huge and tiny values, targets 0 so that frame 0
    strips trailing zero bytes), sequence numbers wrapping past 255, a time past 2**32 ms."""
    rng = np.random.default_rng(3)
    n = 400
    values = rng.normal(0.0, 30.0, (n, 11))
    values[rng.random((n, 11)) < 0.2] = 0.0
    values[5, 3] = -0.0
    values[6, 4] = math.nan
    values[7, :] = 0.0
    values[8, 0], values[9, 1] = 3.0e38, 1e-45
    targets = rng.integers(0, 256, n)
    comps = rng.integers(0, 256, n)
    targets[:50] = 0
    comps[:50] = 0
    t_ms = 2**32 + 12345
    for mask in (0x0C07, 0):
        ours, theirs = Encoder(255, 190), Encoder(255, 190)
        for _ in range(200):  # start both mid-sequence
            ours.take_seq()
            theirs.take_seq()
        seq = np.array([ours.take_seq() for _ in range(n)])
        got = pack_setpoints(seq, (255, 190), targets, comps, t_ms, values, mask, frame)
        want = _pymavlink_frames(theirs, targets, comps, values, t_ms, mask, frame)
        # a NaN or inf in a used field is refused (None), where pymavlink would pack it
        finite = setpoint_finite(values, mask)
        assert not finite[6]
        refused = [w if ok else None for w, ok in zip(want, finite, strict=True)]
        assert got == refused
        assert ours.seq == theirs.seq
    short = [len(f) for f in got if f is not None and len(f) < 65]
    assert bool(short) == (frame == 0)  # trailing zeros stripped only when frame is 0


def test_batch_frames_decode_to_the_fields() -> None:
    values = np.arange(22, dtype=np.float64).reshape(2, 11) + 0.5
    frames = pack_setpoints([0, 1], (255, 190), [3, 4], [1, 1], 777, values, 0x0C07, 1)
    msgs = decode_all(b"".join(f for f in frames if f is not None))
    assert [d.get_type() for d in msgs] == ["SET_POSITION_TARGET_LOCAL_NED"] * 2
    for d, row in zip(msgs, values, strict=True):
        assert [getattr(d, f) for f in SETPOINT_FLOATS] == row.tolist()
        assert (d.time_boot_ms, d.type_mask, d.coordinate_frame) == (777, 0x0C07, 1)
        assert (d.get_srcSystem(), d.get_srcComponent()) == (255, 190)
    assert [d.target_system for d in msgs] == [3, 4] and [d.get_seq() for d in msgs] == [0, 1]


def test_batch_refuses_what_pymavlink_refuses() -> None:
    values = np.zeros((2, 11))
    values[1, 2] = 1e39  # too large for a float32: pymavlink's struct.pack raises
    frames = pack_setpoints([0, 1], (1, 1), [1, 2], [1, 1], 0, values, 0, 1)
    assert frames[0] is not None and frames[1] is None
    with pytest.raises(OverflowError):
        Encoder(1, 1).encode(
            m.set_position_target_local_ned(2, time_boot_ms=0, z=1e39, type_mask=0)
        )
    with pytest.raises(ValueError, match="target_system"):
        pack_setpoints([0], (1, 1), [256], [1], 0, np.zeros((1, 11)), 0, 1)
    with pytest.raises(ValueError, match="values must be"):
        pack_setpoints([0], (1, 1), [1], [1], 0, np.zeros((1, 3)), 0, 1)
    assert pack_setpoints([], (1, 1), [], [], 0, np.zeros((0, 11)), 0, 1) == []


@pytest.mark.network
async def test_send_setpoints_over_loopback_counted_logged_superseding(tmp_path: Path) -> None:
    """Three vehicles on two links: the batch reaches each with its values and its link's
    next sequence numbers, supersedes a setpoint still queued by setpoints.send (counted as
    dropped), and every frame is counted and in the tlog (readable by pymavlink)."""
    fake_a, fake_b = await FakeVehicle.start(1, 2), await FakeVehicle.start(3)
    path = tmp_path / "flight.tlog"
    cfg = NetworkConfig(request_telemetry=False, tlog_path=path)
    async with asyncio.timeout(10):
        async with Network(cfg) as net:
            await connect(net, fake_a, 1, 2)
            await connect(net, fake_b, 3)
            net.setpoints.send(1, velocity=(99.0, 0.0, 0.0))  # queued, not yet written
            values = np.zeros((3, 11))
            values[:, 3:5] = [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]
            values[:, 6] = 0.25
            refs: list[VehicleRef] = [1, VehicleKey(0, 2), 3]
            seq_before = [lk.seq for lk in net.links]
            t0 = net.now()
            mask = m.TYPE_MASK_VELOCITY_ACCELERATION
            sent = net.setpoints.send_batch(refs, values, type_mask=mask)
            assert np.all(np.diff(sent) >= 0) and t0 <= sent[0] and sent[-1] <= net.now()
            assert [lk.seq for lk in net.links] == [seq_before[0] + 2, seq_before[1] + 1]
            got_a = await fake_a.wait_for("SET_POSITION_TARGET_LOCAL_NED", 2)
            (got_b,) = await fake_b.wait_for("SET_POSITION_TARGET_LOCAL_NED")
            c = net.counters["total"]
        assert c["tx_dropped"] == 1 and c["tx_by_type"]["SET_POSITION_TARGET_LOCAL_NED"] == 3
        by_target = {sp.target_system: sp for sp in [*got_a, got_b]}
        assert {t: (sp.vx, sp.vy, sp.afx) for t, sp in by_target.items()} == {
            1: (1.0, 2.0, 0.25), 2: (3.0, 4.0, 0.25), 3: (5.0, 6.0, 0.25)
        }  # fmt: skip
        assert {sp.type_mask for sp in by_target.values()} == {0x0C07}
        assert [sp.get_seq() for sp in got_a] == [seq_before[0], seq_before[0] + 1]
        assert got_b.get_seq() == seq_before[1]
    conn = mavutil.mavlink_connection(str(path))
    types: list[str] = []
    while (msg := conn.recv_match()) is not None:
        types.append(msg.get_type())
    conn.close()
    assert types.count("SET_POSITION_TARGET_LOCAL_NED") == 3
    fake_a.close()
    fake_b.close()

"""Pure parts: the fast packer is byte-identical to pymavlink, the parser accounts for every
byte, the physics tracks setpoints within its limits (docs/algorithm.md §3)."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import physics
from sitl_mock.codec import ATTITUDE, LOCAL_POSITION_NED, Encoder, FrameParser

floats = st.one_of(st.just(0.0), st.floats(-1e6, 1e6, allow_nan=False, width=32))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    seq=st.integers(0, 255),
    sysid=st.integers(1, 255),
    tb=st.integers(0, 2**32 - 1),
    vals=st.lists(floats, min_size=6, max_size=6),
)
def test_fast_pack_is_byte_identical(seq: int, sysid: int, tb: int, vals: list[float]) -> None:
    for packer, cls in (
        (LOCAL_POSITION_NED, mavlink.MAVLink_local_position_ned_message),
        (ATTITUDE, mavlink.MAVLink_attitude_message),
    ):
        enc = Encoder(sysid)
        enc.mav.seq = seq
        assert packer.pack(seq, sysid, 1, (tb, *vals)) == enc.pack(cls(tb, *vals))


def test_parser_accounts_for_every_byte() -> None:
    c: Counter[str] = Counter()
    p = FrameParser(c)
    good = Encoder(9).pack(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    bad = bytearray(good)
    bad[12] ^= 0xFF
    assert len(p.feed_datagram(good + b"\x01\x02garbage" + bytes(bad) + good[:7])) == 1
    assert c["rx_frames"] == 1 and c["rx_bad_crc"] == 1 and c["rx_truncated"] == 1
    assert c["rx_garbage_bytes"] == 9
    assert (
        c["rx_bytes"]
        == c["rx_good_bytes"] + c["rx_bad_bytes"] + c["rx_garbage_bytes"] + c["rx_truncated_bytes"]
    )


def make_state(n: int, fixed_wing: bool) -> physics.FleetState:
    s = physics.FleetState(n)
    s.fixed_wing[:] = fixed_wing
    s.v_min[:] = 40 / 3.6 if fixed_wing else 0.0
    s.v_max[:] = 60 / 3.6
    s.u_max[:] = 1.5
    s.cruise[:] = 12.5
    s.loiter_radius[:] = 200.0
    return s


def test_velocity_tracking_within_limits() -> None:
    s = make_state(4, fixed_wing=False)
    s.ctrl[:] = physics.Ctrl.VELOCITY
    s.pos[:, 2] = s.hold_z[:] = -100.0
    s.target_vel[:, :2] = [[5, 0], [0, -3], [30, 30], [1, 1]]
    speeds = []
    for _ in range(2000):
        physics.step(s, 0.02)
        speeds.append(np.linalg.norm(s.vel[:, :2], axis=1))
        assert np.all(np.linalg.norm(s.acc[:, :2], axis=1) <= 1.5 + 1e-9)
    np.testing.assert_allclose(s.vel[:2, :2], [[5, 0], [0, -3]], atol=1e-3)
    assert np.linalg.norm(s.vel[2, :2]) == pytest.approx(60 / 3.6)  # saturated at v_max
    assert np.max(speeds) <= 60 / 3.6 + 1e-9
    np.testing.assert_allclose(s.pos[:, 2], -100.0, atol=1e-6)  # altitude held


def test_fixed_wing_keeps_v_min_and_loiters() -> None:
    s = make_state(1, fixed_wing=True)
    s.ctrl[:] = physics.Ctrl.TAKEOFF
    s.hold_z[:] = -50.0
    for _ in range(3000):
        ev = physics.step(s, 0.02)
        if ev.takeoff_done.size:
            break
    assert s.flying_fw[0] and s.pos[0, 2] == pytest.approx(-50.0, abs=0.6)
    s.ctrl[:] = physics.Ctrl.HOLD
    s.hold_xy[:] = s.pos[:, :2] + [0.0, 200.0]
    speeds = []
    for _ in range(5000):
        physics.step(s, 0.02)
        speeds.append(float(np.linalg.norm(s.vel[0, :2])))
    assert min(speeds) >= 40 / 3.6 - 1e-9
    assert np.linalg.norm(s.pos[0, :2] - s.hold_xy[0]) == pytest.approx(200.0, rel=0.1)


def test_a_landing_ends_on_the_ground_whatever_height_it_started_from() -> None:
    # a descent step can end up to TOUCHDOWN_TOLERANCE_M (1 mm) above the ground, which counts
    # as touchdown: the vehicle must then stand at z = 0 (a loaded MAVSDK flight once saw it
    # disarmed 0.8 mm up)
    heights = np.random.default_rng(7).uniform(1.0, 2.0, 300)
    s = make_state(heights.size, fixed_wing=False)
    s.ctrl[:] = physics.Ctrl.LAND
    s.pos[:, 2] = -heights
    z_down = np.full(heights.size, np.nan)
    for _ in range(1000):
        ev = physics.step(s, 0.02)
        z_down[ev.touched_down] = s.pos[ev.touched_down, 2]
        s.ctrl[ev.touched_down] = physics.Ctrl.GROUND
        if not np.isnan(z_down).any():
            break
    assert not np.isnan(z_down).any()  # all 300 touched down
    assert np.count_nonzero(z_down) == 0  # 15 of these 300 stopped 0.05-1 mm up before


def test_cli_help_and_bad_args() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "sitl_mock", "--help"], capture_output=True, text=True, timeout=30
    )
    assert out.returncode == 0 and "--speedup" in out.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "sitl_mock", "--count", "0", "--base-port", "0"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and bad.stderr.count("\n") == 1


@pytest.mark.network
def test_cli_prints_urls_and_stops_on_sigint() -> None:
    import signal

    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl_mock", "--count", "2", "--base-port", "0", "--speedup", "10"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        lines = [proc.stdout.readline() for _ in range(3)]
        assert "sysid   2" in lines[2] and "udpout://127.0.0.1:" in lines[2]
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0 and "stopped" in rest


def _parse_both(frame: bytes) -> tuple[list[object], Counter[str], list[object], Counter[str]]:
    """What the single-frame path and parse_buffer make of one frame, with their counters."""
    fast_c: Counter[str] = Counter()
    slow_c: Counter[str] = Counter()
    fast_parser = FrameParser(fast_c)
    fast = fast_parser.feed_datagram(frame)
    assert fast_parser.mav.total_packets_received == 0  # parse_buffer was not used
    slow = FrameParser(slow_c)._parse(frame)
    return fast, fast_c, slow, slow_c


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    version=st.sampled_from((1, 2)),
    sysid=st.integers(1, 255),
    mask=st.integers(0, 0xFFFF),
    vals=st.lists(floats, min_size=11, max_size=11),
)
def test_single_frame_datagram_decodes_as_parse_buffer(
    version: int, sysid: int, mask: int, vals: list[float]
) -> None:
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    if version == 1:
        mav.WIRE_PROTOCOL_VERSION = "1.0"
    msg = mavlink.MAVLink_set_position_target_local_ned_message(1234, sysid, 1, 1, mask, *vals)
    frame = bytes(msg.pack(mav, force_mavlink1=version == 1))
    fast, fast_c, slow, slow_c = _parse_both(frame)
    assert len(fast) == len(slow) == 1
    assert fast[0].to_dict() == slow[0].to_dict()  # type: ignore[attr-defined]
    assert fast[0].get_msgbuf() == slow[0].get_msgbuf() == frame  # type: ignore[attr-defined]
    for attr in ("_payload", "_crc", "_signed"):
        assert getattr(fast[0], attr) == getattr(slow[0], attr), attr
    assert vars(fast[0].get_header()) == vars(slow[0].get_header())  # type: ignore[attr-defined]
    assert fast_c["rx_frames"] == 1 and fast_c["rx_good_bytes"] == len(frame)
    assert fast_c["rx_bytes"] == fast_c["rx_good_bytes"] and fast_c["rx_datagrams"] == 1
    assert (slow_c["rx_frames"], slow_c["rx_good_bytes"]) == (1, len(frame))


def test_every_plain_message_decodes_as_pymavlinks_decode() -> None:
    """The struct path covers every message without arrays or strings (178 in the dialect):
    random payloads, trailing zeros stripped as senders do, compat flags and sequence numbers
    set; the message object equals pymavlink's ``decode`` of the frame, attribute for
    attribute (header included), and parse_buffer was not used."""
    import random

    from sitl_mock.codec import _PLAIN, crc16

    def attributes(msg: object) -> str:
        d = dict(vars(msg))
        d["_header"] = vars(d["_header"])
        return repr(sorted(d.items()))  # repr: NaN fields compare equal

    rng = random.Random(5)
    assert {0, 76, 84, 86} <= set(_PLAIN)  # HEARTBEAT, COMMAND_LONG, both setpoints
    for msg_id, (cls, _unpack, size, _order, extra) in sorted(_PLAIN.items()):
        for k in range(3):
            payload = bytes(rng.getrandbits(8) for _ in range(size)) if k < 2 else bytes(size)
            if k == 1:
                payload = payload[: size // 2] + bytes(size - size // 2)
            plen = len(payload.rstrip(b"\x00")) or 1
            head = bytes([0xFD, plen, 0, k % 2, rng.getrandbits(8), 9, 1,
                          msg_id & 0xFF, (msg_id >> 8) & 0xFF, msg_id >> 16])  # fmt: skip
            frame = head + payload[:plen]
            frame += crc16(frame[1:] + extra).to_bytes(2, "little")
            parser = FrameParser(Counter())
            (ours,) = parser.feed_datagram(frame)
            theirs = mavlink.MAVLink(None).decode(bytearray(frame))
            assert parser.mav.total_packets_received == 0, cls.msgname
            assert type(ours) is cls and attributes(ours) == attributes(theirs), cls.msgname


def test_single_frame_faults_are_named_as_parse_buffer_names_them() -> None:
    good = Encoder(9).pack(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    unknown = bytearray(good)
    unknown[7] = 0xFE  # message id 0x0000FE is not in the dialect ...
    unknown[8] = 0xFF  # ... nor 0x00FFFE: pymavlink returns MAVLink_unknown (CRC unchecked)
    for frame, counter in ((bytes(bad_crc), "rx_bad_crc"), (bytes(unknown), "rx_unknown")):
        c: Counter[str] = Counter()
        assert FrameParser(c).feed_datagram(frame) == []
        assert c[counter] == 1, (counter, c)
        assert c["rx_bytes"] == len(frame)
        assert (
            c["rx_bytes"]
            == c["rx_good_bytes"]
            + c["rx_bad_bytes"]
            + c["rx_garbage_bytes"]
            + c["rx_truncated_bytes"]
        )


@pytest.mark.parametrize(
    ("frame", "want_pos", "want_vel"),
    [
        (1, [30.0, 40.0, -12.0], [1.0, 2.0, -0.5]),  # LOCAL_NED: as given
        (7, [130.0, 240.0, -22.0], [1.0, 2.0, -0.5]),  # LOCAL_OFFSET_NED: from the vehicle
        (8, [30.0, 40.0, -12.0], [-2.0, 1.0, -0.5]),  # BODY_NED: velocity turned by yaw 90 deg
        (9, [60.0, 230.0, -22.0], [-2.0, 1.0, -0.5]),  # BODY_OFFSET_NED: both turned
    ],
)
def test_setpoint_frames_become_these_targets(
    frame: int, want_pos: list[float], want_vel: list[float]
) -> None:
    """A position + velocity + acceleration setpoint (mask 0x0C00) in each local frame, to a
    vehicle at (100, 200, -10) heading east: the targets the physics then follows."""
    from sitl_mock import Swarm, SwarmConfig

    sw = Swarm(SwarmConfig(count=2, autopilot="ardupilot"))
    v = sw.vehicles[1]
    v.mode = v.p.mode(v.p.guided_mode)
    v.armed = True
    s = sw.state
    s.ctrl[1] = physics.Ctrl.VELOCITY
    s.pos[1] = (100.0, 200.0, -10.0)
    s.yaw[1] = np.pi / 2
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    msg = mavlink.MAVLink_set_position_target_local_ned_message(
        0, v.sysid, 1, frame, 0x0C00, 30.0, 40.0, -12.0, 1.0, 2.0, -0.5, 0.3, -0.2, 0.1, 0, 0
    )
    sw._deliver(1, bytes(msg.pack(gcs)))
    assert v.counters["setpoints_accepted"] == 1
    want_acc = [0.3, -0.2, 0.1] if frame in (1, 7) else [0.2, 0.3, 0.1]
    np.testing.assert_allclose(s.target_pos[1], want_pos, atol=1e-4)
    np.testing.assert_allclose(s.target_vel[1], want_vel, atol=1e-6)
    np.testing.assert_allclose(s.target_acc[1], want_acc, atol=1e-6)
    assert s.ctrl[1] == physics.Ctrl.TRACK and s.use_acc_ff[1]
    assert s.hold_z[1] == pytest.approx(want_pos[2], abs=1e-4) and not s.use_vz[1]
    assert s.target_pos[0].tolist() == [0.0, 0.0, 0.0]  # the other vehicle is untouched


def test_the_steps_plain_mode_values_are_ctrls() -> None:
    plain = {k: v for k, v in vars(physics.C).items() if k.isupper()}
    assert plain == {m.name: m.value for m in physics.Ctrl}
    assert all(type(v) is int for v in plain.values())

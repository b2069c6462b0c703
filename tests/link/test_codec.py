"""Codec: frames round-trip; bad CRC and garbage bytes are counted as malformed, never raised."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link import messages as m
from gcs_alliance.link.codec import (
    Encoder,
    FrameParser,
    LinkCounters,
    command_name,
    decode_all,
    is_malformed,
    merge_counters,
    message_id,
    result_name,
)


def _frames(n: int) -> list[bytes]:
    enc = Encoder(7, 1)
    return [enc.encode(m.heartbeat(type=2, autopilot=3)) for _ in range(n)]


def test_encoder_counts_sequence_and_names_source() -> None:
    enc = Encoder(9, 42)
    frames = [enc.encode(m.heartbeat()) for _ in range(300)]
    decoded = decode_all(b"".join(frames))
    assert len(decoded) == 300
    assert [d.get_seq() for d in decoded[:3]] == [0, 1, 2]
    assert decoded[256].get_seq() == 0
    assert enc.seq == 300 % 256
    assert {(d.get_srcSystem(), d.get_srcComponent()) for d in decoded} == {(9, 42)}


def test_bad_crc_and_garbage_are_malformed_and_the_rest_parses() -> None:
    good = _frames(3)
    bad = bytearray(good[1])
    bad[-1] ^= 0xFF  # break the CRC
    data = good[0] + b"\x00\x01garbage!" + bytes(bad) + good[2]
    out = FrameParser().parse(data) or []
    kinds = ["BAD" if is_malformed(x) else x.get_type() for x in out]
    assert kinds == ["HEARTBEAT", "BAD", "BAD", "HEARTBEAT"]


def test_a_frame_split_across_datagrams_is_reassembled_per_parser() -> None:
    (frame,) = _frames(1)
    p = FrameParser()
    assert not p.parse(frame[:5])
    out = p.parse(frame[5:]) or []
    assert [x.get_type() for x in out] == ["HEARTBEAT"]


def test_unknown_message_id_is_not_malformed() -> None:
    raw = bytearray(_frames(1)[0])
    raw[7:10] = (60000).to_bytes(3, "little")  # an id not in the dialect (CRC unchecked then)
    (msg,) = FrameParser().parse(bytes(raw)) or []
    assert not is_malformed(msg) and msg.get_type().startswith("UNKNOWN_")


def test_names() -> None:
    assert message_id("LOCAL_POSITION_NED") == 32
    assert command_name(400) == "MAV_CMD_COMPONENT_ARM_DISARM"
    assert command_name(65000) == "MAV_CMD_65000"
    assert result_name(mavlink.MAV_RESULT_DENIED) == "MAV_RESULT_DENIED"
    assert result_name(99) == "MAV_RESULT_99"


def test_merge_counters() -> None:
    a, b = (
        LinkCounters(rx_by_type={"X": 2}),
        LinkCounters(tx_dropped=1, rx_by_type={"X": 1, "Y": 2}),
    )
    total = merge_counters([a, b])
    assert total["rx_frames"] == 5 and total["tx_dropped"] == 1
    assert total["rx_by_type"] == {"X": 3, "Y": 2}


def test_fast_path_agrees_with_parse_buffer_frame_by_frame() -> None:
    enc = Encoder(3, 1)
    frames = [
        enc.encode(m.heartbeat(type=2, autopilot=3)),
        enc.encode(m.set_position_target_local_ned(1, time_boot_ms=5, velocity=(1.0, 2.0, 3.0))),
        enc.encode(m.param_set(1, "X", 2.5)),
    ]
    bad = bytearray(frames[0])
    bad[-1] ^= 1
    v1 = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3).pack(
        mavlink.MAVLink(
            None,
            1,
            1,
        ),
        force_mavlink1=True,
    )
    cases = [*frames, bytes(bad), v1, b"".join(frames), frames[0][:7], b"\xfd\x00", b"x" * 20]
    fast, slow = FrameParser(), FrameParser(fast=False)
    for data in cases:
        a, b = fast.parse(data) or [], slow.parse(data) or []
        assert [x.get_type() for x in a] == [x.get_type() for x in b]
        assert [x.get_msgbuf() for x in a if not is_malformed(x)] == [
            x.get_msgbuf() for x in b if not is_malformed(x)
        ]
    # a frame left half-parsed makes the next whole frame take the buffered path, correctly
    p = FrameParser()
    assert not p.parse(frames[0][:7])
    out = p.parse(frames[0][7:]) or []
    assert [x.get_type() for x in out] == ["HEARTBEAT"]
    out = p.parse(frames[1]) or []
    assert [x.get_type() for x in out] == ["SET_POSITION_TARGET_LOCAL_NED"]


def _attributes(msg: object) -> str:
    d = dict(vars(msg))
    d["_header"] = vars(d["_header"])
    return repr(sorted(d.items()))  # repr: NaN fields compare equal


def test_simple_message_fast_decode_is_pymavlinks_decode() -> None:
    """Every message type without arrays or strings, random payloads (trailing zeros
    stripped as a sender would, NaN floats included, compat flags set, sequence numbers):
    the fast decode gives pymavlink's message object attribute for attribute, and a frame with
    a bad CRC is malformed with pymavlink's reason."""
    import random

    from gcs_alliance.link.codec import _SIMPLE, _crc16

    rng = random.Random(11)
    assert {32, 0, 1, 24, 30, 33, 77} <= set(_SIMPLE)  # LPN, HEARTBEAT, SYS_STATUS, ...
    for msg_id, (cls, _unpack, size, _order, extra) in sorted(_SIMPLE.items()):
        for k in range(4):
            payload = bytes(rng.getrandbits(8) for _ in range(size))
            if k == 1:
                payload = payload[: size // 2] + bytes(size - size // 2)
            if k == 2:
                payload = bytes(size)
            plen = len(payload.rstrip(b"\x00")) or 1
            head = bytes([0xFD, plen, 0, k % 2, rng.getrandbits(8), 7, 1,
                          msg_id & 0xFF, (msg_id >> 8) & 0xFF, msg_id >> 16])  # fmt: skip
            frame = head + payload[:plen]
            frame += _crc16(frame[1:] + extra).to_bytes(2, "little")
            (ours,) = FrameParser().parse(frame) or []
            theirs = mavlink.MAVLink(None).decode(bytearray(frame))
            assert type(ours) is cls and _attributes(ours) == _attributes(theirs), cls.msgname
        bad = bytearray(frame)
        bad[-1] ^= 0x5A
        (m_bad,) = FrameParser().parse(bytes(bad)) or []
        assert is_malformed(m_bad) and "invalid MAVLink CRC" in m_bad.reason

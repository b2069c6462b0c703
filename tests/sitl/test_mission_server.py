"""The pure mission server (no sockets): a stored mission is never half-written."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock.missions import MissionServer

PEER = (255, 190)


def msg(m: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    """A message as the parser would hand it over (with the sender's ids)."""
    mav = mavlink.MAVLink(None, *PEER)
    return mavlink.MAVLink(None).parse_buffer(m.pack(mav))[0]


def item(seq: int, z: float) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_mission_item_int_message(
        1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0, 473977420 + seq, 85455940, z, 0
    )


@settings(max_examples=200, deadline=None)
@given(
    count=st.integers(1, 12),
    order=st.lists(st.integers(0, 14), max_size=40),
)
def test_upload_is_all_or_nothing(count: int, order: list[int]) -> None:
    """Items arriving in any order, duplicated or missing: the stored mission stays the old one
    until every item arrived in sequence, then it is exactly the new one."""
    changed: list[int] = []
    server = MissionServer(fault=lambda: None, on_changed=changed.append)
    old = [msg(item(k, 1.0)) for k in range(3)]
    server.handle(msg(mavlink.MAVLink_mission_count_message(1, 1, 3, 0)), 0.0)
    for m in old:
        server.handle(m, 0.0)
    assert [i.z for i in server.missions[0]] == [1.0] * 3
    server.handle(msg(mavlink.MAVLink_mission_count_message(1, 1, count, 0)), 1.0)
    expected = 0
    for seq in order:
        if seq >= count:
            continue
        out = server.handle(msg(item(seq, 2.0)), 1.0)
        if seq == expected:
            expected += 1
        if expected < count:
            assert [i.z for i in server.missions[0]] == [1.0] * 3  # untouched
            assert out and out[0].get_type() == "MISSION_REQUEST_INT" and out[0].seq == expected
        else:
            break
    if expected == count:
        assert [i.seq for i in server.missions[0]] == list(range(count))
        assert all(i.z == 2.0 for i in server.missions[0])
    else:
        assert [i.z for i in server.missions[0]] == [1.0] * 3


def test_resend_then_give_up() -> None:
    server = MissionServer(fault=lambda: None, on_changed=lambda t: None)
    server.handle(msg(mavlink.MAVLink_mission_count_message(1, 1, 2, 0)), 0.0)
    resent = []
    t = 0.0
    for _ in range(30):
        t += 0.6
        resent += server.tick(t)
    assert [m.seq for m in resent] == [0] * 10
    assert server.counters["mission_uploads_abandoned"] == 1
    assert server.missions[0] == []


def test_lost_final_ack_is_repeated() -> None:
    server = MissionServer(fault=lambda: None, on_changed=lambda t: None)
    server.handle(msg(mavlink.MAVLink_mission_count_message(1, 1, 2, 0)), 0.0)
    server.handle(msg(item(0, 1.0)), 0.0)
    assert server.handle(msg(item(1, 1.0)), 0.0)[0].get_type() == "MISSION_ACK"
    again = server.handle(msg(item(1, 1.0)), 0.1)  # the client did not get the ACK
    assert again[0].get_type() == "MISSION_ACK" and again[0].type == 0

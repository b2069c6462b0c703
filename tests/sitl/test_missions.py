"""The vehicle side of the mission protocol over UDP, its faults, and flying a mission."""

from __future__ import annotations

from collections.abc import Sequence

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm

from .conftest import Client
from .test_protocol import ACCEPTED, set_mode, take_off

pytestmark = pytest.mark.network


def item(
    seq: int, lat: int, lon: int, alt: float, command: int = 16, mtype: int = 0
) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_mission_item_int_message(
        2, 1, seq, 6, command, 0, 1, 0.0, 0.0, 0.0, 0.0, lat, lon, alt, mtype
    )


def route(
    swarm: Swarm, points: Sequence[tuple[float, float]], alt: float = 10.0
) -> list[mavlink.MAVLink_message]:
    geo = swarm._ctx.geo
    out = []
    for k, (n, e) in enumerate(points):
        lat, lon, _ = geo.point_to_global(n, e, 0.0)
        out.append(item(k, round(lat * 1e7), round(lon * 1e7), alt))
    return out


def is_request(m: mavlink.MAVLink_message) -> bool:
    """MISSION_REQUEST_INT (PX4) or MISSION_REQUEST (ArduPilot asks with id 40)."""
    return m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST")


async def upload(
    c: Client, items: list[mavlink.MAVLink_message], mtype: int = 0, target: int = 2
) -> int:
    """Answer the vehicle's requests until its MISSION_ACK; returns the ack type."""
    fut = c.expect("", is_request)
    ack = c.expect("MISSION_ACK")
    c.send(mavlink.MAVLink_mission_count_message(target, 1, len(items), mtype))
    while True:
        import asyncio

        async with asyncio.timeout(5):
            done, _ = await asyncio.wait({fut, ack}, return_when=asyncio.FIRST_COMPLETED)
        if ack in done:
            return int(ack.result().type)
        req = fut.result()
        fut = c.expect("", is_request)
        c.send(items[req.seq])


async def download(c: Client, mtype: int = 0) -> list[mavlink.MAVLink_message]:
    count = await c.request(
        mavlink.MAVLink_mission_request_list_message(2, 1, mtype), "MISSION_COUNT"
    )
    got = []
    for k in range(count.count):
        got.append(
            await c.request(
                mavlink.MAVLink_mission_request_int_message(2, 1, k, mtype),
                "MISSION_ITEM_INT",
                lambda m, k=k: bool(m.seq == k),  # type: ignore[misc]
            )
        )
    c.send(mavlink.MAVLink_mission_ack_message(2, 1, 0, mtype))
    return got


FIELDS = (
    "seq",
    "frame",
    "command",
    "current",
    "autocontinue",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "mission_type",
)


async def test_upload_download_clear_set_current(
    swarm: Swarm, client: Client, autopilot: str
) -> None:
    items = route(swarm, [(0, 0), (50, 20), (50, 80), (0, 80)])
    assert await upload(client, items) == 0
    back = await download(client)
    got = [[getattr(m, f) for f in FIELDS] for m in back]
    sent = [[getattr(m, f) for f in FIELDS] for m in items]
    if autopilot == "ardupilot":  # item 0 is the vehicle's home, frame 6 comes back as 3
        assert back[0].frame == 0 and back[0].z == pytest.approx(swarm.vehicle(2).home_global[2])
        got, sent = got[1:], [[*s[:1], 3, *s[2:]] for s in sent[1:]]
    assert got == sent
    fence = [item(k, 473970000 + k * 10000, 85450000, 0.0, command=5001, mtype=1) for k in range(3)]
    assert await upload(client, fence, mtype=1) == 0
    assert len(await download(client, mtype=1)) == 3
    assert len(await download(client, mtype=0)) == 4  # types kept apart
    cur = await client.request(
        mavlink.MAVLink_mission_set_current_message(2, 1, 2),
        "MISSION_CURRENT",
        lambda m: m.seq == 2,
    )
    assert cur.total == 4
    ack = await client.request(mavlink.MAVLink_mission_clear_all_message(2, 1, 0), "MISSION_ACK")
    assert ack.type == 0
    assert await download(client) == []


@pytest.mark.parametrize(
    ("fault", "check"),
    [
        ("nack_item", "nack"),
        ("early_ack", "early"),
        ("wrong_mission_type", "type"),
        ("duplicate_ack", "dup"),
        ("wrong_seq", "seq"),
        ("out_of_range_seq", "range"),
    ],
)
async def test_mission_faults(swarm: Swarm, client: Client, fault: str, check: str) -> None:
    swarm.faults(2).set(mission_fault=fault, mission_fault_seq=1, mission_fault_count=1)
    items = route(swarm, [(0, 0), (10, 0), (20, 0)])
    reqs: list[int] = []
    acks: list[tuple[int, int]] = []
    import asyncio

    def on(m: object) -> bool:
        return True

    fut_ack = client.expect("MISSION_ACK")
    client.send(mavlink.MAVLink_mission_count_message(2, 1, 3, 0))
    for _ in range(6):
        fut_req = client.expect("", is_request)
        async with asyncio.timeout(5):
            done, _ = await asyncio.wait({fut_req, fut_ack}, return_when=asyncio.FIRST_COMPLETED)
        if fut_ack in done:
            a = fut_ack.result()
            acks.append((a.type, a.mission_type))
            break
        r = fut_req.result()
        reqs.append(r.seq)
        if r.seq < len(items):
            client.send(items[r.seq])
        elif check == "range":
            break
    await client.flush(swarm)  # every answer the vehicle sent has arrived (a duplicate ACK too)
    all_acks = [m for m in client.received if m.get_type() == "MISSION_ACK"]
    if check == "nack":
        assert acks == [(1, 0)] and reqs == [0, 1]
    elif check == "early":
        assert acks == [(0, 0)] and reqs == [0, 1]  # accepted before item 2 was asked for
    elif check == "type":
        assert swarm.counters(2)["mission_faults_fired"] == 1
        req_types = [m.mission_type for m in client.received if is_request(m)]
        assert 1 in req_types
    elif check == "dup":
        assert len(all_acks) == 2 and all(a.type == 0 for a in all_acks)
    elif check == "seq":
        assert reqs[:3] == [0, 2, 1]  # asked for 2 instead of 1, then for 1 again
    elif check == "range":
        assert reqs[:2] == [0, 8]


async def test_no_response_fault(swarm: Swarm, client: Client) -> None:
    swarm.faults(2).set(mission_fault="no_response")
    with pytest.raises(TimeoutError):
        await client.request(
            mavlink.MAVLink_mission_request_list_message(2, 1, 0), "MISSION_COUNT", timeout=0.5
        )


async def test_fly_mission_in_auto(swarm: Swarm, client: Client, autopilot: str) -> None:
    pts = [(0, 20), (40, 20), (40, 60)] if autopilot == "ardupilot" else [(40, 20), (40, 60)]
    items = route(swarm, pts, alt=10.0)
    assert await upload(client, items) == 0
    await take_off(swarm, client, autopilot, 10.0)
    auto = "AUTO" if autopilot == "ardupilot" else "MISSION"
    last = len(items) - 1
    reached = client.expect("MISSION_ITEM_REACHED", lambda m: m.seq == last)
    assert await set_mode(client, autopilot, auto) == ACCEPTED
    import asyncio

    async with asyncio.timeout(15):
        await reached
    seqs = [m.seq for m in client.received if m.get_type() == "MISSION_ITEM_REACHED"]
    first = 1 if autopilot == "ardupilot" else 0  # ArduPilot's item 0 is home
    assert seqs == list(range(first, last + 1))
    pos = swarm.true_state().positions[1]
    assert abs(pos[0] - 40) < 3 and abs(pos[1] - 60) < 3 and abs(pos[2] + 10) < 1


async def test_mission_ending_with_land_disarms(
    swarm: Swarm, client: Client, autopilot: str
) -> None:
    pts = [(0, 20), (20, 20)] if autopilot == "ardupilot" else [(20, 20)]
    items = route(swarm, pts, alt=8.0)
    items.append(item(len(items), 0, 0, 0.0, command=21))  # NAV_LAND here
    assert await upload(client, items) == 0
    await take_off(swarm, client, autopilot, 8.0)
    last = len(items) - 1
    reached = client.expect("MISSION_ITEM_REACHED", lambda m: m.seq == last)
    assert await set_mode(client, autopilot, "AUTO" if autopilot == "ardupilot" else "MISSION") == 0
    import asyncio

    async with asyncio.timeout(15):
        await reached
    st = swarm.true_state()
    assert not st.armed[1] and st.positions[1, 2] == 0.0
    assert abs(st.positions[1, 0] - 20) < 2.5

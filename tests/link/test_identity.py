"""Identity and bounds (issue 11 items 4 and 5; CONTRIBUTING.md rule 20), over real UDP on
loopback: a vehicle's frames only from the address that proved it, a forged heartbeat on a
udpin link redirects nothing, sockets bind what the URL names, and floods stay bounded."""

from __future__ import annotations

import asyncio
import os
import random
import socket
from collections.abc import Callable

import numpy as np
import psutil
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.messages import TYPE_MASK_VELOCITY, OutMessage
from gcs_alliance.link.transports import MAX_PEERS
from tests.link.fake_vehicle import FakeVehicle
from tests.link.test_loopback import QUIET, connect


async def _until(cond: Callable[[], bool], timeout: float = 5.0, what: object = "") -> None:
    try:
        async with asyncio.timeout(timeout):
            while not cond():
                await asyncio.sleep(0.01)
    except TimeoutError:
        raise AssertionError(
            f"not within {timeout} s: {what() if callable(what) else what}"
        ) from None


async def test_forged_frames_from_another_port_move_nothing_on_udpout() -> None:
    real = await FakeVehicle.start(3)
    async with asyncio.timeout(20), Network(QUIET) as net:
        await connect(net, real, 3)
        link = net.links[0]
        assert link.local_address is not None
        assert link.local_address[0] == "127.0.0.1"  # a loopback peer: bound to loopback
        real.local_position(3, 1000, 10.0, 20.0, -30.0)
        await _until(lambda: net.fleet.get(3).rx.get("LOCAL_POSITION_NED") is not None)
        forger = await FakeVehicle.start(3, gcs_addr=("127.0.0.1", link.local_address[1]))
        for i in range(50):
            forger.local_position(3, 1100 + i, 310.0, 20.0, -30.0)
        forger.heartbeat(3)
        await _until(lambda: link.counters.rx_impostor >= 51)
        snap = net.fleet.snapshot([3], net.now())
        assert snap.positions[0].tolist() == [10.0, 20.0]  # nothing moved
        assert link.counters.rx_impostor == 51
        assert len(net.impostor_events) == 1  # one event per source
        key = next(iter(net.impostors))
        assert key[0].sysid == 3 and net.impostors[key] == 51
        assert net.counters["impostors"] == {f"0:3 from 127.0.0.1:{forger.port}": 51}
        forger.close()
    real.close()


async def test_a_forged_heartbeat_on_udpin_redirects_no_setpoint() -> None:
    async with asyncio.timeout(20), Network(QUIET) as net:
        link = await net.add_link("udpin:127.0.0.1:0")
        assert link.local_address is not None
        gcs = ("127.0.0.1", link.local_address[1])
        real = await FakeVehicle.start(2, gcs_addr=gcs)
        real.heartbeat(2)
        await net.wait_vehicle(2, timeout=5.0)
        real.local_position(2, 1000, 1.0, 2.0, -3.0)
        await _until(lambda: net.fleet.get(2).rx.get("LOCAL_POSITION_NED") is not None)
        attacker = await FakeVehicle.start(2, gcs_addr=gcs)
        attacker.heartbeat(2)
        attacker.local_position(2, 1100, 500.0, 2.0, -3.0)
        await _until(lambda: link.counters.rx_impostor >= 2)
        values = np.zeros((1, 11))
        values[0, 3] = 1.5
        for _ in range(5):
            net.setpoints.send_batch([2], values, type_mask=TYPE_MASK_VELOCITY)
        await real.wait_for("SET_POSITION_TARGET_LOCAL_NED", count=5)
        await net.send(2, mavlink_heartbeat_out())
        assert attacker.of_type("SET_POSITION_TARGET_LOCAL_NED") == []
        assert net.fleet.snapshot([2], net.now()).positions[0].tolist() == [1.0, 2.0]
        assert link.counters.rx_impostor == 2
        # our heartbeat goes to the proven source only, never to the attacker
        assert link.transport is not None and link.transport.peers == [real_peer(real)]
        real.close()
        attacker.close()


def mavlink_heartbeat_out() -> OutMessage:
    return msgs.heartbeat()


def real_peer(fake: FakeVehicle) -> tuple[str, int]:
    return ("127.0.0.1", fake.port)


@pytest.mark.slow
async def test_floods_stay_bounded_and_every_frame_is_counted() -> None:
    """100,000 fuzzed frames incl. 40,000 distinct unknown ids, and 5,000 one-byte senders on
    udpin: no crash, parsers capped, RSS growth < 10 MB, every frame counted."""
    rng = random.Random(11)
    proc = psutil.Process(os.getpid())
    cfg = NetworkConfig(request_telemetry=False)
    async with asyncio.timeout(280), Network(cfg) as net:
        link = await net.add_link("udpin:127.0.0.1:0")
        assert link.local_address is not None
        gcs = ("127.0.0.1", link.local_address[1])
        fuzzer = await FakeVehicle.start(7, gcs_addr=gcs)
        fuzzer.heartbeat(7)
        await net.wait_vehicle(7, timeout=5.0)
        c = link.counters
        mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
        template = mavlink.MAVLink_attitude_message(0, 0, 0, 0.1, 0, 0, 0).pack(mav)
        n = template[1]

        def counted() -> int:
            return c.rx_unknown + c.rx_by_type.get("ATTITUDE", 0) + c.rx_malformed

        rss0 = proc.memory_info().rss
        base = counted()
        total, batch = 100_000, 100  # a batch fits the socket's receive buffer: no drops
        for i in range(total):
            frame = bytearray(template)
            if i % 5 < 2:  # 40 %: a distinct id not in the dialect, each once
                frame[7:10] = (100_000 + i).to_bytes(3, "little")
            else:  # a fuzzed attitude: random floats (NaN, inf, huge among them)
                frame[10 : 10 + n] = rng.randbytes(n)
            fuzzer.send_raw(bytes(_recrc(frame)))
            if i % batch == batch - 1:
                want = base + i + 1
                await _until(
                    lambda want=want: counted() >= want,  # type: ignore[misc]
                    60,
                    lambda want=want: (want, counted(), c.as_dict()),
                )
        assert counted() - base == total  # every frame counted, exactly once
        assert c.rx_unknown == 40_000
        assert "UNKNOWN_100000" not in c.rx_by_type and len(c.rx_by_type) < 10
        assert len(net._dispatch) < len(mavlink.mavlink_map) + 10
        assert net.fleet.get(7).guard.bad_data > 0  # the non-finite yaws among the fuzz
        # 5000 one-byte senders, each its own source address
        made, bytes0 = c.rx_peers, c.rx_bytes
        for k in range(5000):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.bind(("127.0.0.1", 0))
                s.sendto(b"\xfd", gcs)
            if k % batch == batch - 1:
                want = bytes0 + k + 1
                await _until(lambda want=want: c.rx_bytes >= want, 60, "1-byte")  # type: ignore[misc]
        assert c.rx_bytes - bytes0 == 5000  # every datagram counted
        assert c.rx_peers - made >= 1000  # (the OS may give a closed socket's port again)
        assert c.rx_peers_evicted >= c.rx_peers - MAX_PEERS - 1
        assert len(link.parsers) <= MAX_PEERS
        assert link.transport is not None and len(link.transport.peers) <= MAX_PEERS
        growth = proc.memory_info().rss - rss0
        assert growth < 10 * 2**20, f"RSS grew by {growth / 2**20:.1f} MB"
        assert net.counters["total"]["rx_peers_evicted"] == c.rx_peers_evicted
        fuzzer.close()


def _recrc(frame: bytearray) -> bytearray:
    """A MAVLink 2 frame with its CRC recomputed (over the header after the magic and the
    payload, with the CRC extra of its id if the dialect knows it, else 0)."""
    from pymavlink.generator.mavcrc import x25crc

    n = frame[1]
    msgid = int.from_bytes(frame[7:10], "little")
    crc = x25crc(bytes(frame[1 : 10 + n]))
    extra = mavlink.mavlink_map[msgid].crc_extra if msgid in mavlink.mavlink_map else 0
    crc.accumulate(bytes([extra]))
    frame[10 + n : 12 + n] = crc.crc.to_bytes(2, "little")
    return frame

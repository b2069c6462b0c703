"""Fuzz: 100,000 random and mutated frames at one vehicle's port while it flies.

One frame per datagram, so every datagram's fate is known exactly by its category:

- ``valid``: a well-formed frame (heartbeats, setpoints, wrong-target commands) -> a good frame;
- ``bad_crc``: a valid frame with one payload byte changed -> ``rx_bad_crc`` + 1;
- ``truncated``: a valid frame cut short -> ``rx_truncated`` + 1;
- ``unknown``: a well-formed frame of a message id pymavlink does not know -> ``rx_unknown`` + 1;
- ``random`` bytes and ``mutated`` frames (random bytes changed anywhere): no fixed outcome,
  but every byte is still accounted for:
  ``rx_bytes == rx_good_bytes + rx_bad_bytes + rx_garbage_bytes + rx_truncated_bytes``.

Datagrams go out in batches of 100 and the test yields to the loop until the vehicle has read
them, so the kernel's socket buffer never overflows (all on one event loop, no lost datagrams).
"""

from __future__ import annotations

import asyncio
import random
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm, SwarmConfig
from sitl_mock.codec import crc16

from .conftest import connect
from .test_protocol import ACCEPTED, setpoint, take_off

# 100,000 datagrams are CPU-bound work: beside two CPU-bound processes on two cores (and a
# shared machine's other jobs) it ran past the suite's 300 s default; it counts datagrams, not
# time, so it may take as long as it needs.
pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(1200)]

TOTAL = 100_000
BATCH = 100


def unknown_frame(rng: random.Random, seq: int) -> bytes:
    payload = bytes(rng.randrange(1, 256) for _ in range(rng.randrange(1, 20)))
    msgid = 60_000 + rng.randrange(1000)
    header = struct.pack(
        "<BBBBBBBHB", 253, len(payload), 0, 0, seq, 255, 190, msgid & 0xFFFF, msgid >> 16
    )
    body = header + payload
    return body + struct.pack("<H", crc16(body[1:]))


async def test_fuzz_100k(tmp_path: object) -> None:
    rng = random.Random(1234)
    async with Swarm(SwarmConfig(count=3, speedup=10.0, autopilot="ardupilot")) as swarm:
        c = await connect(swarm, 2)
        try:
            await take_off(swarm, c, "ardupilot", 10.0)
            c.send(setpoint(1.0, 0.0))
            await swarm.wait_sim_time(swarm.sim_time + 5.0, timeout=30)
            gcs = mavlink.MAVLink(None, 255, 190)
            pool = []
            for k in range(64):
                gcs.seq = k
                pool.append(bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(gcs)))
                pool.append(bytes(setpoint(1.0, 0.0).pack(gcs)))
                pool.append(
                    bytes(
                        mavlink.MAVLink_command_long_message(
                            7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0
                        ).pack(gcs)
                    )
                )
            base = swarm.counters(2)
            expect = {"valid": 0, "bad_crc": 0, "truncated": 0, "unknown": 0}
            sent_bytes = 0
            t_start = swarm.sim_time
            x_start = swarm.true_state().positions[1, 0]
            sent = 0
            while sent < TOTAL:
                for _ in range(BATCH):
                    frame = rng.choice(pool)
                    r = rng.random()
                    if r < 0.3:
                        data, kind = frame, "valid"
                    elif r < 0.5:
                        b = bytearray(frame)
                        k = rng.randrange(10, len(b) - 2)
                        b[k] ^= rng.randrange(1, 256)
                        data, kind = bytes(b), "bad_crc"
                    elif r < 0.6:
                        data, kind = frame[: rng.randrange(1, len(frame))], "truncated"
                    elif r < 0.7:
                        data, kind = unknown_frame(rng, sent & 0xFF), "unknown"
                    elif r < 0.85:
                        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
                        kind = "random"
                    else:
                        b = bytearray(frame)
                        for _ in range(rng.randrange(1, 4)):
                            b[rng.randrange(len(b))] = rng.randrange(256)
                        data, kind = bytes(b), "mutated"
                    if kind in expect:
                        expect[kind] += 1
                    c.send_raw(data)
                    sent_bytes += len(data)
                    sent += 1
                c.send(setpoint(1.0, 0.0))  # the vehicle keeps flying on its setpoints
                expect["valid"] += 1
                sent += 1
                sent_bytes += len(setpoint(1.0, 0.0).pack(mavlink.MAVLink(None, 255, 190)))
                async with asyncio.timeout(10):
                    while swarm.counters(2)["rx_datagrams"] - base["rx_datagrams"] < sent:
                        await asyncio.sleep(0)
            assert swarm._task is not None and not swarm._task.done()  # the process lives
            now = swarm.counters(2)
            d = {k: now.get(k, 0) - base.get(k, 0) for k in set(now) | set(base)}
            assert d["rx_datagrams"] == sent
            assert d["rx_bytes"] == sent_bytes
            assert d["rx_bytes"] == (
                d.get("rx_good_bytes", 0)
                + d.get("rx_bad_bytes", 0)
                + d.get("rx_garbage_bytes", 0)
                + d.get("rx_truncated_bytes", 0)
            )
            assert d.get("rx_parser_errors", 0) == 0 and d.get("handler_errors", 0) == 0
            # categories with a known fate: at least that many (random/mutated add some more)
            assert d["rx_frames"] >= expect["valid"] + expect["unknown"]
            assert d["rx_bad_crc"] >= expect["bad_crc"]
            assert d["rx_truncated"] >= expect["truncated"]
            assert d["rx_unknown"] >= expect["unknown"]
            # the vehicle kept flying north at 1 m/s through it all, and still answers
            st = swarm.true_state()
            elapsed = swarm.sim_time - t_start
            assert st.positions[1, 0] - x_start == pytest.approx(elapsed * 1.0, rel=0.05)
            np.testing.assert_allclose(st.velocities[1, :2], [1.0, 0.0], atol=0.05)
            assert not st.armed[2] and st.armed[1]  # wrong-target arm commands were ignored
            assert await c.command(512, 148, target=2) == ACCEPTED
        finally:
            c.close()

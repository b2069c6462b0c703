"""Acceptance of issue 11 (signing): with a key on both ends, the paper mission flies signed
end to end over UDP, unsigned frames injected mid-flight in both directions (to the ground
station's socket and to a vehicle's) are refused and counted, and the key is nowhere in what
the run printed, logged or wrote."""

from __future__ import annotations

import asyncio
import logging
import socket
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link.signing import SigningKey
from gcs_alliance.link.tlog import read_records
from tests.e2e.conftest import fly_on_swarm, paper

pytestmark = [pytest.mark.network, pytest.mark.slow]

KEY = SigningKey(bytes.fromhex("5a" * 16 + "c3" * 16))
INJECTED = 20


def test_the_paper_mission_flies_signed_and_unsigned_frames_are_refused_both_ways(
    tmp_path: Path, capfd: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.DEBUG, logger="gcs_alliance")
    caplog.set_level(logging.DEBUG, logger="sitl_mock")
    injected: list[int] = []
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    attacker.bind(("127.0.0.1", 0))
    unsigned = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    forged_gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)

    def inject(swarm: Any, event: Any) -> None:
        if injected:
            return
        v = swarm.vehicle(1)
        port = swarm.ports[1]
        gcs = list(swarm._udp_of[v.index].clients)  # the ground station's address(es)
        lpn = mavlink.MAVLink_local_position_ned_message(1, 500.0, 500.0, -5.0, 0, 0, 0)
        land = mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0
        )
        for _ in range(INJECTED):
            for addr in gcs:
                attacker.sendto(bytes(lpn.pack(unsigned)), addr)
            attacker.sendto(bytes(land.pack(forged_gcs)), ("127.0.0.1", port))
        injected.append(len(gcs))

    out = tmp_path / "run"
    result, swarm = asyncio.run(fly_on_swarm(paper(), out, on_event=inject, signing_key=KEY))
    attacker.close()
    s = result.summary
    assert injected and injected[0] >= 1
    assert result.completed and s["mission_completed"], s.get("failure")
    assert s["alliance_count_sequence"] == [1, 2, 1]
    g = s["gcs"]
    assert g["signing"] is True
    assert g["rx_unsigned"] >= INJECTED * injected[0]  # every injected frame refused
    assert g["rx_bad_signature"] == 0 and g["rx_replayed"] == 0
    c1 = swarm.counters(1)
    assert c1["rx_unsigned"] >= INJECTED  # the forged LAND refused (and never obeyed)
    assert c1["rx_bad_signature"] == 0
    for k in swarm.keys:
        assert swarm.counters(k)["setpoints_accepted"] > 0
    # every frame in the tlog, both directions, is signed
    frames = [f for _, f in read_records(out / "flight.tlog")]
    assert frames and all(f[0] == 0xFD and f[2] & 1 for f in frames)
    # the key is in no output, log record, event, summary or tlog
    secret = KEY.secret
    printed = capfd.readouterr()
    texts = [printed.out, printed.err, caplog.text]
    texts += [p.read_text() for p in out.iterdir() if p.suffix in (".json", ".jsonl", ".csv")]
    for t in texts:
        assert secret.hex() not in t.lower() and secret.hex().upper() not in t
    for p in out.iterdir():
        assert secret not in p.read_bytes()

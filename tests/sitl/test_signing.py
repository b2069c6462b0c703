"""The mock with a signing key, over loopback UDP: its frames are signed (checked by pymavlink),
unsigned and badly signed commands and setpoints are refused and counted, SETUP_SIGNING sets
the key."""

from __future__ import annotations

import asyncio
import time
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm, SwarmConfig
from sitl_mock.signing import VehicleSigning, load_key_file, timestamp_at
from tests.sitl.conftest import Client, connect, until

pytestmark = pytest.mark.network

KEY = bytes(range(32))
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def signed_by(client: Client, key: bytes) -> None:
    """The client signs with pymavlink from now on, and checks what it receives."""
    client.mav.signing.secret_key = key
    client.mav.signing.sign_outgoing = True
    client.mav.signing.link_id = 1
    client.mav.signing.timestamp = timestamp_at(time.time())
    client.parser.signing.secret_key = key


def arm(mav: Any) -> bytes:
    return bytes(mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav))


def test_the_mocks_signature_is_pymavlinks() -> None:
    s = VehicleSigning(KEY, link_id=0, wall=lambda: 1_765_000_000.0)
    plain = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = mavlink.MAVLink_heartbeat_message(2, 3, 81, 4, 4, 3)
    ours = s.sign(bytes(hb.pack(plain)))
    ref = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ref.signing.secret_key, ref.signing.sign_outgoing = KEY, True
    ref.signing.timestamp = s.timestamp
    assert ours == bytes(hb.pack(ref))


def test_key_file_hex_or_raw_and_errors_never_show_it(tmp_path: Any) -> None:
    (tmp_path / "raw").write_bytes(KEY)
    (tmp_path / "hex").write_text(KEY.hex() + "\n")
    assert load_key_file(str(tmp_path / "raw")) == KEY == load_key_file(str(tmp_path / "hex"))
    (tmp_path / "bad").write_text(KEY.hex()[:-2])
    with pytest.raises(ValueError) as e:
        load_key_file(str(tmp_path / "bad"))
    assert KEY.hex()[:20] not in str(e.value)
    assert KEY.hex() not in repr(SwarmConfig(signing_key=KEY))


async def test_with_a_key_unsigned_commands_are_refused_and_signed_ones_obeyed() -> None:
    cfg = SwarmConfig(count=1, speedup=20.0, signing_key=KEY)
    async with Swarm(cfg) as swarm:
        # its unsigned HEARTBEAT (and stream requests: none asked) is refused; ours are signed
        client = await connect(swarm, 1, ask_streams=False)
        await until(swarm, lambda: swarm.vehicle(1).ready)
        signed_by(client, KEY)
        hb = await client.wait("HEARTBEAT")
        assert client.parser.signing.goodsig_count >= 1 and hb._signed
        unsigned = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        wrong = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        wrong.signing.secret_key = bytes(32 * [7])
        wrong.signing.sign_outgoing = True
        wrong.signing.timestamp = timestamp_at(time.time())
        setpoint = mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0x0DC7, 0, 0, 0, 5.0, 0, 0, 0, 0, 0, 0, 0
        )
        for _ in range(3):
            client.send_raw(arm(unsigned))
            client.send_raw(arm(wrong))
            client.send_raw(bytes(setpoint.pack(unsigned)))
        c = swarm.counters
        await until(swarm, lambda: c(1)["rx_unsigned"] >= 7 and c(1)["rx_bad_signature"] >= 3)
        assert not swarm.vehicle(1).armed
        assert c(1)["commands"] == 0 and c(1)["setpoints_accepted"] == 0
        client.send(mavlink.MAVLink_set_mode_message(1, 1, 4))  # GUIDED, signed
        assert await client.command(ARM, 1, target=1) == mavlink.MAV_RESULT_ACCEPTED
        assert swarm.vehicle(1).armed
        assert client.parser.signing.badsig_count == 0
        client.close()


async def test_setup_signing_sets_the_key_and_then_unsigned_frames_are_refused() -> None:
    async with Swarm(SwarmConfig(count=1, speedup=20.0)) as swarm:
        client = await connect(swarm, 1)
        assert swarm.vehicle(1).signing is None
        client.send(
            mavlink.MAVLink_setup_signing_message(1, 1, list(KEY), timestamp_at(time.time()))
        )
        await until(swarm, lambda: swarm.vehicle(1).signing is not None)
        client.heartbeat()  # unsigned now
        await until(swarm, lambda: swarm.counters(1)["rx_unsigned"] >= 1)
        signed_by(client, KEY)
        await client.wait("HEARTBEAT", lambda m: m._signed)
        client.close()


async def test_gcs_alliance_signing_setup_provisions_the_mock(
    tmp_path: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    import argparse

    from gcs_alliance.cli.signing import run_setup

    keyfile = tmp_path / "key"
    keyfile.write_text(KEY.hex())
    async with Swarm(SwarmConfig(count=2, speedup=20.0, shared_port=False)) as swarm:
        urls = [swarm.urls(k)["pymavlink"] for k in swarm.keys]
        args = argparse.Namespace(
            urls=urls, signing_key_file=keyfile, wait=1.5, gcs_sysid=255, gcs_compid=190
        )
        async with asyncio.timeout(30):
            code = await run_setup(args)
        assert code == 0
        assert all(swarm.vehicle(k).signing is not None for k in swarm.keys)
    out = capsys.readouterr()
    assert "answer signed" in out.out and KEY.hex() not in out.out + out.err


async def test_status_with_the_key_sees_a_signed_mock_and_shows_the_refusals(
    tmp_path: Any,
) -> None:
    import io

    from gcs_alliance.cli.main import build_parser
    from gcs_alliance.cli.status import run_status

    keyfile = tmp_path / "key"
    keyfile.write_bytes(KEY)
    async with Swarm(SwarmConfig(count=1, speedup=20.0, signing_key=KEY)) as swarm:
        url = swarm.urls(1)["pymavlink"]
        argv = ["status", url, "--once", "--wait", "1.5", "--signing-key-file", str(keyfile)]
        out = io.StringIO()
        async with asyncio.timeout(30):
            code = await run_status(build_parser("status").parse_args(argv), out)
    assert code == 0
    text = out.getvalue()
    assert "1 vehicle(s)" in text and "signing on: refused 0 unsigned" in text
    assert KEY.hex() not in text


def test_the_mocks_fast_path_decodes_a_signed_frame_as_parse_buffer() -> None:
    from collections import Counter

    from sitl_mock.codec import FrameParser

    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.signing.secret_key, mav.signing.sign_outgoing = KEY, True
    mav.signing.timestamp = timestamp_at(time.time())
    sp = mavlink.MAVLink_set_position_target_local_ned_message(
        7, 1, 1, 1, 0x0DC7, 0, 0, 0, 5.0, 1.0, 0, 0, 0, 0, 0, 0
    )
    frame = bytes(sp.pack(mav))
    fast = FrameParser(Counter()).feed_datagram(frame)[0]
    slow = FrameParser(Counter())._parse(frame)[0]
    assert fast.to_dict() == slow.to_dict() and fast._msgbuf == slow._msgbuf
    assert fast._payload == slow._payload and fast._crc == slow._crc
    assert VehicleSigning(KEY).verdict(fast) is None

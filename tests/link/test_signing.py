"""MAVLink 2 signing: our signer and verifier against pymavlink's ``MAVLink.signing``, the key's
sources and secrecy, and the Network over loopback with signing on."""

from __future__ import annotations

import asyncio
import socket
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.errors import UsageError
from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.codec import Encoder, FrameParser, pack_setpoints
from gcs_alliance.link.signing import (
    BAD_SIGNATURE,
    KEY_ENV,
    OK,
    REPLAYED,
    UNSIGNED,
    Signer,
    SigningKey,
    Verifier,
    load_key,
    timestamp_at,
)
from tests.link.fake_vehicle import FakeVehicle

KEY = SigningKey(bytes(range(32)))
OTHER = SigningKey(bytes(range(1, 33)))
T0 = 1_765_000_000.0  # a Unix time in 2025


def pymavlink_signed(key: SigningKey, link_id: int, timestamp: int, sysid: int = 1) -> Any:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    mav.signing.secret_key = key.secret
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    return mav


def pymavlink_checker(key: SigningKey) -> Any:
    mav = mavlink.MAVLink(None)
    mav.signing.secret_key = key.secret
    mav.robust_parsing = False
    return mav


def heartbeat() -> Any:
    return mavlink.MAVLink_heartbeat_message(2, 3, 81, 4, 4, 3)


def test_our_signature_is_pymavlinks_byte_for_byte() -> None:
    wall = [T0]
    signer = Signer(KEY, 7, wall=lambda: wall[0])
    enc = Encoder(1, 1)
    for msg in (
        heartbeat(),
        mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
    ):
        ours = signer.sign(
            enc.encode(msgs.OutMessage(msg.msgname, tuple(msg.to_dict().items())[1:]))
        )
        ref = pymavlink_signed(KEY, 7, signer.timestamp)
        ref.seq = ours[4]
        theirs = bytes(msg.pack(ref))
        assert ours == theirs
    assert signer.timestamp == timestamp_at(T0) + 1  # the same wall time: +1 per frame


def test_pymavlinks_signed_frames_pass_our_verifier_and_ours_pass_pymavlinks() -> None:
    ts = timestamp_at(T0)
    frame = bytes(heartbeat().pack(pymavlink_signed(KEY, 3, ts)))
    v = Verifier(KEY, wall=lambda: T0)
    assert v.check(frame) == OK
    assert v.check(frame) == REPLAYED  # the same timestamp again
    assert Verifier(OTHER, wall=lambda: T0).check(frame) == BAD_SIGNATURE
    unsigned = bytes(heartbeat().pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1)))
    assert v.check(unsigned) == UNSIGNED
    tampered = bytearray(frame)
    tampered[12] ^= 1
    assert v.check(bytes(tampered)) == BAD_SIGNATURE
    ours = Signer(KEY, 3, wall=lambda: T0 + 1).sign(unsigned)
    checker = pymavlink_checker(KEY)
    m = checker.decode(bytearray(ours))
    assert m.get_type() == "HEARTBEAT" and m._signed and m._link_id == 3


def test_the_batch_setpoints_signed_are_pymavlinks() -> None:
    signer = Signer(KEY, 0, wall=lambda: T0)
    values = np.arange(22, dtype=float).reshape(2, 11)
    frames = pack_setpoints([5, 6], (255, 190), [1, 2], [1, 1], 1234, values, 0x0C00, 1, 1)
    signed = [signer.sign_flagged(f) for f in frames if f is not None]
    for i, fr in enumerate(signed):
        ref = pymavlink_signed(KEY, 0, timestamp_at(T0) + i, sysid=255)
        ref.srcComponent = 190
        ref.seq = 5 + i
        v = values[i].astype(np.float32).tolist()
        msg = mavlink.MAVLink_set_position_target_local_ned_message(1234, i + 1, 1, 1, 0x0C00, *v)
        assert fr == bytes(msg.pack(ref))


def test_a_new_stream_far_behind_our_clock_is_refused_and_a_window_allows_reordering() -> None:
    old = bytes(heartbeat().pack(pymavlink_signed(KEY, 0, timestamp_at(T0 - 120))))
    assert Verifier(KEY, wall=lambda: T0).check(old) == REPLAYED
    v = Verifier(KEY, wall=lambda: T0, window=10)
    later = bytes(heartbeat().pack(pymavlink_signed(KEY, 0, timestamp_at(T0) + 5)))
    earlier = bytes(heartbeat().pack(pymavlink_signed(KEY, 0, timestamp_at(T0))))
    assert v.check(later) == OK
    assert v.check(earlier) == OK  # 5 units late, inside the window
    assert v.check(later) == REPLAYED


def test_the_fast_parser_decodes_signed_frames_as_pymavlink() -> None:
    frame = bytes(
        mavlink.MAVLink_local_position_ned_message(10, 1.0, 2.0, 3.0, 0.5, 0.0, 0.0).pack(
            pymavlink_signed(KEY, 1, timestamp_at(T0))
        )
    )
    ours = FrameParser().parse(frame)
    theirs = FrameParser(fast=False).parse(frame)
    assert ours is not None and theirs is not None
    a, b = ours[0], theirs[0]
    assert a.to_dict() == b.to_dict() and a._msgbuf == b._msgbuf and a._crc == b._crc
    assert a._payload == b._payload


def test_keys_from_file_hex_raw_and_env_never_show_themselves(tmp_path: Path) -> None:
    hexfile = tmp_path / "k.hex"
    hexfile.write_text(KEY.secret.hex() + "\n")
    raw = tmp_path / "k.bin"
    raw.write_bytes(KEY.secret)
    assert SigningKey.from_file(hexfile) == KEY == SigningKey.from_file(raw)
    assert load_key(environ={KEY_ENV: KEY.secret.hex()}) == KEY
    assert load_key(environ={}) is None
    assert load_key(env="MY_KEY", environ={"MY_KEY": "0x" + KEY.secret.hex()}) == KEY
    assert KEY.secret.hex() not in repr(KEY) + str(KEY) + repr(NetworkConfig(signing_key=KEY))
    bad = tmp_path / "bad"
    secretish = "zz" + KEY.secret.hex()[2:]
    bad.write_text(secretish)
    with pytest.raises(UsageError) as e:
        SigningKey.from_file(bad)
    assert secretish not in str(e.value) and "not a hex signing key" in str(e.value)
    with pytest.raises(UsageError, match="32 bytes"):
        load_key(environ={KEY_ENV: "abcd"})
    with pytest.raises(UsageError, match="is not set"):
        load_key(env="NOPE", environ={})


async def test_signed_link_over_udp_refuses_unsigned_and_badly_signed_frames() -> None:
    """Signing on: the fake vehicle signs with pymavlink; our frames pass pymavlink's check;
    unsigned, badly signed and replayed frames sent to our socket are refused and counted."""
    fake = await FakeVehicle.start(1)
    fake._parser.signing.secret_key = KEY.secret  # pymavlink checks what we send
    sys1 = fake.systems[1].mav
    sys1.signing.secret_key = KEY.secret
    sys1.signing.sign_outgoing = True
    sys1.signing.link_id = 9
    sys1.signing.timestamp = timestamp_at(time.time())
    cfg = NetworkConfig(request_telemetry=False, signing_key=KEY)
    async with asyncio.timeout(15), Network(cfg) as net:
        link = await net.add_link(fake.url)
        await fake.wait_for("HEARTBEAT")
        fake.heartbeat(1)
        await net.wait_vehicle(1, timeout=5.0)
        net.setpoints.send_batch([1], np.zeros((1, 11)), type_mask=msgs.TYPE_MASK_VELOCITY)
        await fake.wait_for("SET_POSITION_TARGET_LOCAL_NED")
        # what the fake received passed pymavlink's signature check
        assert fake._parser.signing.goodsig_count >= 2
        assert fake._parser.signing.badsig_count == 0
        assert all(m._signed for m in fake.received)
        # an attacker's frames straight to our socket
        local = link.local_address
        assert local is not None
        attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        attacker.bind(("127.0.0.1", 0))
        unsigned = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        wrong = pymavlink_signed(OTHER, 9, sys1.signing.timestamp + 10)
        lpn = mavlink.MAVLink_local_position_ned_message(1, 300.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        replay = fake.local_position(1, 5, 1.0, 2.0, 3.0)
        for _ in range(5):
            attacker.sendto(bytes(lpn.pack(unsigned)), local)
            attacker.sendto(bytes(lpn.pack(wrong)), local)
            attacker.sendto(replay, local)
        c = link.counters
        while not (c.rx_unsigned >= 5 and c.rx_bad_signature >= 5 and c.rx_replayed >= 5):
            await asyncio.sleep(0.01)
        attacker.close()
        assert (c.rx_unsigned, c.rx_bad_signature, c.rx_replayed) == (5, 5, 5)
        state = net.fleet.get(1).state_ned()
        assert state is not None and state[:2] == (1.0, 2.0)  # the forged 300 m never landed
        totals = net.counters["total"]
        assert totals["rx_unsigned"] == 5 and totals["rx_bad_signature"] == 5
    fake.close()


def test_the_mission_file_names_the_key_by_file_or_env_never_the_key(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import argparse

    from gcs_alliance.cli.run import signing_key
    from gcs_alliance.errors import MissionFileError
    from gcs_alliance.mission import load_mission

    paper = (Path(__file__).parents[2] / "configs" / "paper_drones2022.yaml").read_text()
    (tmp_path / "keys").mkdir()
    (tmp_path / "keys" / "m.key").write_bytes(KEY.secret)

    def mission(section: str) -> tuple[Any, argparse.Namespace]:
        path = tmp_path / "m.yaml"
        path.write_text(paper + "\n" + section)
        return load_mission(path), argparse.Namespace(mission=str(path), signing_key_file=None)

    monkeypatch.delenv(KEY_ENV, raising=False)
    m, args = mission("signing:\n  key_file: keys/m.key\n")
    assert signing_key(args, m) == KEY  # relative to the mission file
    monkeypatch.setenv("MISSION_KEY", OTHER.secret.hex())
    m, args = mission("signing:\n  key_env: MISSION_KEY\n")
    assert signing_key(args, m) == OTHER
    args.signing_key_file = tmp_path / "keys" / "m.key"
    assert signing_key(args, m) == KEY  # the command line wins
    m, args = mission("")
    assert signing_key(args, m) is None
    monkeypatch.delenv("MISSION_KEY")
    m, args = mission("signing:\n  key_env: MISSION_KEY\n")
    with pytest.raises(UsageError, match="MISSION_KEY is not set"):
        signing_key(args, m)
    with pytest.raises(MissionFileError):
        mission("signing:\n  key_file: a\n  key_env: B\n")
    with pytest.raises(MissionFileError) as e:
        mission(f"signing:\n  key: {KEY.secret.hex()}\n")
    assert KEY.secret.hex() not in str(e.value)  # a key pasted in the file is not echoed

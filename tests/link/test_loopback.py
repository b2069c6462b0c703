"""The Network over real loopback sockets against a tiny pymavlink fake vehicle."""

from __future__ import annotations

import asyncio
import os
import socket
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.errors import CommandError, FleetError, LinkError
from gcs_alliance.fleet import VehicleKey
from gcs_alliance.link import HealthChange, Network, NetworkConfig
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.codec import Encoder
from tests.link.fake_vehicle import FakeVehicle

pytestmark = pytest.mark.network

ARM, TAKEOFF, LAND, SET_MODE, SET_MESSAGE_INTERVAL = (
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
    mavlink.MAV_CMD_NAV_TAKEOFF,
    mavlink.MAV_CMD_NAV_LAND,
    mavlink.MAV_CMD_DO_SET_MODE,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
)
QUIET = NetworkConfig(request_telemetry=False, command_timeout_s=0.1, mode_timeout_s=1.0)


async def connect(net: Network, fake: FakeVehicle, *sysids: int) -> None:
    """udpout to the fake; our first heartbeat tells it where we are; it answers with its own."""
    await net.add_link(fake.url)
    await fake.wait_for("HEARTBEAT")
    for s in sysids:
        fake.heartbeat(s)
    await net.wait_vehicles(sysids, timeout=2.0)


async def test_discovery_of_several_sysids_on_one_link_and_fleet_arrays() -> None:
    fake = await FakeVehicle.start(1, 2, 3)
    async with asyncio.timeout(10), Network(QUIET) as net:
        await connect(net, fake, 1, 2, 3)
        assert sorted(net.fleet.keys()) == [VehicleKey(0, s) for s in (1, 2, 3)]
        got = net.expecting("LOCAL_POSITION_NED", ref=3)
        for s in (1, 2, 3):
            fake.local_position(s, 1000 * s, 10.0 * s, -5.0 * s, -50.0, 12.5, 0.0, -0.5)
        await got.wait(2.0)
        a = net.fleet.snapshot([1, 2, 3], net.now())
        np.testing.assert_allclose(a.positions, [[10, -5], [20, -10], [30, -15]])
        np.testing.assert_allclose(a.velocities, [[12.5, 0]] * 3)
        np.testing.assert_allclose(-a.down, [50.0] * 3)
        np.testing.assert_allclose(a.vehicle_time, [1.0, 2.0, 3.0])
        assert a.fresh.all() and a.alive.all() and not a.armed.any()
        assert net.counters["total"]["rx_by_type"]["LOCAL_POSITION_NED"] == 3
    fake.close()


async def test_our_heartbeat_identity_and_rate_is_every_link() -> None:
    fake_a, fake_b = await FakeVehicle.start(1), await FakeVehicle.start(2)
    cfg = NetworkConfig(gcs_sysid=200, gcs_compid=191, heartbeat_hz=50.0, request_telemetry=False)
    async with asyncio.timeout(10), Network(cfg) as net:
        await net.add_link(fake_a.url)
        await net.add_link(fake_b.url)
        hbs = (await fake_a.wait_for("HEARTBEAT", 5))[:5] + (await fake_b.wait_for("HEARTBEAT", 5))[
            :5
        ]
    assert {(h.get_srcSystem(), h.get_srcComponent(), h.type, h.autopilot) for h in hbs} == {
        (200, 191, 6, 8)
    }
    fake_a.close()
    fake_b.close()


async def test_listening_link_answers_each_peer_and_refuses_a_moved_vehicle() -> None:
    async with asyncio.timeout(10), Network(QUIET) as net:
        link = await net.add_link("udpin:127.0.0.1:0")
        assert link.local_address is not None
        gcs = ("127.0.0.1", link.local_address[1])
        one = await FakeVehicle.start(1, gcs_addr=gcs)
        two = await FakeVehicle.start(2, gcs_addr=gcs)
        one.heartbeat(1)
        two.heartbeat(2)
        await net.wait_vehicles([1, 2], timeout=2.0)
        assert await net.commands.command(1, ARM, 1.0) == 0
        assert await net.commands.command(2, ARM, 1.0) == 0
        assert len(one.of_type("COMMAND_LONG")) == 1 and len(two.of_type("COMMAND_LONG")) == 1
        assert len(link.parsers) == 2  # one parser per peer address
        # a heartbeat for vehicle 1 from another port while vehicle 1 is alive: an impostor
        # (rule 20), counted; commands still go to the real vehicle
        moved = await FakeVehicle.start(1, gcs_addr=gcs)
        moved.heartbeat(1)
        async with asyncio.timeout(2.0):
            while link.counters.rx_impostor < 1:
                await asyncio.sleep(0.01)
        assert await net.commands.command(1, ARM, 0.0) == 0
        assert len(moved.of_type("COMMAND_LONG")) == 0 and len(one.of_type("COMMAND_LONG")) == 2
        assert len(net.impostor_events) == 1 and net.impostor_events[0].key.sysid == 1
        for f in (one, two, moved):
            f.close()


async def test_arm_mode_takeoff_and_refusal_over_udp() -> None:
    fake = await FakeVehicle.start(4)
    async with asyncio.timeout(10), Network(QUIET) as net:
        await connect(net, fake, 4)
        await net.commands.arm(4)
        await net.commands.set_mode(4, "GUIDED")
        v = net.fleet.get(4)
        assert (v.armed, v.mode) == (True, "GUIDED")
        assert await net.commands.set_role_mode() == {VehicleKey(0, 4): "OK"}
        assert v.mode == "BRAKE"
        await net.commands.set_mode(4, "GUIDED")
        assert await net.commands.takeoff(4, 25.0) == 0
        takeoff = fake.of_type("COMMAND_LONG")[-1]
        assert (takeoff.command, takeoff.param7) == (TAKEOFF, 25.0)
        fake.results[ARM] = [mavlink.MAV_RESULT_DENIED]
        with pytest.raises(CommandError) as info:
            await net.commands.arm(4, arm=False)
        assert (
            str(info.value) == "vehicle 4: MAV_CMD_COMPONENT_ARM_DISARM refused: MAV_RESULT_DENIED"
        )
    fake.close()


async def test_px4_personality_mode_numbers() -> None:
    fake = await FakeVehicle.start(5, autopilot=mavlink.MAV_AUTOPILOT_PX4)
    async with asyncio.timeout(10), Network(QUIET) as net:
        await connect(net, fake, 5)
        await net.commands.set_mode(5, "OFFBOARD")
        cmd = fake.of_type("COMMAND_LONG")[-1]
        assert (cmd.command, cmd.param1, cmd.param2, cmd.param3) == (SET_MODE, 1.0, 6.0, 0.0)
        assert net.fleet.get(5).custom_mode == 0x00060000
        await net.commands.set_mode(5, "HOLD")
        assert net.fleet.get(5).mode == "HOLD"
        await net.commands.takeoff(5, 30.0)
        assert np.isnan(fake.of_type("COMMAND_LONG")[-1].param7)  # PX4: MIS_TAKEOFF_ALT
        seen = net.expecting("GLOBAL_POSITION_INT")
        fake.send(5, mavlink.MAVLink_global_position_int_message(0, 0, 0, 488_000, 0, 0, 0, 0, 0))
        await seen.wait(2.0)
        await net.commands.takeoff(5, 30.0)
        assert fake.of_type("COMMAND_LONG")[-1].param7 == 518.0  # PX4: AMSL
        fake.results[SET_MODE] = [mavlink.MAV_RESULT_DENIED]
        assert await net.commands.set_role_mode([5], "guided") == {
            VehicleKey(0, 5): "vehicle 5: MAV_CMD_DO_SET_MODE refused: MAV_RESULT_DENIED"
        }
    fake.close()


async def test_telemetry_intervals_requested_on_discovery() -> None:
    fake = await FakeVehicle.start(1)
    cfg = NetworkConfig(
        telemetry_hz=(("LOCAL_POSITION_NED", 10.0), ("ATTITUDE", 5.0), ("SYS_STATUS", 1.0))
    )
    async with asyncio.timeout(10), Network(cfg) as net:
        await connect(net, fake, 1)
        cmds = await fake.wait_for("COMMAND_LONG", 3)
        got = sorted((int(c.param1), c.param2) for c in cmds if c.command == SET_MESSAGE_INTERVAL)
        assert got == [(1, 1e6), (30, 200000.0), (32, 100000.0)]
        got_rates = await net.commands.request_telemetry(1, [("GPS_RAW_INT", 2.0)])
        assert got_rates == {"GPS_RAW_INT": "ACCEPTED"}
        fake.results[SET_MESSAGE_INTERVAL] = [mavlink.MAV_RESULT_UNSUPPORTED]
        assert await net.commands.request_telemetry(1, [("HOME_POSITION", 1.0)]) == {
            "HOME_POSITION": "MAV_RESULT_UNSUPPORTED"
        }
        assert net.commands.stats["telemetry_requests_failed"] == 1
    fake.close()


async def test_setpoints_are_a_superseded_stream() -> None:
    fake = await FakeVehicle.start(1)
    async with asyncio.timeout(10), Network(QUIET) as net:
        await connect(net, fake, 1)
        link = net.links[0]
        sent: list[str] = []
        net.on_sent(lambda m, lk: sent.append(m.name))
        for i in range(5):  # no await in between: the writer only sees the last one
            net.setpoints.send(1, velocity=(float(i), 0.0, 0.0), acceleration=(0.0, 0.0, 0.0))
        (sp,) = await fake.wait_for("SET_POSITION_TARGET_LOCAL_NED")
        assert (sp.vx, sp.type_mask, sp.target_system, sp.coordinate_frame) == (4.0, 0x0C07, 1, 1)
        assert link.counters.tx_dropped == 4
        assert link.counters.tx_by_type["SET_POSITION_TARGET_LOCAL_NED"] == 1
        net.setpoints.send(1, velocity=(9.0, 0.0, 0.0))
        sps = await fake.wait_for("SET_POSITION_TARGET_LOCAL_NED", 2)
        assert sps[-1].vx == 9.0 and link.counters.tx_dropped == 4
        assert sent.count("SET_POSITION_TARGET_LOCAL_NED") == 2
    fake.close()


async def test_malformed_and_unrouted_frames_are_counted() -> None:
    fake = await FakeVehicle.start(1, 9)
    async with asyncio.timeout(10), Network(QUIET) as net:
        await connect(net, fake, 1)
        good = Encoder(1, 1).encode(msgs.heartbeat(type=2, autopilot=3))
        bad = bytearray(good)
        bad[-2] ^= 0x55
        fake.send_raw(b"\xff\x00garbage")
        fake.send_raw(bytes(bad))
        fake.local_position(9, 0, 0, 0, 0)  # sysid 9 never sent a heartbeat: unrouted
        done = net.expecting("LOCAL_POSITION_NED")
        await done.wait(2.0)
        c = net.counters["total"]
        assert c["rx_malformed"] == 2 and c["rx_unrouted"] == 1
        assert 9 not in net.fleet
    fake.close()


async def test_expect_and_request_for_protocol_clients() -> None:
    fake = await FakeVehicle.start(1)
    asked: list[Any] = []

    def param_server(f: FakeVehicle, m: Any) -> None:
        asked.append(m)
        if len(asked) >= 2:  # ignore the first request: the client must resend
            f.send(1, mavlink.MAVLink_param_value_message(m.param_id.encode(), 3.0, 9, 10, 0))

    fake.hooks["PARAM_REQUEST_READ"] = param_server
    async with asyncio.timeout(10), Network(QUIET) as net:
        await connect(net, fake, 1)
        reply = await net.request(
            1,
            msgs.param_request_read(1, "SYSID_THISMAV"),
            "PARAM_VALUE",
            lambda m: m.param_id == "SYSID_THISMAV",
            timeout=0.1,
            attempts=3,
        )
        assert reply.param_value == 3.0 and len(asked) == 2
        with pytest.raises(TimeoutError):
            await net.expect("MISSION_ACK", ref=1, timeout=0.05, send=msgs.mission_count(1, 0))
        (count,) = await fake.wait_for("MISSION_COUNT")  # sent, though never answered
        assert count.count == 0
        seen: list[int] = []
        off = net.on_message("PARAM_VALUE", lambda m, link: seen.append(link.id))
        await net.request(1, msgs.param_request_read(1, "X"), "PARAM_VALUE", timeout=0.5)
        off()
        assert seen == [0]
        fake.hooks.clear()
        with pytest.raises(TimeoutError, match=r"no PARAM_VALUE from vehicle 1 after 2 x 0\.05 s"):
            await net.request(
                1, msgs.param_request_read(1, "X"), "PARAM_VALUE", timeout=0.05, attempts=2
            )
    fake.close()


async def test_a_raising_subscriber_is_counted_and_the_link_lives() -> None:
    fake = await FakeVehicle.start(1)
    async with asyncio.timeout(10), Network(QUIET) as net:
        await connect(net, fake, 1)

        def boom(m: Any, link: Any) -> None:
            raise RuntimeError("subscriber bug")

        net.on_message("ATTITUDE", boom)
        after = net.expecting("LOCAL_POSITION_NED")
        fake.send(1, mavlink.MAVLink_attitude_message(0, 0, 0, 0, 0, 0, 0))
        fake.local_position(1, 5, 1, 1, 1)
        await after.wait(2.0)
        assert net.counters["total"]["handler_errors"] == 1
        assert net.fleet.get(1).message("ATTITUDE") is not None
    fake.close()


async def test_health_transitions_are_reported() -> None:
    fake = await FakeVehicle.start(1)
    cfg = NetworkConfig(
        request_telemetry=False, stale_after_s=0.2, lost_after_s=0.4, health_interval_s=0.02
    )
    changes: list[HealthChange] = []
    lost = asyncio.Event()

    def on_change(c: HealthChange) -> None:
        changes.append(c)
        if c.event == "lost":
            lost.set()

    async with asyncio.timeout(10), Network(cfg) as net:
        net.on_health_change(on_change)
        await connect(net, fake, 1)
        fake.local_position(1, 0, 0, 0, 0)
        await lost.wait()  # the fake goes silent
        assert net.health(1) == "lost"
    events = [c.event for c in changes]
    assert events[0].startswith("discovered") and events[-1] == "lost"
    fake.close()


async def test_same_sysid_on_two_links_needs_a_key() -> None:
    a, b = await FakeVehicle.start(1), await FakeVehicle.start(1)
    async with asyncio.timeout(10), Network(QUIET) as net:
        await net.add_link(a.url)
        await net.add_link(b.url)
        await a.wait_for("HEARTBEAT")
        await b.wait_for("HEARTBEAT")
        a.heartbeat(1)
        b.heartbeat(1)
        await net.wait_vehicles([VehicleKey(0, 1), VehicleKey(1, 1)], timeout=2.0)
        with pytest.raises(FleetError, match="name the link"):
            await net.commands.command(1, ARM, 1.0)
        assert await net.commands.command(VehicleKey(1, 1), ARM, 1.0) == 0
        assert len(b.of_type("COMMAND_LONG")) == 1 and not a.of_type("COMMAND_LONG")
    a.close()
    b.close()


async def test_wait_vehicle_times_out_with_a_clear_error() -> None:
    async with asyncio.timeout(10), Network(QUIET) as net:
        await net.add_link("udpin:127.0.0.1:0")
        with pytest.raises(FleetError, match=r"vehicle\(s\) 7 not seen within 0.05 s"):
            await net.wait_vehicle(7, timeout=0.05)
        with pytest.raises(FleetError, match="has not been discovered"):
            net.setpoints.send(7, velocity=(1, 0, 0))


async def test_bad_links_raise_link_error() -> None:
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", 0))
    port = blocker.getsockname()[1]
    async with asyncio.timeout(10), Network(QUIET) as net:
        with pytest.raises(LinkError, match=f"cannot open 'udpin:127.0.0.1:{port}'"):
            await net.add_link(f"udpin:127.0.0.1:{port}")
        with pytest.raises(LinkError, match="bad connection URL"):
            await net.add_link("nonsense")
        with pytest.raises(LinkError, match=r"cannot connect to 'tcp:127\.0\.0\.1:"):
            await net.add_link(f"tcp:127.0.0.1:{port}")  # nothing listens on TCP there
        with pytest.raises(LinkError, match="cannot open '/dev/nonexistent-tty"):
            await net.add_link("/dev/nonexistent-tty,57600")
        assert net.links == []
    blocker.close()


async def test_run_inside_a_task_group_and_the_tlog_of_every_frame(tmp_path: Path) -> None:
    fake = await FakeVehicle.start(1)
    path = tmp_path / "run" / "flight.tlog"
    net = Network(NetworkConfig(request_telemetry=False, tlog_path=path))
    async with asyncio.timeout(10), asyncio.TaskGroup() as tg:
        task = tg.create_task(net.run())
        await net.started.wait()
        await connect(net, fake, 1)
        for i in range(20):
            net.setpoints.send(1, velocity=(float(i), 0, 0))
            await asyncio.sleep(0)
        fake.local_position(1, 0, 0, 0, 0)
        await net.expect("LOCAL_POSITION_NED", timeout=2.0)
        sent_setpoints = net.links[0].counters.tx_by_type["SET_POSITION_TARGET_LOCAL_NED"]
        totals = net.counters["total"]
        task.cancel()
    conn = mavutil.mavlink_connection(str(path))
    types: list[str] = []
    while (m := conn.recv_match()) is not None:
        types.append(m.get_type())
    conn.close()
    assert types.count("SET_POSITION_TARGET_LOCAL_NED") == sent_setpoints == 20
    assert len(types) == totals["tx_frames"] + totals["rx_frames"]
    assert types.count("LOCAL_POSITION_NED") == 1
    fake.close()


async def test_output_queued_at_exit_still_goes_out() -> None:
    fake = await FakeVehicle.start(1)
    async with asyncio.timeout(10):
        async with Network(QUIET) as net:
            await connect(net, fake, 1)
            net.setpoints.send(1, velocity=(7.0, 0.0, 0.0))  # no await: left queued at exit
        (sp,) = await fake.wait_for("SET_POSITION_TARGET_LOCAL_NED")
    assert sp.vx == 7.0
    fake.close()


async def test_body_errors_propagate_unwrapped() -> None:
    with pytest.raises(CommandError):
        async with Network(QUIET):
            raise CommandError(1, "MAV_CMD_X", "MAV_RESULT_DENIED")


# --- TCP and serial ----------------------------------------------------------------------


class StreamVehicle:
    """A vehicle on a byte stream (TCP or a pty): heartbeat out, COMMAND_LONG acked."""

    def __init__(self, write: Any, sysid: int = 1) -> None:
        self.write = write
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.commands: list[Any] = []
        self.sysid = sysid

    def send(self, msg: Any) -> None:
        self.write(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(2, 3, 1, 0, 4, 3))

    def feed(self, data: bytes) -> None:
        for m in self.parser.parse_buffer(data) or []:
            if m.get_type() == "COMMAND_LONG":
                self.commands.append(m)
                self.send(mavlink.MAVLink_command_ack_message(m.command, 0, 0, 0, 255, 190))


async def test_tcp_client_link() -> None:
    vehicles: list[StreamVehicle] = []

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        v = StreamVehicle(writer.write, sysid=6)
        vehicles.append(v)
        v.heartbeat()
        try:
            while data := await reader.read(4096):
                v.feed(data)
        finally:
            writer.close()

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    async with asyncio.timeout(10), Network(QUIET) as net:
        await net.add_link(f"tcp:127.0.0.1:{port}")
        await net.wait_vehicle(6, timeout=2.0)
        assert await net.commands.command(6, ARM, 1.0) == 0
        assert vehicles[0].commands[0].command == ARM
    server.close()
    await server.wait_closed()


async def test_tcp_server_link() -> None:
    async with asyncio.timeout(10), Network(QUIET) as net:
        link = await net.add_link("tcpin:127.0.0.1:0")
        assert link.local_address is not None
        reader, writer = await asyncio.open_connection("127.0.0.1", link.local_address[1])
        v = StreamVehicle(writer.write, sysid=8)
        v.heartbeat()
        await net.wait_vehicle(8, timeout=2.0)

        async def pump() -> None:
            while data := await reader.read(4096):
                v.feed(data)

        pumping = asyncio.get_running_loop().create_task(pump())
        assert await net.commands.command(8, ARM, 1.0) == 0
        assert link.transport is not None and len(link.transport.peers) == 1
        writer.close()
        await writer.wait_closed()
        pumping.cancel()


async def test_serial_link_over_a_pty() -> None:
    master, slave = os.openpty()
    os.set_blocking(master, False)
    v = StreamVehicle(lambda b: os.write(master, b), sysid=3)
    loop = asyncio.get_running_loop()
    loop.add_reader(master, lambda: v.feed(os.read(master, 4096)))
    try:
        async with asyncio.timeout(10), Network(QUIET) as net:
            await net.add_link(f"{os.ttyname(slave)},57600")
            v.heartbeat()
            await net.wait_vehicle(3, timeout=2.0)
            assert await net.commands.command(3, ARM, 1.0) == 0
            assert v.commands[0].command == ARM
    finally:
        loop.remove_reader(master)
        os.close(master)
        os.close(slave)

"""The link layer against sitl_mock (the project's MAVLink swarm simulator) over real UDP."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable

import numpy as np
import pytest

from gcs_alliance.errors import CommandError
from gcs_alliance.fleet import GeoOrigin, VehicleKey
from gcs_alliance.link import Network, NetworkConfig
from sitl_mock import Swarm, SwarmConfig, VehicleInit

pytestmark = pytest.mark.network

SPEEDUP = 10.0
SETPOINT_PERIOD_S = 0.1  # sim s between streamed setpoints (PX4's offboard timeout: 0.5 s)
STARTS = [(0.0, 0.0, 0.0), (30.0, -20.0, 0.0), (-15.0, 45.0, 0.0)]


@pytest.fixture(params=["ardupilot", "px4"])
async def swarm(request: pytest.FixtureRequest) -> AsyncIterator[Swarm]:
    cfg = SwarmConfig(
        vehicles=[VehicleInit(i + 1, s) for i, s in enumerate(STARTS)],
        speedup=SPEEDUP,
        autopilot=request.param,
        ready_after_s=1.0,
    )
    async with Swarm(cfg) as s:
        yield s


async def connected(swarm: Swarm, cfg: NetworkConfig) -> Network:
    net = Network(cfg)
    await net.__aenter__()
    for key in swarm.keys:
        await net.add_link(swarm.urls(key)["pymavlink"])
    await net.wait_vehicles(list(swarm.keys), timeout=5.0)
    return net


async def test_discovery_and_telemetry_into_fleet_arrays(swarm: Swarm) -> None:
    cfg = NetworkConfig(telemetry_hz=(("LOCAL_POSITION_NED", 10.0), ("GLOBAL_POSITION_INT", 10.0)))
    async with asyncio.timeout(20):
        net = await connected(swarm, cfg)
        try:
            for v in net.fleet:
                assert v.autopilot == (3 if swarm.cfg.autopilot == "ardupilot" else 12)
                assert v.mode == ("STABILIZE" if swarm.cfg.autopilot == "ardupilot" else "HOLD")
                assert not v.armed
            await net.expect("LOCAL_POSITION_NED", ref=3, timeout=5.0)
            await net.expect("LOCAL_POSITION_NED", ref=1, timeout=5.0)
            await net.expect("LOCAL_POSITION_NED", ref=2, timeout=5.0)
            a = net.fleet.snapshot([1, 2, 3], net.now())
            np.testing.assert_allclose(a.positions, [s[:2] for s in STARTS], atol=1e-3)
            assert a.fresh.all() and a.alive.all()
            assert np.all(a.vehicle_time > 0)
            total = net.counters["total"]
            assert total["rx_malformed"] == 0 and total["rx_frames"] > 10
            assert net.commands.stats["timeouts"] == 0
        finally:
            await net.__aexit__(None, None, None)


@pytest.mark.parametrize("geodesy", ["flat", "wgs84"])
async def test_global_positions_about_the_origin_agree_with_local(
    swarm: Swarm, geodesy: str
) -> None:
    lat, lon, alt = swarm.cfg.origin
    cfg = NetworkConfig(
        origin=GeoOrigin(lat, lon, alt),  # telemetry requested: ArduCopter sends none unasked
        geodesy=geodesy,  # type: ignore[arg-type]
        earth_radius_m=6_371_000.0,
    )
    async with asyncio.timeout(20):
        net = await connected(swarm, cfg)
        try:
            for key in swarm.keys:
                await net.expect("GLOBAL_POSITION_INT", ref=key, timeout=5.0)
            a = net.fleet.snapshot(list(swarm.keys), net.now())
            truth = np.array([s[:2] for s in STARTS])
            if geodesy == "flat":  # the mock's own conversion: exact up to degE7 quantisation
                np.testing.assert_allclose(a.positions, truth, atol=0.02)
            else:  # WGS-84 against the mock's sphere: east scale differs by 0.28 % at 47 deg
                err = np.linalg.norm(a.positions - truth, axis=1)
                assert np.all(err <= 0.0035 * np.linalg.norm(truth, axis=1) + 0.02)
            np.testing.assert_allclose(-a.down, 0.0, atol=0.01)
        finally:
            await net.__aexit__(None, None, None)


async def test_mode_arm_takeoff_and_velocity_setpoints(swarm: Swarm) -> None:
    px4 = swarm.cfg.autopilot == "px4"
    async with asyncio.timeout(30):
        net = await connected(swarm, NetworkConfig())
        try:
            await swarm.wait_sim_time(1.5, timeout=5.0)  # ready_after_s: GPS fix, pre-arm ok
            if px4:
                await net.commands.arm(2)
                await net.commands.takeoff(2, 20.0)  # PX4: TAKEOFF mode, then HOLD at the altitude
            else:
                await net.commands.set_mode(2, "GUIDED")
                await net.commands.arm(2)
                await net.commands.takeoff(2, 20.0)
            v = net.fleet.get(2)
            assert v.armed

            def high(m: object) -> bool:
                return bool(m.z < -19.0)  # type: ignore[attr-defined]

            await net.expect("LOCAL_POSITION_NED", high, ref=2, timeout=10.0)
            stream = asyncio.get_running_loop().create_task(_stream(swarm, net, 2, (5.0, 0.0, 0.0)))
            if px4:  # OFFBOARD needs setpoints streaming before the switch
                await _until(swarm, swarm.vehicle(2).offboard_signal)
                await net.commands.set_mode(2, "OFFBOARD")

            def moving_north(m: object) -> bool:
                return bool(abs(m.vx - 5.0) < 0.3 and abs(m.vy) < 0.3)  # type: ignore[attr-defined]

            await net.expect("LOCAL_POSITION_NED", moving_north, ref=2, timeout=10.0)
            stream.cancel()
            a = net.fleet.snapshot([2], net.now())
            assert a.velocities[0, 0] == pytest.approx(5.0, abs=0.3)
            assert -a.down[0] == pytest.approx(20.0, abs=1.5)
            assert net.links[1].counters.tx_by_type["SET_POSITION_TARGET_LOCAL_NED"] > 0
        finally:
            await net.__aexit__(None, None, None)


async def _until(swarm: Swarm, condition: Callable[[], bool], sim_s: float = 5.0) -> None:
    """Step the mock's sim time until ``condition()`` holds (AssertionError after ``sim_s``)."""
    t_end = swarm.sim_time + sim_s
    while not condition():
        assert swarm.sim_time < t_end, f"condition not met within {sim_s} sim s"
        await swarm.wait_sim_time(swarm.sim_time + 0.05, timeout=5.0)


async def _stream(swarm: Swarm, net: Network, sysid: int, vel: tuple[float, float, float]) -> None:
    """Setpoints paced by the sim clock, as a GCS's control loop in vehicle time does: a loaded
    machine that runs the sim in bursts then cannot starve PX4's 0.5 s (sim) offboard timeout."""
    while True:
        net.setpoints.send(sysid, velocity=vel)
        await swarm.wait_sim_time(swarm.sim_time + SETPOINT_PERIOD_S, timeout=5.0)


async def test_refusal_names_the_vehicle_and_the_mav_result(swarm: Swarm) -> None:
    async with asyncio.timeout(20):
        net = await connected(swarm, NetworkConfig(request_telemetry=False))
        try:
            with pytest.raises(CommandError) as info:
                await net.commands.takeoff(3, 20.0)  # not armed
            expected = (
                "MAV_RESULT_FAILED" if swarm.cfg.autopilot == "ardupilot" else "MAV_RESULT_DENIED"
            )
            assert (info.value.sysid, info.value.command, info.value.result) == (
                3,
                "MAV_CMD_NAV_TAKEOFF",
                expected,
            )
            assert info.value.reason == "Takeoff: not armed"  # the vehicle's STATUSTEXT
            assert str(info.value) == (
                f'vehicle 3: MAV_CMD_NAV_TAKEOFF refused: {expected}: "Takeoff: not armed"'
            )
            assert not net.fleet.get(3).armed
        finally:
            await net.__aexit__(None, None, None)


async def test_a_dead_vehicle_goes_stale_then_lost() -> None:
    cfg = SwarmConfig(count=2, speedup=SPEEDUP)
    net_cfg = NetworkConfig(stale_after_s=0.3, lost_after_s=0.6, health_interval_s=0.05)
    async with asyncio.timeout(20), Swarm(cfg) as swarm:
        net = await connected(swarm, net_cfg)
        try:
            lost = asyncio.Event()
            events: list[str] = []

            def on_change(c: object) -> None:
                if c.key.sysid == 2:  # type: ignore[attr-defined]
                    events.append(c.event)  # type: ignore[attr-defined]
                    if c.event == "lost":  # type: ignore[attr-defined]
                        lost.set()

            net.on_health_change(on_change)
            await net.expect("LOCAL_POSITION_NED", ref=2, timeout=5.0)
            swarm.faults(2).set(die_at=swarm.sim_time)
            await lost.wait()
            a = net.fleet.snapshot([1, 2], net.now())
            assert a.alive.tolist() == [True, False] and not a.fresh[1]
            assert events[-1] == "lost"
        finally:
            await net.__aexit__(None, None, None)


async def test_packet_loss_commands_retry_and_link_quality_measures_it() -> None:
    """10 % loss each way (mock fault): every command gets through by retrying, and the
    sequence-gap estimate of the downlink loss is near 10 %."""
    cfg = SwarmConfig(count=1, speedup=20.0, seed=3)
    net_cfg = NetworkConfig(request_telemetry=False, command_timeout_s=0.1, command_attempts=6)
    async with asyncio.timeout(90), Swarm(cfg) as swarm:
        net = await connected(swarm, net_cfg)
        try:
            swarm.faults(1).set(loss=0.1)
            v = net.fleet.get(1)
            base_count, base_lost = v.rx_count, v.rx_lost
            # last 20 Hz: 400 frames/s of wall time at 20x, so that a loaded machine's socket
            # buffers do not add losses of their own to the mock's 10 %
            for hz in (1.0, 2.0, 4.0, 100.0, 20.0) * 4:
                assert await net.commands.set_message_interval(1, "ATTITUDE", hz) == 0
            enough = asyncio.Event()

            def count(m: object, link: object) -> None:
                if v.rx_count - base_count >= 1500:
                    enough.set()

            net.on_message("ATTITUDE", count)
            await enough.wait()
            lost, got = v.rx_lost - base_lost, v.rx_count - base_count
            assert 0.06 < lost / (lost + got) < 0.14
            assert net.commands.stats["accepted"] == 20
            # (how many were resent varies: P(no resend in 20) = 0.81^20 = 1.5 %; the retry
            # cycle itself is tested deterministically over the in-memory transport)
            assert net.commands.stats["transmissions"] >= 20
        finally:
            await net.__aexit__(None, None, None)


async def test_shared_port_several_sysids_on_one_link_and_tcp() -> None:
    cfg = SwarmConfig(count=3, speedup=SPEEDUP, shared_port=True, tcp=True)
    async with asyncio.timeout(20), Swarm(cfg) as swarm:
        net = Network(NetworkConfig(telemetry_hz=(("LOCAL_POSITION_NED", 10.0),)))
        async with net:
            udp = await net.add_link(swarm.urls(1)["pymavlink"])
            assert all(swarm.urls(k)["pymavlink"] == str(udp.url) for k in swarm.keys)
            await net.wait_vehicles([1, 2, 3], timeout=5.0)
            assert [v.link for v in net.fleet] == [0, 0, 0]
            for k in swarm.keys:
                await net.expect("LOCAL_POSITION_NED", ref=k, timeout=5.0)
            a = net.fleet.snapshot([1, 2, 3], net.now())
            truth = swarm.true_state().positions[:, :2]
            np.testing.assert_allclose(a.positions, truth, atol=0.5)
            tcp = await net.add_link(swarm.urls(2)["pymavlink_tcp"])
            v = await net.wait_vehicle(VehicleKey(tcp.id, 2), timeout=5.0)
            assert await net.commands.set_message_interval(v.key, "ATTITUDE", 2.0) == 0


async def test_hold_keeps_position_and_altitude_armed_for_40_vehicle_seconds(swarm: Swarm) -> None:
    """The "hold" role after guided flight at 5 m/s: ArduPilot GUIDED with a position-hold
    target (no guided timeout), PX4 AUTO.LOITER; 40 s of vehicle time later the vehicle is in
    that mode, armed, where it stopped and at its altitude."""
    px4 = swarm.cfg.autopilot == "px4"
    async with asyncio.timeout(60):
        net = await connected(swarm, NetworkConfig())
        try:
            await swarm.wait_sim_time(1.5, timeout=5.0)
            if not px4:
                await net.commands.set_mode(2, "GUIDED")
            await net.commands.arm(2)
            await net.commands.takeoff(2, 20.0)
            await net.expect("LOCAL_POSITION_NED", lambda m: m.z < -19.0, ref=2, timeout=10.0)
            stream = asyncio.get_running_loop().create_task(_stream(swarm, net, 2, (5.0, 0.0, 0.0)))
            try:
                if px4:
                    await _until(swarm, swarm.vehicle(2).offboard_signal)
                    await net.commands.set_mode(2, "OFFBOARD")
                await net.expect(
                    "LOCAL_POSITION_NED", lambda m: abs(m.vx - 5.0) < 0.3, ref=2, timeout=10.0
                )
            finally:
                stream.cancel()
            at_hold = np.array(net.fleet.get(2).state_ned()[:3])  # type: ignore[index]
            assert await net.commands.set_role_mode([2], "hold") == {net.fleet.get(2).key: "OK"}
            v = net.fleet.get(2)
            assert v.mode == ("HOLD" if px4 else "GUIDED")
            await swarm.wait_sim_time(swarm.sim_time + 10.0, timeout=30.0)  # stopped
            settled = swarm.true_state().positions[1].copy()
            assert np.linalg.norm(settled[:2] - at_hold[:2]) < 15.0  # its stopping distance
            if not px4:  # flown back to the position target, where it was when told to hold
                sp = swarm.vehicle(2).last_setpoint
                assert sp is not None and sp.type_mask == 0x0DF8
                assert np.linalg.norm(settled - (sp.x, sp.y, sp.z)) < 1.0
                assert np.linalg.norm(settled[:2] - at_hold[:2]) < 4.0
            t_end = swarm.sim_time + 40.0
            worst = 0.0
            while swarm.sim_time < t_end:
                await swarm.wait_sim_time(min(t_end, swarm.sim_time + 1.0), timeout=20.0)
                here = swarm.true_state().positions[1]
                worst = max(worst, float(np.linalg.norm(here - settled)))
            assert worst < 2.0, f"drifted {worst:.1f} m while holding"
            assert -swarm.true_state().positions[1][2] == pytest.approx(20.0, abs=2.0)
            assert v.armed and v.mode == ("HOLD" if px4 else "GUIDED")
            assert swarm.vehicle(2).armed
        finally:
            await net.__aexit__(None, None, None)


async def test_a_rebooted_ardupilot_vehicle_is_asked_for_its_telemetry_again() -> None:
    """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN on the ArduPilot personality, as ArduCopter 4.7 does it
    (docs/mavlink.md, Scenario 6): ACK, then the vehicle's clock restarts and it forgets the
    message intervals, so after it only HEARTBEATs come. The link layer sees the position stream
    stop while the heartbeat goes on (STALE) and asks again by itself: the positions come back
    with the new clock, and the ground station's guard counts one reboot."""
    cfg = SwarmConfig(count=1, speedup=SPEEDUP, ready_after_s=0.5)
    async with asyncio.timeout(90), Swarm(cfg) as swarm:
        net = await connected(swarm, NetworkConfig())
        try:
            await net.expect("LOCAL_POSITION_NED", ref=1, timeout=10.0)
            # long enough up that the restarted clock, 3 wall s (30 sim s) stale, is behind it
            await swarm.wait_sim_time(swarm.sim_time + 60.0, timeout=30.0)
            assert await net.commands.command(1, 246, 1.0) == 0  # MAV_RESULT_ACCEPTED
            rebooted_at = swarm.sim_time
            # sent before the ACK on the same socket, so here already: the last one before
            last = net.fleet.get(1).message("LOCAL_POSITION_NED")
            await swarm.wait_sim_time(rebooted_at + 3.0, timeout=10.0)
            await net.expect("HEARTBEAT", ref=1, timeout=10.0)  # the link is up
            assert net.fleet.get(1).message("LOCAL_POSITION_NED") is last  # nothing since
            assert swarm.vehicle(1).time_boot_ms() < 4000  # its clock restarted
            # nobody asks here: stale after stale_after_s (3 s wall), then the re-request
            after = await net.expect(
                "LOCAL_POSITION_NED", lambda m: m.time_boot_ms < 60_000, ref=1, timeout=20.0
            )
            assert net.commands.stats["telemetry_re_requests"] >= 1
            elapsed_ms = (swarm.sim_time - rebooted_at) * 1000
            # the clock restarted: behind where the old one would be by more than 2 s
            assert last is not None and after.time_boot_ms < last.time_boot_ms + elapsed_ms - 2000
            # counted from the reboot, which was before its ACK reached us (0.5 s of slack)
            assert after.time_boot_ms <= (swarm.sim_time - rebooted_at) * 1000 + 500
            await net.expect("LOCAL_POSITION_NED", ref=1, timeout=10.0)
            assert net.fleet.get(1).guard.counts()["reboots"] == 1
        finally:
            await net.__aexit__(None, None, None)

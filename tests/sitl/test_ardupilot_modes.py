"""ArduCopter's modes with no RC, as recorded (docs/mavlink.md, Scenario 3): LOITER, POSHOLD and
ALT_HOLD descend at PILOT_SPEED_UP 2.5 m/s, land and disarm DISARM_DELAY (10 s) later; an RC
override at mid stick holds and the descent resumes RC_OVERRIDE_TIME (3 s) after it stops;
BRAKE and GUIDED without setpoints hold; SET_MODE gets no COMMAND_ACK, every mode change an
immediate HEARTBEAT. Times are sim (vehicle) time, measured between physics steps."""

from __future__ import annotations

import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm, SwarmConfig

from .conftest import Client, connect, until
from .test_protocol import ACCEPTED, set_mode, take_off

pytestmark = pytest.mark.network

LOITER, ALT_HOLD, POSHOLD, BRAKE, GUIDED = 5, 2, 16, 17, 4


@pytest.fixture
def autopilot() -> str:
    return "ardupilot"


def alt(swarm: Swarm) -> float:
    return float(-swarm.true_state().positions[1, 2])


def armed(swarm: Swarm) -> bool:
    return bool(swarm.true_state().armed[1])


async def hover_at_30(swarm: Swarm, client: Client) -> None:
    await take_off(swarm, client, "ardupilot", 30.0)
    await until(swarm, lambda: alt(swarm) >= 29.5, timeout=30)


def set_mode_message(custom_mode: int) -> Any:
    return mavlink.MAVLink_set_mode_message(
        2, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode
    )


@pytest.mark.parametrize("mode", [LOITER, POSHOLD, ALT_HOLD])
async def test_pilot_mode_descends_lands_and_disarms(
    swarm: Swarm, client: Client, mode: int
) -> None:
    await hover_at_30(swarm, client)
    await client.request(set_mode_message(mode), "HEARTBEAT", lambda m: m.custom_mode == mode)
    t0 = swarm.sim_time
    t_touch = await until(swarm, lambda: alt(swarm) <= 0.0, timeout=30)
    # recorded 12.9 s; +1 s: the condition is seen at the end of the physics step batch
    assert 1 + 30 / 2.5 - 0.5 <= t_touch - t0 <= 1 + 30 / 2.5 + 1.0
    assert armed(swarm)
    t_disarm = await until(swarm, lambda: not armed(swarm), timeout=30)
    assert 10.0 - 0.3 <= t_disarm - t_touch <= 10.0 + 0.5  # DISARM_DELAY; recorded ~10 s
    await client.flush(swarm)
    texts = [m.text for m in client.received if m.get_type() == "STATUSTEXT"]
    assert "SIM Hit ground at 2.50 m/s" in texts and "Disarming motors" in texts
    # SET_MODE (message 11) gets no COMMAND_ACK on ArduPilot
    assert not [m for m in client.received if m.get_type() == "COMMAND_ACK" and m.command == 11]


@pytest.mark.parametrize("mode", [BRAKE, GUIDED])
async def test_brake_and_guided_hold(swarm: Swarm, client: Client, mode: int) -> None:
    await hover_at_30(swarm, client)
    if mode == GUIDED:
        assert await set_mode(client, "ardupilot", "BRAKE") == ACCEPTED
    assert await client.command(176, 1, mode, target=2) == ACCEPTED
    t0 = swarm.sim_time
    await swarm.wait_sim_time(t0 + 20.0, timeout=30)
    assert abs(alt(swarm) - 30.0) < 0.6 and armed(swarm)


async def test_mode_change_heartbeat_follows_the_ack(swarm: Swarm, client: Client) -> None:
    await swarm.wait_sim_time(1.5, timeout=5)
    await client.flush(swarm)
    start = len(client.received)
    assert await client.command(176, 1, GUIDED, target=2) == ACCEPTED
    hb = await client.seen("HEARTBEAT", lambda m: m.custom_mode == GUIDED)
    after = client.received[start:]
    ack = next(k for k, m in enumerate(after) if m.get_type() == "COMMAND_ACK")
    assert after.index(hb) == ack + 1  # at once, right after the ACK


async def test_rc_override_holds_then_descent_resumes() -> None:
    cfg = SwarmConfig(count=3, speedup=5.0, autopilot="ardupilot")
    async with Swarm(cfg) as swarm:
        client = await connect(swarm, 2)
        try:
            await hover_at_30(swarm, client)
            assert await client.command(176, 1, LOITER, target=2) == ACCEPTED
            override = mavlink.MAVLink_rc_channels_override_message(
                2, 1, 1500, 1500, 1500, 1500, 0, 0, 0, 0
            )
            t0 = swarm.sim_time
            lowest = alt(swarm)
            t = t0
            while t < t0 + 8.0:  # 5 Hz in vehicle time, as recorded
                client.send(override)
                await swarm.wait_sim_time(t + 0.2, timeout=5)
                t = swarm.sim_time
                lowest = min(lowest, alt(swarm))
            t_stop = swarm.sim_time
            assert lowest > 29.0  # the first override came before much of a descent
            held = alt(swarm)
            t_down = await until(swarm, lambda: alt(swarm) < held - 0.5, timeout=30)
            assert 3.0 <= t_down - t_stop <= 4.5  # recorded ~3.7 s (RC_OVERRIDE_TIME 3)
        finally:
            client.close()


async def test_gcs_failsafe_counts_only_heartbeats(swarm: Swarm, client: Client) -> None:
    """Scenario 5: with FS_GCS_ENABLE=1 and only PARAM_REQUEST_READ at 2 Hz, RTL FS_GCS_TIMEOUT
    (5 s) after the last HEARTBEAT, system_status CRITICAL and "GCS Failsafe"; the next
    heartbeat clears it ("GCS Failsafe Cleared", status ACTIVE) and the mode stays RTL."""
    v = swarm.vehicle(2)
    await hover_at_30(swarm, client)
    client.heartbeat()  # the last one: the take-off took longer than the timeout
    t_hb = swarm.sim_time
    ps = mavlink.MAVLink_param_set_message(2, 1, b"FS_GCS_ENABLE", 1, mavlink.MAV_PARAM_TYPE_INT8)
    echo = await client.request(ps, "PARAM_VALUE", lambda m: m.param_id == "FS_GCS_ENABLE")
    assert echo.param_value == 1
    gcs_id = await client.request(
        mavlink.MAVLink_param_request_read_message(2, 1, b"MAV_GCS_SYSID", -1), "PARAM_VALUE"
    )
    assert gcs_id.param_value == 255
    rtl = client.expect("HEARTBEAT", lambda m: m.custom_mode == 6)
    read = mavlink.MAVLink_param_request_read_message(2, 1, b"FS_GCS_TIMEOUT", -1)
    t = t_fs = t_hb
    while not v.failsafe:  # other traffic at 2 Hz (vehicle time) does not count
        client.send(read)
        t_fs = await until(swarm, lambda: bool(v.failsafe) or swarm.sim_time >= t + 0.5)  # noqa: B023
        t = swarm.sim_time
        assert t - t_hb < 8.0
    assert 5.0 <= t_fs - t_hb <= 5.0 + 0.6  # recorded 5.2-5.3 s
    hb = (
        await client.wait("HEARTBEAT", lambda m: m.custom_mode == 6)
        if not rtl.done()
        else rtl.result()
    )
    assert hb.system_status == mavlink.MAV_STATE_CRITICAL
    await client.seen("STATUSTEXT", lambda m: m.text == "GCS Failsafe" and m.severity == 4)
    cleared = client.expect("STATUSTEXT", lambda m: m.text == "GCS Failsafe Cleared")
    client.heartbeat()
    await client.wait("HEARTBEAT", lambda m: m.system_status == mavlink.MAV_STATE_ACTIVE)
    assert cleared.done() and v.mode == 6


async def test_refused_arming_and_takeoff_say_why(swarm: Swarm, client: Client) -> None:
    """Item 8 (mock side): an empty battery refuses arming with COMMAND_ACK FAILED and
    STATUSTEXT sev 2 "PreArm: Battery below minimum"; NAV_TAKEOFF disarmed or outside GUIDED
    is FAILED (Scenario 2)."""
    await swarm.wait_sim_time(1.5, timeout=5)
    failed = mavlink.MAV_RESULT_FAILED
    assert await client.command(22, 0, 0, 0, 0, 0, 0, 30, target=2) == failed  # disarmed
    assert await client.command(176, 1, 0, target=2) == ACCEPTED  # STABILIZE
    assert await client.command(400, 1, target=2) == ACCEPTED
    assert await client.command(22, 0, 0, 0, 0, 0, 0, 30, target=2) == failed  # not GUIDED
    assert await client.command(400, 0, target=2) == ACCEPTED
    swarm.faults(2).set(battery_drain_per_s=1e6)
    await until(swarm, lambda: swarm.vehicle(2).battery_fraction() <= 0.0)
    assert await client.command(400, 1, target=2) == failed
    t = await client.seen("STATUSTEXT", lambda m: m.text.startswith("PreArm"))
    assert t.text == "PreArm: Battery below minimum" and t.severity == 2


def param_set(name: str, value: float) -> Any:
    return mavlink.MAVLink_param_set_message(2, 1, name.encode(), value, 9)


async def reposition(swarm: Swarm, client: Client, n: float, e: float, alt_m: float) -> None:
    lat, lon, _ = swarm._ctx.geo.point_to_global(n, e, 0.0)
    msg = mavlink.MAVLink_command_int_message(
        2, 1, 6, 192, 0, 0, -1, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), alt_m
    )
    ack = await client.request(msg, "COMMAND_ACK", lambda m: m.command == 192)
    assert ack.result == ACCEPTED


@pytest.mark.parametrize(
    ("target", "text", "breach_type"),
    [
        ((0.0, 300.0, 30.0), "Circle fence breached", 3),
        ((0.0, 0.0, 60.0), "Max Alt fence breached", 2),
    ],
)
async def test_fence_breach_rtl_and_clear(
    swarm: Swarm, client: Client, target: tuple[float, float, float], text: str, breach_type: int
) -> None:
    """Scenario 4: defaults FENCE_TYPE 7, FENCE_RADIUS 150 (SITL), FENCE_ALT_MAX set to 40 here;
    leaving the circle or climbing through the ceiling: "<kind> fence breached" (severity 5),
    "Manual recovery started", RTL, FENCE_STATUS breach_type 3 / 2; back inside, it clears."""
    v = swarm.vehicle(2)
    for name, want in (("FENCE_TYPE", 7), ("FENCE_RADIUS", 150), ("AVOID_ENABLE", 3)):
        read = mavlink.MAVLink_param_request_read_message(2, 1, name.encode(), -1)
        got = await client.request(read, "PARAM_VALUE", lambda m, n=name: bool(m.param_id == n))  # type: ignore[misc]
        assert got.param_value == want, name
    await hover_at_30(swarm, client)
    await client.request(
        param_set("FENCE_ALT_MAX", 40), "PARAM_VALUE", lambda m: m.param_id == "FENCE_ALT_MAX"
    )
    await client.request(
        param_set("FENCE_ENABLE", 1), "PARAM_VALUE", lambda m: m.param_id == "FENCE_ENABLE"
    )
    assert await client.command(511, mavlink.MAVLINK_MSG_ID_FENCE_STATUS, 1e6, target=2) == ACCEPTED
    await client.wait("FENCE_STATUS", lambda m: m.breach_status == 0 and m.breach_mitigation == 1)
    await reposition(swarm, client, *target)
    t_breach = await until(swarm, lambda: v.fence_breached, timeout=60)
    pos = swarm.true_state().positions[1]
    if breach_type == 3:
        hn, he, _ = v.home_ned
        # seen at most a couple of physics steps past the boundary at ~5 m/s
        assert 150.0 <= math.hypot(float(pos[0]) - hn, float(pos[1]) - he) <= 154.0
    else:
        assert 40.0 <= -float(pos[2]) <= 41.0
    await client.wait("HEARTBEAT", lambda m: m.custom_mode == 6)
    notice = await client.seen("STATUSTEXT", lambda m: m.text == text)
    assert notice.severity == mavlink.MAV_SEVERITY_NOTICE
    await client.seen("STATUSTEXT", lambda m: m.text == "Manual recovery started")
    fs = await client.wait("FENCE_STATUS", lambda m: m.breach_status == 1)
    assert fs.breach_type == breach_type and fs.breach_count == 1
    t_clear = await until(swarm, lambda: not v.fence_breached, timeout=60)
    assert t_clear > t_breach and v.mode == 6  # cleared back inside; the mode stays RTL

"""``gcs-alliance fleet hold|land|rtl|disarm|mode`` against the mock over UDP (issue 12, item
3): one row per vehicle with its answer, and the vehicles do it, checked on the mock's own
state in sim time; the answers a table must show (refused with the vehicle's words, no answer,
not seen) and the exit codes."""

from __future__ import annotations

import asyncio
import io
import subprocess
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.cli.fleet import run_fleet
from gcs_alliance.cli.main import build_parser
from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.link import messages as msgs
from gcs_alliance.orchestrator.preflight import preflight
from sitl_mock import Swarm, SwarmConfig
from sitl_mock.config import VehicleInit
from tests.link.fake_vehicle import FakeVehicle, close_leftover_fakes  # noqa: F401 (autouse)

pytestmark = [pytest.mark.network]

SPEEDUP = 20.0
ALT = 20.0
WALL_S = 120.0  # every scenario's bound (a loaded machine runs 3-5x slower)


def parse(*argv: str) -> object:
    return build_parser("fleet").parse_args(["fleet", *argv])


async def fleet(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    code = await run_fleet(parse(*argv), out)  # type: ignore[arg-type]
    return code, out.getvalue()


def urls(swarm: Swarm) -> list[str]:
    return [swarm.urls(k)["pymavlink"] for k in swarm.keys]


@asynccontextmanager
async def flying(
    count: int = 3,
    target_north: float | None = None,
    autopilot: str = "ardupilot",
    past_north: float = 0.0,
) -> AsyncIterator[Swarm]:
    """A mock ArduCopter (or PX4) swarm in the air at ALT m (ArduPilot in GUIDED, PX4 after
    its AUTO.TAKEOFF; taken off by a ground station that has then gone), ArduPilot flying north
    towards ``target_north`` if given, every vehicle faster than 3 m/s and ``past_north`` m
    north of its start."""
    cfg = SwarmConfig(count=count, speedup=SPEEDUP, autopilot=autopilot)  # type: ignore[arg-type]
    async with Swarm(cfg) as swarm:
        async with Network(NetworkConfig(request_telemetry=True)) as net:
            for u in urls(swarm):
                await net.add_link(u)
            vehicles = await net.wait_vehicles(list(swarm.keys), timeout=30.0)
            keys = [v.key for v in vehicles]
            await preflight(net, keys, ALT, say=lambda _: None, climb_timeout_s=60.0)
            if target_north is not None:
                start = swarm.true_state().positions
                for k, (_, e, _) in zip(keys, start, strict=True):
                    target = (target_north, float(e), -ALT)
                    m = msgs.set_position_target_local_ned(
                        k.sysid, time_boot_ms=net.time_boot_ms(), position=target
                    )
                    await net.send(k, m)
                n0 = start[:, 0].copy()

                def moving(s: Swarm) -> bool:
                    north = s.true_state().positions[:, 0] - n0
                    return bool(np.all(speeds(s) > 3.0) and np.all(north >= past_north))

                await until(swarm, moving, 60.0, "not moving north")
        yield swarm


def speeds(swarm: Swarm) -> np.ndarray:
    return np.linalg.norm(swarm.true_state().velocities, axis=1)


async def until(swarm: Swarm, cond: object, sim_s: float, what: str) -> float:
    """Step the sim clock 0.5 s at a time until ``cond(swarm)``; AssertionError naming
    ``what`` after ``sim_s`` sim seconds. Returns the sim time it took."""
    t0 = swarm.sim_time
    while not cond(swarm):  # type: ignore[operator]
        assert swarm.sim_time - t0 < sim_s, f"{what} after {sim_s} sim s"
        await swarm.wait_sim_time(swarm.sim_time + 0.5, timeout=30.0)
    return swarm.sim_time - t0


async def until_still(swarm: Swarm, sim_s: float, still_s: float = 5.0) -> None:
    """Until every vehicle has moved under 0.2 m/s for ``still_s`` sim seconds in a row (a
    braking vehicle that overshoots its hold point is momentarily at 0 m/s as it turns back)."""
    since = [swarm.sim_time]

    def still(s: Swarm) -> bool:
        if not np.all(speeds(s) < 0.2):
            since[0] = s.sim_time
        return s.sim_time - since[0] >= still_s

    await until(swarm, still, sim_s, f"not still for {still_s} s")


def rows(text: str) -> list[str]:
    return [line for line in text.splitlines() if "│" in line]  # the header has ┃


async def test_fleet_land_lands_and_disarms_every_vehicle() -> None:
    async with asyncio.timeout(WALL_S), flying() as swarm:
        before = swarm.true_state().positions.copy()
        code, out = await fleet("land", *urls(swarm))
        assert code == 0, out
        assert "3 of 3 vehicle(s) accepted" in out
        assert sum("MAV_CMD_NAV_LAND" in r and "MAV_RESULT_ACCEPTED" in r for r in rows(out)) == 3
        st = swarm.true_state()
        assert st.modes == ("LAND",) * 3
        took = await until(
            swarm, lambda s: not np.any(s.true_state().armed), 60.0, "not landed and disarmed"
        )
        st = swarm.true_state()
        assert np.all(-st.positions[:, 2] < 0.3), st.positions  # on the ground
        drift = np.linalg.norm(st.positions[:, :2] - before[:, :2], axis=1)
        assert drift.max() < 2.0, f"landed {drift.max():.1f} m from where it was"
        assert took < 40.0  # from 20 m


async def test_fleet_land_of_an_arduplane_is_rtl_never_nav_land() -> None:
    """A plane takes no NAV_LAND: it lands only through a landing mission. ``fleet land`` puts
    the mock's ArduPlane (taken off in TAKEOFF mode, circling at 50 m) in RTL instead, and says
    so; it climbs to its RTL altitude (100 m) and circles home, still flying."""
    cfg = SwarmConfig(
        vehicles=[VehicleInit(1, kind="fixed_wing")], speedup=SPEEDUP, fixed_wing="plane"
    )
    async with asyncio.timeout(WALL_S), Swarm(cfg) as swarm:
        async with Network(NetworkConfig(request_telemetry=True)) as net:
            await net.add_link(urls(swarm)[0])
            (v,) = await net.wait_vehicles(list(swarm.keys), timeout=30.0)
            await until(swarm, lambda s: s.vehicle(1).ready, 30.0, "not ready to arm")
            await net.commands.set_mode(v.key, "TAKEOFF")
            await net.commands.arm(v.key, arm=True)
            await until(swarm, lambda s: -s.true_state().positions[0, 2] >= 45.0, 60.0, "not up")
        code, out = await fleet("land", *urls(swarm))
        assert code == 0, out
        (row,) = rows(out)
        assert "MAV_CMD_DO_SET_MODE RTL" in row and "MAV_RESULT_ACCEPTED" in row, out
        assert "NAV_LAND" not in out
        assert swarm.true_state().modes == ("RTL",)

        def circling_home_at_rtl_altitude(s: Swarm) -> bool:
            st = s.true_state()
            return bool(
                abs(-st.positions[0, 2] - 100.0) < 2.0 and np.hypot(*st.positions[0, :2]) < 200.0
            )

        await until(swarm, circling_home_at_rtl_altitude, 120.0, "not circling home at 100 m")
        st = swarm.true_state()
        assert st.armed[0] and st.airborne[0] and speeds(swarm)[0] > 9.0, st


async def test_fleet_rtl_flies_every_vehicle_home() -> None:
    async with asyncio.timeout(WALL_S), flying(target_north=400.0, past_north=150.0) as swarm:
        home = np.array([swarm.vehicle(k).home_ned for k in swarm.keys])[:, :2]
        away = np.linalg.norm(swarm.true_state().positions[:, :2] - home, axis=1)
        assert np.all(away >= 150.0), away
        code, out = await fleet("rtl", *urls(swarm))
        assert code == 0, out
        assert sum("RTL" in r and "MAV_RESULT_ACCEPTED" in r for r in rows(out)) == 3
        assert swarm.true_state().modes == ("RTL",) * 3

        def near_home(s: Swarm) -> bool:
            d = np.linalg.norm(s.true_state().positions[:, :2] - home, axis=1)
            return bool(np.all(d < 3.0))

        await until(swarm, near_home, 120.0, f"not home (were {away.round(0)} m away)")
        await until(swarm, lambda s: not np.any(s.true_state().armed), 60.0, "not disarmed")
        assert np.all(-swarm.true_state().positions[:, 2] < 0.3)


async def test_fleet_hold_stops_and_holds_every_vehicle() -> None:
    async with asyncio.timeout(WALL_S), flying(target_north=2000.0) as swarm:
        code, out = await fleet("hold", *urls(swarm), *(f"--sysid={k}" for k in swarm.keys))
        assert code == 0, out
        assert sum("GUIDED" in r and "MAV_RESULT_ACCEPTED" in r for r in rows(out)) == 3
        await until_still(swarm, 60.0)
        settled = swarm.true_state().positions.copy()
        assert np.all(settled[:, 0] < 1000.0), "flew on to the target"
        worst = np.zeros(3)
        t_end = swarm.sim_time + 30.0
        while swarm.sim_time < t_end:
            await swarm.wait_sim_time(min(t_end, swarm.sim_time + 1.0), timeout=30.0)
            here = swarm.true_state().positions
            worst = np.maximum(worst, np.linalg.norm(here - settled, axis=1))
        assert worst.max() < 2.0, f"drifted {worst.max():.2f} m in 30 sim s of hold"
        st = swarm.true_state()
        assert st.modes == ("GUIDED",) * 3 and np.all(st.armed)
        assert np.all(np.abs(-st.positions[:, 2] - ALT) < 2.0)


async def test_fleet_hold_then_land_on_px4() -> None:
    """PX4: hold is AUTO.LOITER (HOLD) where the vehicle is; land is NAV_LAND, then it
    disarms on the ground."""
    async with asyncio.timeout(WALL_S), flying(count=2, autopilot="px4") as swarm:
        await until(
            swarm, lambda s: bool(np.all(-s.true_state().positions[:, 2] > ALT - 1.0)), 60.0,
            "not at altitude",
        )  # fmt: skip
        code, out = await fleet("hold", *urls(swarm))
        assert code == 0, out
        assert sum("HOLD" in r and "MAV_RESULT_ACCEPTED" in r for r in rows(out)) == 2
        await until_still(swarm, 60.0)
        settled = swarm.true_state().positions.copy()
        await swarm.wait_sim_time(swarm.sim_time + 30.0, timeout=60.0)
        st = swarm.true_state()
        drift = np.linalg.norm(st.positions - settled, axis=1)
        assert st.modes == ("HOLD",) * 2 and drift.max() < 2.0, (st.modes, drift)
        code, out = await fleet("land", *urls(swarm))
        assert code == 0, out
        await until(swarm, lambda s: not np.any(s.true_state().armed), 60.0, "not disarmed")
        assert np.all(-swarm.true_state().positions[:, 2] < 0.3)


async def test_fleet_disarm_in_flight_is_refused_with_the_vehicles_reason() -> None:
    async with asyncio.timeout(WALL_S), flying(count=2) as swarm:
        code, out = await fleet("disarm", *urls(swarm))
        assert code == 1, out
        refused = [r for r in rows(out) if "Disarm: vehicle in flight" in r]
        assert len(refused) == 2, out
        assert all("MAV_RESULT_" in r and "ACCEPTED" not in r for r in refused)
        assert np.all(swarm.true_state().armed)  # still flying


async def test_fleet_mode_reports_accepted_no_answer_and_not_seen() -> None:
    """Vehicle 1 accepts, vehicle 2 never acks (a fake that stays silent), vehicle 9 is not
    there: three rows, exit 1."""
    good = await FakeVehicle.start(1)
    silent = await FakeVehicle.start(2)
    silent.results[mavlink.MAV_CMD_DO_SET_MODE] = [None]

    async def beat() -> None:
        while True:  # the fakes' 10 Hz heartbeats, once the ground station has written
            for fake, s in ((good, 1), (silent, 2)):
                if fake.gcs_addr is not None:
                    fake.heartbeat(s)
            await asyncio.sleep(0.1)

    try:
        async with asyncio.timeout(WALL_S), asyncio.TaskGroup() as tg:
            beating = tg.create_task(beat())
            code, out = await fleet(
                "mode", "guided", good.url, silent.url,
                "--sysid", "1", "--sysid", "2", "--sysid", "9", "--wait", "5",
            )  # fmt: skip
            beating.cancel()
    finally:
        good.close()
        silent.close()
    assert code == 1, out
    lines = {r.split("│")[1].strip(): r for r in rows(out)}
    assert "MAV_RESULT_ACCEPTED" in lines["0:1"] and "GUIDED" in lines["0:1"]
    assert "no answer" in lines["1:2"] and "no COMMAND_ACK after 3 tries" in lines["1:2"]
    assert "not seen" in lines["?:9"]
    assert "1 of 3 vehicle(s) accepted" in out


def test_fleet_bad_arguments_exit_2_in_one_line() -> None:
    def gcs(*argv: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "gcs_alliance", "fleet", *argv],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip

    for argv, words in (
        (("mode", "FLYAWAY", "udpout:127.0.0.1:9"), "mode 'FLYAWAY': no autopilot has it"),
        (("land", "bogus:url"), "bogus:url"),
        (("rtl", "udpout:127.0.0.1:9", "--sysid", "300"), "--sysid 300"),
        (("hold", "udpout:127.0.0.1:9", "--wait", "-1"), "--wait"),
    ):
        r = gcs(*argv)
        assert r.returncode == 2, (argv, r.stderr)
        assert words in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = gcs("land", "--help")
    assert r.returncode == 0 and "exit status: 0 every vehicle accepted" in r.stdout


async def test_fleet_with_no_vehicle_exits_1_naming_the_link() -> None:
    fake = await FakeVehicle.start(1)  # a socket that never sends: nothing to discover
    try:
        args = parse("land", fake.url, "--wait", "0.5")
        with pytest.raises(Exception) as info:
            await run_fleet(args, io.StringIO())  # type: ignore[arg-type]
    finally:
        fake.close()
    assert "no vehicle seen within 0.5 s" in str(info.value)
    assert getattr(info.value, "exit_code", None) == 1


async def test_fleet_on_signed_vehicles_needs_the_key(tmp_path: Path) -> None:
    """A signing mock refuses our unsigned command ("no answer", exit 1); with
    ``--signing-key-file`` the same command is signed and accepted (exit 0)."""
    secret = bytes(range(32))
    key_file = tmp_path / "fleet.key"
    key_file.write_bytes(secret)
    cfg = SwarmConfig(count=2, speedup=SPEEDUP, signing_key=secret)
    async with asyncio.timeout(WALL_S), Swarm(cfg) as swarm:
        code, out = await fleet("mode", "GUIDED", *urls(swarm))
        assert code == 1 and sum("no answer" in r for r in rows(out)) == 2, out
        assert out.count("the vehicle signs its frames") == 2, out
        assert swarm.true_state().modes == ("STABILIZE",) * 2
        code, out = await fleet("mode", "GUIDED", *urls(swarm), "--signing-key-file", str(key_file))
        assert code == 0 and "2 of 2 vehicle(s) accepted" in out, out
        assert swarm.true_state().modes == ("GUIDED",) * 2

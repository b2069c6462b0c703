"""``gcs-alliance mission upload | download | clear`` against sitl_mock (the CLI runs in a
thread with its own event loop, the mock in the test's loop)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
import yaml

from gcs_alliance.cli.main import main
from gcs_alliance.mission.export import load_items
from gcs_alliance.mission.fallback import fallback_routes, vehicle_items
from gcs_alliance.mission.items import same_items
from sitl_mock import Swarm

from .conftest import SMALL, held_by, mock_swarm, small_mission
from .test_mock_round_trip import stored

pytestmark = pytest.mark.network

BROKEN = Path(__file__).parents[1] / "mission" / "broken"
FAST = ["--timeout", "0.2", "--retries", "2", "--wait", "5"]


def urls(swarm: Swarm, keys: list[int] | None = None) -> list[str]:
    return [swarm.urls(k)["pymavlink"] for k in (keys or list(swarm.keys))]


async def cli(*argv: str) -> int:
    async with asyncio.timeout(60):
        return await asyncio.to_thread(main, list(argv))


@pytest.mark.parametrize("name", ["geofence_route_leaves", "failsafe_bad_action", "not_yaml"])
async def test_invalid_file_sends_nothing(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    async with mock_swarm() as swarm:
        code = await cli("mission", "upload", str(BROKEN / f"{name}.yaml"), *urls(swarm))
        await swarm.wait_sim_time(swarm.sim_time + 1.0, timeout=5)
        assert code == 2
        err = capsys.readouterr().err
        assert "INVALID" in err and "nothing sent" in err and "Traceback" not in err
        for k in swarm.keys:
            c = swarm.counters(k)
            assert c["rx_datagrams"] == 0 and c["rx_frames"] == 0  # no link was even opened


async def test_upload_download_clear(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m = small_mission()
    routes = fallback_routes(m)
    async with mock_swarm(m) as swarm:
        code = await cli(
            "mission", "upload", str(SMALL), *urls(swarm), "--geodesy", "flat", "--failsafe"
        )
        out = capsys.readouterr()
        assert code == 0, out.err
        assert out.out.count("│ OK") == 5 and "FS_GCS_ENABLE=2" in out.out
        for s in m.sysids:
            want = vehicle_items(m, routes[s], home_item=True, geodesy="flat")
            for mtype, items in want.items():
                assert same_items(stored(swarm, s, mtype), held_by(swarm, s, mtype, items)), (
                    s,
                    mtype,
                )
            params = swarm.vehicle(s).params.values
            assert params["gcs_failsafe"] == 2 and params["gcs_timeout"] == 3
            assert params["fence_enable"] == 1 and params["fence_alt_max"] == 150

        out_file = tmp_path / "down.yaml"
        code = await cli(
            "mission", "download", *urls(swarm, [2]), "--out", str(out_file),
            "--mission", str(SMALL), "--geodesy", "flat", *FAST,
        )  # fmt: skip
        assert code == 0
        text = out_file.read_text()
        assert "command: NAV_TAKEOFF" in text and "fence_polygons:" in text
        doc = next(d for d in yaml.safe_load_all(text) if d)
        regroup = routes[2].waypoints[3]  # item 4 on ArduPilot (item 0 is home)
        assert doc["mission"][4]["north_m"] == pytest.approx(regroup.north, abs=0.05)
        assert doc["mission"][4]["east_m"] == pytest.approx(regroup.east, abs=0.05)
        assert doc["fence_polygons"][0]["inclusion"] is True
        back = load_items(text)[2]
        for mtype in (0, 1, 2):
            assert same_items(back[mtype], stored(swarm, 2, mtype))

        code = await cli("mission", "clear", *urls(swarm, [2, 3]), "--sysid", "2", *FAST)
        assert code == 0 and "vehicle 2: cleared" in capsys.readouterr().out
        assert all(stored(swarm, 2, t) == () for t in (0, 1, 2))
        assert stored(swarm, 3, 0) != ()


async def test_missing_vehicle_named(capsys: pytest.CaptureFixture[str]) -> None:
    async with mock_swarm() as swarm:
        code = await cli("mission", "upload", str(SMALL), *urls(swarm, [1, 2, 3, 4]), "--wait", "1")
        assert code == 1
        assert "vehicle(s) 5 not seen within 1 s" in capsys.readouterr().err
        # nothing uploaded: each lists its home alone, as a fresh ArduCopter does
        assert all(len(stored(swarm, s, 0)) == 1 for s in swarm.keys)


async def test_refusing_vehicle_fails_the_command(capsys: pytest.CaptureFixture[str]) -> None:
    async with mock_swarm() as swarm:
        swarm.faults(3).set(mission_fault="nack_item", mission_fault_seq=2)
        code = await cli("mission", "upload", str(SMALL), *urls(swarm), "--geodesy", "flat", *FAST)
        out = capsys.readouterr()
        assert code == 1
        assert "MAV_MISSION_ERROR" in out.out and "1 of 5 vehicle(s) failed: 3" in out.err

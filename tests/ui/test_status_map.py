"""``status --ui`` (issue 12, item 1: the map served by ``status``) over UDP on the mock swarm:
the page's live feed (SSE) shows every vehicle at finite positions that move as the mock's
do, a per-vehicle RTL through the API is acked and the mock's vehicle is in RTL, hold holds;
beyond loopback every control request without the token is refused; without ``--origin``
the map's origin is the first fix; Ctrl-C ends it cleanly (exit 0)."""

from __future__ import annotations

import asyncio
import math
import signal
import sys
from pathlib import Path
from typing import Any

import httpx2 as httpx
import numpy as np
import pytest

from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.orchestrator.watch import FleetWatch
from gcs_alliance.ui.app import make_app
from gcs_alliance.ui.seat import UiOptions, fleet_source
from gcs_alliance.ui.server import new_token
from sitl_mock import Swarm, SwarmConfig
from tests.e2e.test_fleet_cli import WALL_S, flying, speeds, until, urls
from tests.ui.helpers import sse, status_map

pytestmark = [pytest.mark.network]


async def command(client: httpx.AsyncClient, **body: Any) -> httpx.Response:
    return await client.post("/api/command", json=body)


def finite(f: dict[str, Any], n: int) -> bool:
    return len(f["sysid"]) == n and None not in f["north"] and None not in f["east"]


@pytest.mark.slow
async def test_the_map_follows_the_fleet_and_its_commands_act() -> None:
    async with asyncio.timeout(2 * WALL_S), flying(target_north=2000.0, past_north=50.0) as swarm:
        origin = swarm.cfg.origin
        async with status_map(*urls(swarm), "--origin", ",".join(map(str, origin))) as client:
            info = (await client.get("/api/info")).json()
            assert info["kind"] == "fleet" and info["mission_controls"] is False
            assert info["vehicle_actions"] == ["hold", "land", "rtl"]
            assert info["meta"]["origin"]["lat_deg"] == pytest.approx(origin[0])
            assert info["meta"]["objectives"] == []

            # flying north: every frame has the three vehicles, north grows, east stays
            frames: list[tuple[dict[str, Any], np.ndarray]] = []
            t_end = math.inf
            async with client.stream("GET", "/api/stream") as r:
                async for msg in sse(r):
                    f = msg["state"]["vehicles"]
                    if not finite(f, 3):
                        continue
                    frames.append((f, speeds(swarm)))
                    t_end = min(t_end, swarm.sim_time + 10.0)
                    if swarm.sim_time >= t_end and len(frames) >= 3:
                        break
            first, last = frames[0][0], frames[-1][0]
            assert first["sysid"] == [1, 2, 3] and first["label"] == ["0:1", "1:2", "2:3"]
            north = np.array([f["north"] for f, _ in frames])
            assert np.all(np.diff(north, axis=0) >= -0.5), north  # never back south
            assert np.all(north[-1] - north[0] >= 30.0), north  # > 3 m/s for 10 sim s
            east = np.array([f["east"] for f, _ in frames])
            assert np.all(np.abs(east[-1] - east[0]) < 2.0), east
            true_speed = frames[-1][1]
            assert np.all(np.abs(np.array(last["speed"]) - true_speed) < 0.5 + 0.05 * true_speed)
            assert all(min(h, 360.0 - h) < 5.0 for h in last["heading"]), last["heading"]
            assert last["mode"] == ["GUIDED"] * 3 and last["armed"] == [True] * 3
            assert last["link"] == ["ok"] * 3 and last["alliance"] == [-1] * 3

            # no mission: no release, no pause
            r = await command(client, kind="vehicle", sysid=1, action="release")
            assert r.status_code == 409 and "no formation" in r.json()["message"]
            r = await command(client, kind="pause")
            assert r.status_code == 409 and "no mission" in r.json()["message"]
            r = await command(client, kind="vehicle", sysid=9, action="rtl")
            assert r.status_code == 409 and "no vehicle 9" in r.json()["message"]

            # RTL of vehicle 3, acked, the mock in RTL; hold of 1, land of 2
            n_rtl = swarm.true_state().positions[2, 0]
            r = await command(client, kind="vehicle", sysid=3, action="rtl")
            assert r.status_code == 200, r.text
            assert r.json() == {
                "ok": True,
                "message": "vehicle 2:3: RTL: OK",
                "vehicles": {"3": "OK"},
            }
            assert swarm.vehicle(3).mode.name == "RTL"
            for s, action in ((1, "hold"), (2, "land")):
                r = await command(client, kind="vehicle", sysid=s, action=action)
                assert r.status_code == 200 and r.json()["vehicles"] == {str(s): "OK"}, r.text
            assert swarm.true_state().modes == ("GUIDED", "LAND", "RTL")

            since = [swarm.sim_time]

            def held(s: Swarm) -> bool:
                if speeds(s)[0] >= 0.2:
                    since[0] = s.sim_time
                return s.sim_time - since[0] >= 5.0

            await until(swarm, held, 60.0, "vehicle 1 not holding still")
            await until(swarm, lambda s: not s.true_state().armed[1], 60.0, "2 not landed")
            await until(
                swarm, lambda s: s.true_state().positions[2, 0] < n_rtl - 30.0, 60.0, "3 not home"
            )
            truth = swarm.true_state().positions
            modes = swarm.true_state().modes
            # a new stream: its first message brings every event so far; its frames show 1
            # where the mock holds it, 2 landed and disarmed, 3 flying home
            events: list[dict[str, Any]] = []
            async with client.stream("GET", "/api/stream") as r:
                async for msg in sse(r):
                    f = msg["state"]["vehicles"]
                    events += msg["events"]
                    home = f["mode"][2] == "RTL" and f["north"][2] < n_rtl - 20.0
                    if home and f["armed"][1] is False:
                        break
            pos = np.column_stack([f["north"], f["east"]])[:2]
            err = np.linalg.norm(pos - truth[:2, :2], axis=1)
            assert np.all(err < 1.0 + 0.01 * np.linalg.norm(truth[:2, :2], axis=1)), (pos, truth)
            apart = (pos[1] - pos[0]) - (truth[1, :2] - truth[0, :2])
            assert np.linalg.norm(apart) < 0.5, apart
            assert abs(f["alt"][0] - 20.0) < 1.0 and abs(f["alt"][1]) < 0.5, f["alt"]
            assert f["mode"][:2] == list(modes[:2]) and f["armed"] == [True, False, True]
    kinds = [e["kind"] for e in events]
    assert kinds.count("life_seen") == 3 and kinds.count("operator_command") == 3, kinds
    messages = [e["message"] for e in events]
    for said in (
        "vehicle 2:3: mode GUIDED -> RTL",
        "operator: vehicle 2:3: RTL: OK",
        "operator: vehicle 1:2: LAND: OK",
        "operator: vehicle 0:1: HOLD: OK",
        "vehicle 1:2: mode GUIDED -> LAND",
        "vehicle 1:2: disarmed",
    ):
        assert said in messages, (said, messages)


async def test_beyond_loopback_control_needs_the_token() -> None:
    """Bound beyond loopback (the app as ``serving`` makes it for ``--ui-host 192.0.2.1``),
    a command without the token, or with a wrong one, is refused (403) and nothing is sent;
    with it the vehicle holds. Two networks with the same sysids: each vehicle its own id."""
    cfg = SwarmConfig(count=4, networks=2, speedup=10.0)  # sysids 1, 2 on each network
    token = new_token("192.0.2.1")
    assert token is not None
    async with asyncio.timeout(WALL_S), Swarm(cfg) as swarm, Network(NetworkConfig()) as net:
        names: dict[int, str] = {}
        watch = FleetWatch(net, names)
        watch.attach()
        all_seen = asyncio.Event()
        net.on_vehicle(lambda v: all_seen.set() if len(watch.ids) == 4 else None)
        for n in swarm.network_urls():
            names[(await net.add_link(n["pymavlink"])).id] = n["name"]
        async with asyncio.timeout(30):
            await all_seen.wait()
        # ArduCopter refuses GUIDED until its EKF has a position ("requires position")
        await until(swarm, lambda s: s.vehicle(1001).ready, 30.0, "net2/1 not ready")
        app = make_app(fleet_source(watch, UiOptions(host="192.0.2.1")), token=token)
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://192.0.2.1") as c:
            hold = {"kind": "vehicle", "sysid": 1, "action": "hold"}
            for headers in ({}, {"X-GCS-Token": ""}, {"X-GCS-Token": token + "x"}):
                r = await c.post("/api/command", json=hold, headers=headers)
                assert r.status_code == 403 and token not in r.text
                assert (await c.get("/api/state", headers=headers)).status_code == 403
            assert set(swarm.true_state().modes) == {"STABILIZE"}  # nothing was sent
            ok = {"X-GCS-Token": token}
            f = (await c.get("/api/state", headers=ok)).json()["vehicles"]
            assert sorted(f["label"]) == ["net1/1", "net1/2", "net2/1", "net2/2"]
            assert len(set(f["sysid"])) == 4
            by_label = dict(zip(f["label"], f["sysid"], strict=True))
            target = by_label["net2/1"]
            r = await c.post("/api/command", json={**hold, "sysid": target}, headers=ok)
            assert r.status_code == 200 and r.json()["ok"], r.text
            assert r.json()["message"] == "vehicle net2/1: HOLD: OK"
        modes = dict(zip(swarm.cfg.vehicle_keys(), swarm.true_state().modes, strict=True))
        assert modes == {1: "STABILIZE", 2: "STABILIZE", 1001: "GUIDED", 1002: "STABILIZE"}


async def test_ctrl_c_ends_the_map_cleanly_and_the_origin_is_the_first_fix(
    tmp_path: Path,
) -> None:
    """``gcs-alliance status URL... --ui`` as a process: without ``--origin`` the vehicles
    are placed about the first fix heard (the mock stands them 20 m apart east, on the
    ground); SIGINT ends it with exit 0, no traceback, the links' counts printed."""
    cfg = SwarmConfig(count=3, speedup=5.0)
    stdout = tmp_path / "stdout.txt"
    async with asyncio.timeout(2 * WALL_S), Swarm(cfg) as swarm:  # a process to start, too
        with stdout.open("w") as out:
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "gcs_alliance", "status", *urls(swarm),
                "--ui", "--ui-port", "0",
                stdout=out, stderr=asyncio.subprocess.PIPE,
            )  # fmt: skip
        try:
            assert proc.stderr is not None
            err = b""
            while b"map at " not in err:
                line = await proc.stderr.readline()
                assert line, f"exited before the map: {err.decode()}"
                err += line
            url = err.decode().split("map at ", 1)[1].split()[0]
            rest = asyncio.create_task(proc.stderr.read())
            async with (
                httpx.AsyncClient(base_url=url, timeout=60) as client,
                client.stream("GET", "/api/stream") as r,
            ):
                events: list[dict[str, Any]] = []
                async for msg in sse(r):
                    f, state = msg["state"]["vehicles"], msg["state"]
                    events += msg["events"]
                    if finite(f, 3) and state["origin"] is not None:
                        break
            proc.send_signal(signal.SIGINT)
            async with asyncio.timeout(60):
                code = await proc.wait()
                err += await rest
        finally:
            if proc.returncode is None:
                proc.kill()
                await proc.wait()
        truth = swarm.true_state().positions
    text = err.decode()
    assert code == 0, text
    assert "Traceback" not in text and "interrupted" not in text, text
    assert stdout.read_text().count("rx ") == 3  # one line per link at the end
    # the origin: the first fix heard, of whichever vehicle had one first (the map_origin
    # event names it); every vehicle about it, at its home altitude
    (said,) = [e["message"] for e in events if e["kind"] == "map_origin"]
    k = f["label"].index(said.split("vehicle ", 1)[1].split("'s first fix")[0])
    pos = np.column_stack([f["north"], f["east"], f["alt"]])
    want = truth - truth[k]
    want[:, 2] = -want[:, 2]
    np.testing.assert_allclose(pos, want, atol=0.3 + 0.01 * 40)
    assert state["origin"]["lat_deg"] == pytest.approx(cfg.origin[0], abs=1e-6)  # due east


def test_once_and_ui_exclude_each_other(capsys: pytest.CaptureFixture[str]) -> None:
    from gcs_alliance.cli.main import main

    assert main(["status", "udpin:127.0.0.1:0", "--once", "--ui"]) == 2
    err = capsys.readouterr().err
    assert "--once prints one table and exits; --ui serves the map" in err
    assert err.count("\n") == 1

"""On a mission over two MAVLink networks that share sysids, the life cycle's, the outages' and
reclaim's events name each vehicle by its id in the mission (``1000 k + sysid`` on the k-th
network) as the phase machine's do, never by its sysid on its own network (issues 11/13:
``net2/4`` was recorded as ``"sysid": 4``, which the run record then credited to ``net1/4``);
the run record resolves those ids to each vehicle's network, sysid there and label. No
sockets: a real Fleet, the loop's parts fed by hand."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gcs_alliance.core.phases import Event
from gcs_alliance.fleet.lifecycle import Life
from gcs_alliance.fleet.state import VehicleKey
from gcs_alliance.mission.load import parse_mission
from gcs_alliance.mission.model import Mission, Reclaim
from gcs_alliance.orchestrator.control_loop import LoopSpec
from gcs_alliance.orchestrator.flight import stop_report
from gcs_alliance.orchestrator.lifecycle import Lives
from gcs_alliance.orchestrator.reclaim import Reclaimer
from gcs_alliance.record.run import RunWriter, mission_meta, read_run
from tests.orchestrator.test_lives import RTL, FakeNet, _lives, _telemetry
from tests.orchestrator.test_reclaim import LOITER, FakeCommands

COPTERS = Path(__file__).resolve().parents[2] / "configs" / "copters_five.yaml"
# (link, sysid) of each fleet member: sysid 4 on both networks
LINKS = ((1, 2, 4), (4, 5))
NET2_4 = 3  # its row (fleet[3])


def _shared_sysids() -> Mission:
    """copters_five on two networks, ``net1`` with sysids 1, 2, 4 and ``net2`` with 4, 5."""
    doc = yaml.safe_load(COPTERS.read_text())
    doc["networks"] = {"net1": "udpout:127.0.0.1:9", "net2": "udpout:127.0.0.1:10"}
    for v, net, sysid in zip(
        doc["fleet"], ["net1"] * 3 + ["net2"] * 2, [1, 2, 4, 4, 5], strict=True
    ):
        v["network"], v["sysid"] = net, sysid
    return parse_mission(doc, "copters_five, sysid 4 on both networks")


def _flying(lives: Lives) -> None:
    """Every row seen at mission time 0 and flown by the loop."""
    n = len(lives.keys)
    lives.observe_tick(0.0, np.zeros(n), 0.0, np.ones(n, dtype=bool))
    lives.in_formation[:] = True
    lives.observe(0.0)


def _rig() -> tuple[Mission, FakeNet, Lives, list[Event]]:
    mission = _shared_sysids()
    assert mission.ids == (1, 2, 4, 1004, 1005)
    net, lives, events, _ = _lives(links=LINKS, ids=list(mission.ids), labels=mission.labels())
    _flying(lives)
    assert lives.states == [Life.IN_FORMATION] * 5
    return mission, net, lives, events


def test_life_events_name_the_vehicle_by_its_mission_id_and_label() -> None:
    _, net, lives, events = _rig()
    # each vehicle's way into the formation: three events, under five distinct ids
    by_id: dict[int, list[str]] = {}
    for e in events:
        by_id.setdefault(e.data["sysid"], []).append(e.kind)
    assert sorted(by_id) == [1, 2, 4, 1004, 1005]
    assert all(k == ["life_ready", "life_guided", "life_in_formation"] for k in by_id.values())
    ready = next(e for e in events if e.data["sysid"] == 1004)
    assert ready.kind == "life_ready" and ready.message.startswith("vehicle net2/4: ready (")
    events.clear()
    # someone switches net2's vehicle 4 to RTL: its event is 1004's, not net1/4's
    _telemetry(net, VehicleKey(1, 4), mode=RTL)
    lives.on_status(NET2_4, 3.0)
    (e,) = events
    assert (e.kind, e.data["sysid"]) == ("life_left", 1004)
    assert e.message == "vehicle net2/4: left (mode changed to RTL)"
    assert lives.states[2] is Life.IN_FORMATION and lives.states[NET2_4] is Life.LEFT


def test_an_outage_of_one_network_names_its_vehicles_by_mission_id() -> None:
    _, net, lives, events = _rig()
    events.clear()
    net.t += 6.0  # net2's link quiet for 6 s (past the 5 s loss time); net1 talks
    for s in LINKS[0]:
        _telemetry(net, VehicleKey(0, s))
    lives.watch_outages(0.1, net.t, np.array([6.0, 6.0, 6.0, 0.0, 0.0]))
    (e,) = events
    assert e.kind == "outage_start" and e.data["link"].startswith("link 1 ")
    assert e.data["sysids"] == [1004, 1005]
    assert lives.covered.tolist() == [False, False, False, True, True]


def test_reclaim_events_name_the_vehicle_by_its_mission_id() -> None:
    mission = _shared_sysids()
    net, lives, events, _ = _lives(links=LINKS, ids=list(mission.ids), labels=mission.labels())
    net.commands = FakeCommands(net)  # type: ignore[attr-defined]
    tasks: list[Any] = []
    reclaimer = Reclaimer(
        lives, Reclaim(modes=("LOITER",), after_s=1.0), events.append, tasks.append
    )
    _flying(lives)
    events.clear()
    _telemetry(net, VehicleKey(1, 4), mode=LOITER)
    lives.on_status(NET2_4, 2.0)
    reclaimer.tick(3.0)
    assert [(e.kind, e.data["sysid"]) for e in events] == [
        ("life_left", 1004),
        ("reclaim_started", 1004),
    ]
    assert (
        events[1].message == "vehicle net2/4: taking it back from LOITER after 1.0 s out (1 of 1)"
    )
    for t in tasks:
        t.close()  # the command itself is test_reclaim.py's


def test_the_run_record_resolves_the_ids_to_network_sysid_and_label(tmp_path: Path) -> None:
    mission, net, lives, events = _rig()
    _telemetry(net, VehicleKey(1, 4), mode=RTL)
    lives.on_status(NET2_4, 3.0)
    net.t += 6.0
    for s in LINKS[0]:
        _telemetry(net, VehicleKey(0, s))
    lives.watch_outages(3.1, net.t, np.array([6.0, 6.0, 6.0, 0.0, 0.0]))
    with RunWriter(tmp_path, mission_meta(mission, "gcs")) as w:
        w.write_events(events)
    recorded = read_run(tmp_path).events
    left = next(e for e in recorded if e["kind"] == "life_left")
    assert (left["sysid"], left["network"], left["vehicle_sysid"], left["vehicle"]) == (
        1004,
        "net2",
        4,
        "net2/4",
    )
    # net1's vehicle 4 keeps its own events, under its own label
    net1_4 = [e for e in recorded if e["kind"].startswith("life_") and e["sysid"] == 4]
    assert [e["kind"] for e in net1_4] == ["life_ready", "life_guided", "life_in_formation"]
    assert all(e["vehicle"] == "net1/4" and e["network"] == "net1" for e in net1_4)
    # the outage of net2's link lists its vehicles by id and by label
    start = next(e for e in recorded if e["kind"] == "outage_start")
    assert start["sysids"] == [1004, 1005] and start["vehicles"] == ["net2/4", "net2/5"]


def test_one_network_events_and_record_are_as_before(tmp_path: Path) -> None:
    """Without networks a vehicle's id is its sysid: the same events, nothing added."""
    doc = yaml.safe_load(COPTERS.read_text())
    mission = parse_mission(doc, "copters_five")
    assert LoopSpec.from_mission(mission).labels == ("1", "2", "3", "4", "5")
    net, lives, events, _ = _lives(links=((1, 2),), ids=[1, 2], labels=["1", "2"])
    _flying(lives)
    net.t += 6.0
    lives.watch_outages(0.1, net.t, np.zeros(2))
    assert events[0].message.startswith("vehicle 1: ready")
    assert events[-1].kind == "outage_start" and events[-1].data["sysids"] == [1, 2]
    with RunWriter(tmp_path, mission_meta(mission, "gcs")) as w:
        w.write_events(events)
    lines = (tmp_path / "events.jsonl").read_text().splitlines()
    recorded = [json.loads(ln) for ln in lines]
    assert recorded[-1] == {
        "time_s": 0.1,
        "kind": "outage_start",
        "message": events[-1].message,
        "link": "link 0 (udpout:127.0.0.1:14550)",
        "sysids": [1, 2],
        "duration_s": 6.0,
    }
    assert all("vehicle" not in e and "network" not in e for e in recorded)


def test_the_stop_report_names_each_vehicle_by_its_label() -> None:
    """Ctrl-C's report (orchestrator/flight.py) on two networks sharing sysid 4: one line per
    vehicle, each by its own label (both said "vehicle 4" before)."""
    mission = _shared_sysids()
    net, lives, _, _ = _lives(links=LINKS, ids=list(mission.ids), labels=mission.labels())
    told = {k: "OK" for k in lives.keys[:4]}
    lines = stop_report(
        net,  # type: ignore[arg-type]
        lives.keys,
        told,
        ("udpout:127.0.0.1:9",),
        lives.keys[:4],
        mission.labels(),
    )
    assert lines[2:5] == [
        "stopped: vehicle net1/4: commanded BRAKE, now GUIDED, armed",
        "stopped: vehicle net2/4: commanded BRAKE, now GUIDED, armed",
        "stopped: vehicle net2/5: not commanded (it left), now GUIDED",
    ]

"""Issue 15: the ground station sets a PX4 fixed wing's airspeed by writing FW_AIRSPD_TRIM (PX4
autosaves it); at the end of the run every aircraft's own value is written back, here after
a short flight on the mock's PX4 fixed-wing personality ended by Ctrl-C, SIGTERM (the task
cancelled as cli/signals.py does) or by the operator
(the completed paper flight is checked in test_fixed_wing_over_udp.py)."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import pytest

from gcs_alliance.cli.demo import fly_on_mock
from gcs_alliance.errors import TERMINATED
from gcs_alliance.orchestrator.control_loop import ControlLoop
from gcs_alliance.orchestrator.options import FlightOptions
from tests.e2e.conftest import SPEEDUP, paper

pytestmark = [pytest.mark.network, pytest.mark.timeout(600)]

#: the aircraft's own trim before the run: not the mock's default (15), and none of the
#: values the law asks (11.1-16.7 m/s, V + a x 0.5 s) is likely to be exactly it
OWN_TRIM = 13.7
SYSIDS = (1, 2, 3, 4, 5)
STOP_AT_S = 15.0  # mission seconds flown before the stop
WALL_TIMEOUT_S = 300.0


def _trims(swarm: Any) -> dict[int, float]:
    return {k: swarm.vehicle(k).params.values["cruise_speed"] for k in SYSIDS}


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm", "operator"])
def test_own_trim_put_back_after_a_stopped_flight(tmp_path: Path, how: str) -> None:
    swarms: list[Any] = []
    loops: list[ControlLoop] = []
    said: list[str] = []
    during: dict[int, float] = {}
    reached = asyncio.Event()

    def setup(swarm: Any) -> None:
        swarms.append(swarm)
        for k in SYSIDS:
            swarm.vehicle(k).params.values["cruise_speed"] = OWN_TRIM
            swarm.vehicle(k).apply_params()

    def on_tick(t: float, _decision: Any) -> None:
        if t >= STOP_AT_S and not reached.is_set():
            during.update(_trims(swarms[0]))  # what the flight left before the stop
            reached.set()
            if how == "operator":
                loops[0].stop("test: seen enough")

    def on_loop(loop: ControlLoop | None) -> None:
        if loop is not None:
            loops.append(loop)

    options = FlightOptions(urls=(), out_dir=tmp_path, discover_timeout_s=20.0)

    async def go() -> None:
        async with asyncio.timeout(WALL_TIMEOUT_S):
            flight = asyncio.ensure_future(fly_on_mock(
                paper(), tmp_path, speedup=SPEEDUP, autopilot="px4", fixed_wing="plane",
                options=options, setup=setup, say=said.append, on_tick=on_tick,
                on_loop=on_loop,
            ))  # fmt: skip
            waiter = asyncio.ensure_future(reached.wait())
            await asyncio.wait({flight, waiter}, return_when=asyncio.FIRST_COMPLETED)
            assert reached.is_set(), flight.exception() if flight.done() else "not reached"
            waiter.cancel()
            if how != "operator":
                # what asyncio.run does on Ctrl-C; cli/signals.py on SIGTERM
                flight.cancel(TERMINATED if how == "sigterm" else None)
                with pytest.raises(asyncio.CancelledError):
                    await flight
            else:
                result, _ = await flight
                assert not result.completed

    asyncio.run(go())
    assert all(swarms[0].vehicle(k).p.plane for k in SYSIDS)
    # the flight did write the trim (else this test could not fail) ...
    assert any(abs(v - OWN_TRIM) > 1e-3 for v in during.values()), during
    # ... and every aircraft has its own value again
    assert _trims(swarms[0]) == {k: pytest.approx(OWN_TRIM) for k in SYSIDS}
    before = f"FW_AIRSPD_TRIM before the run: vehicle 1 {OWN_TRIM:g} m/s, vehicle 2"
    assert any(x.startswith(before) for x in said), said
    put_back = [x for x in said if x.startswith("FW_AIRSPD_TRIM put back: ")]
    assert put_back == [
        "FW_AIRSPD_TRIM put back: " + ", ".join(f"vehicle {k} {OWN_TRIM:g} m/s" for k in SYSIDS)
    ], said
    summary = json.loads((tmp_path / "summary.json").read_text())
    trim = summary["airspeed_trim"]
    assert trim["failed"] == {}
    assert trim["restored"] == {str(k): pytest.approx(OWN_TRIM) for k in SYSIDS}
    assert summary["gcs"]["fixed_wing"]["airspeed_trim_sent"] > 0
    failure = {"ctrl-c": "interrupted", "sigterm": TERMINATED}.get(how)
    assert summary.get("failure") == failure

"""A real browser on the live map during a demo flight (issue 12, acceptance): headless
Chromium from Debian's packages (``apt-get install chromium chromium-driver``) driven by
selenium. The page shows five vehicles, two alliances after the split with their leader marks,
and the event log; pause and abort from the page act on the mock (every vehicle holds, then
returns to launch). A screenshot is kept in the test's tmp directory.

Without the browser the test is skipped, except in CI (``CI=true``), where it fails."""

from __future__ import annotations

import asyncio
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import pytest

from gcs_alliance.ui.seat import UiOptions, live_source, serving
from tests.e2e.conftest import paper
from tests.ui.helpers import Seat, fly_seated, status_map

pytestmark = [pytest.mark.network, pytest.mark.slow]

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
WAIT_S = 90.0
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1400,900",
)


def _browser_or_skip() -> None:
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if shutil.which(p) is None]
    if not missing:
        return
    why = f"{', '.join(missing)} missing: apt-get install -y chromium chromium-driver"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"CI needs the browser tests: {why}")
    pytest.skip(why)


def _driver(profile: str) -> Any:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for f in (*FLAGS, f"--user-data-dir={profile}"):
        opts.add_argument(f)
    return webdriver.Chrome(options=opts, service=Service(CHROMEDRIVER))


def _wait(driver: Any, ok: Any, what: str) -> Any:
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(driver, WAIT_S, poll_frequency=0.2).until(ok, message=what)


def _page_after_split(driver: Any, url: str, shot: Path) -> dict[str, Any]:
    from selenium.webdriver.common.by import By

    driver.get(url)
    _wait(driver, lambda d: len(d.find_elements(By.CSS_SELECTOR, ".veh")) == 5, "5 vehicles")

    def split(d: Any) -> bool:
        alliances = {
            e.get_attribute("data-alliance") for e in d.find_elements(By.CSS_SELECTOR, ".veh")
        }
        leaders = d.find_elements(By.CSS_SELECTOR, ".veh.leader")
        formed = [e for e in d.find_elements(By.CSS_SELECTOR, "#events li.alliance_formed")]
        # the first split leaves the cruise group beside alliance 1: wait for both objectives'
        return len(formed) == 2 and len(alliances - {"-1"}) == 2 and len(leaders) == 2

    _wait(driver, split, "two alliances formed, two leaders")
    events = [e.text for e in driver.find_elements(By.CSS_SELECTOR, "#events li")]
    rows = driver.find_elements(By.CSS_SELECTOR, "#vehicles tbody tr")
    driver.save_screenshot(str(shot))
    return {
        "events": events,
        "rows": len(rows),
        "alliances": driver.find_element(By.ID, "alliances").text,
        "leaders": [
            e.get_attribute("data-sysid")
            for e in driver.find_elements(By.CSS_SELECTOR, ".veh.leader")
        ],
    }


def _command(driver: Any, button: str, expect: str) -> str:
    from selenium.webdriver.common.by import By

    driver.find_element(By.ID, button).click()
    _wait(driver, lambda d: d.find_element(By.ID, "confirm").is_displayed(), "a confirmation")
    driver.find_element(By.ID, "confirm-yes").click()
    _wait(driver, lambda d: expect in d.find_element(By.ID, "toast").text, expect)
    text: str = driver.find_element(By.ID, "toast").text
    return text


async def test_the_map_shows_the_flight_and_its_controls_act(tmp_path: Path) -> None:
    _browser_or_skip()
    mission = paper()
    seat = Seat(mission)
    source = live_source(seat.operator, mission, UiOptions(port=0))
    profile = tempfile.mkdtemp(prefix="chromium-", dir=tmp_path)
    driver = await asyncio.to_thread(_driver, profile)
    try:
        async with serving(source, UiOptions(port=0), announce=lambda _: None) as server:
            flight = asyncio.create_task(fly_seated(seat, mission, tmp_path / "run"))
            try:
                shot = tmp_path / "map.png"
                seen = await asyncio.to_thread(_page_after_split, driver, server.url, shot)
                assert seen["rows"] == 5
                assert seen["alliances"] == "2"
                assert shot.stat().st_size > 10_000
                assert any("mission started" in e for e in seen["events"])
                assert sum("alliance" in e and "for" in e for e in seen["events"]) == 2
                msg = await asyncio.to_thread(_command, driver, "btn-pause", "paused")
                assert "5 vehicle(s) hold" in msg
                assert set(seat.modes().values()) == {
                    "GUIDED"
                }  # hold: GUIDED with a position target
                msg = await asyncio.to_thread(_command, driver, "btn-abort-rtl", "abort")
                assert set(seat.modes().values()) == {"RTL"}
                async with asyncio.timeout(60):
                    result = await flight
                assert not result.completed
            finally:
                flight.cancel()
    finally:
        await asyncio.to_thread(driver.quit)
    kinds = [e.kind for e in seat.events if e.kind == "operator_command"]
    assert len(kinds) == 2


def _status_page(driver: Any, url: str, shot: Path) -> dict[str, Any]:
    from selenium.webdriver.common.by import By

    driver.get(url)

    def placed(d: Any) -> bool:  # three vehicles on the map, framed about the first fix
        on_map = d.execute_script(
            "const s = window.gcs.state; return document.querySelectorAll('.veh').length === 3"
            " && s !== null && s.origin !== null && !s.vehicles.north.includes(null)"
        )
        return bool(on_map) and d.find_element(By.ID, "count").text == "3"

    _wait(driver, placed, "3 vehicles on the map")
    driver.save_screenshot(str(shot))
    rows = driver.find_elements(By.CSS_SELECTOR, "#vehicles tbody tr")
    return {
        "count": driver.find_element(By.ID, "count").text,
        "rows": [r.find_element(By.CSS_SELECTOR, "td").text for r in rows],
        "buttons": [
            [b.get_attribute("data-act") for b in r.find_elements(By.CSS_SELECTOR, "button")]
            for r in rows
        ],
        "controls_shown": driver.find_element(By.ID, "controls").is_displayed(),
        "events": [e.text for e in driver.find_elements(By.CSS_SELECTOR, "#events li")],
    }


async def test_the_status_map_shows_every_vehicle(tmp_path: Path) -> None:
    """``status --ui`` on three mock vehicles on the ground: the page's "no mission" mode
    shows three vehicles, each with hold / land / rtl only, no mission controls."""
    from sitl_mock import Swarm, SwarmConfig

    _browser_or_skip()
    profile = tempfile.mkdtemp(prefix="chromium-", dir=tmp_path)
    driver = await asyncio.to_thread(_driver, profile)
    try:
        async with asyncio.timeout(2 * WAIT_S), Swarm(SwarmConfig(count=3, speedup=5.0)) as swarm:
            urls = [swarm.urls(k)["pymavlink"] for k in swarm.keys]
            async with status_map(*urls) as client:
                shot = tmp_path / "status.png"
                seen = await asyncio.to_thread(_status_page, driver, str(client.base_url), shot)
    finally:
        await asyncio.to_thread(driver.quit)
    assert seen["count"] == "3"
    assert seen["rows"] == ["0:1", "1:2", "2:3"]
    assert seen["buttons"] == [["hold", "land", "rtl"]] * 3
    assert not seen["controls_shown"]
    assert sum("seen" in e for e in seen["events"]) == 3
    assert shot.stat().st_size > 5_000

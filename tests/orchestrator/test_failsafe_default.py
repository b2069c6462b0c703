"""Issue 11, item 7: the GCS-loss failsafe is on by default, and our heartbeat follows the
vehicles' clock."""

from __future__ import annotations

from gcs_alliance.missionproto.protocol import failsafe_params
from gcs_alliance.orchestrator.failsafe import clock_rate, describe_failsafe, with_default_failsafe
from tests.e2e.conftest import paper


def test_default_failsafe_is_rtl_as_real_autopilots_take_it() -> None:
    """RTL with or without fallback routes: ArduCopter 4.x refuses to arm with FS_GCS_ENABLE 2
    ("continue the mission"), and PX4's NAV_DLL_ACT has no such value."""
    m = paper()
    assert m.failsafe is None
    on = with_default_failsafe(m)
    assert on.failsafe is not None and on.failsafe.on_gcs_loss == "rtl"
    names = {p.name: p.value for p in failsafe_params(on, 3)}
    assert names["FS_GCS_ENABLE"] == 1 and names["FS_GCS_TIMEOUT"] == 5.0
    assert {p.name: p.value for p in failsafe_params(on, 12)}["NAV_DLL_ACT"] == 2  # PX4 Return
    rtl = with_default_failsafe(m)
    assert rtl.failsafe is not None and rtl.failsafe.on_gcs_loss == "rtl"
    assert with_default_failsafe(m, enabled=False).failsafe is None
    assert "by default" in describe_failsafe(on, default=True)
    assert "left as" in describe_failsafe(m, default=True)


def test_the_mission_files_failsafe_wins() -> None:
    own = with_default_failsafe(paper())
    assert with_default_failsafe(own) is own


def test_clock_rate() -> None:
    assert clock_rate([(0.0, 10.0), (1.0, 30.0)]) == 20.0
    assert clock_rate([(0.0, 10.0)]) is None
    assert clock_rate([(0.0, 10.0), (1.0, 5.0)]) is None  # a reboot
    assert clock_rate([(0.0, 10.0), (0.1, 12.0)]) is None  # too short to tell

"""``gcs-alliance mission generate``: N vehicles on K networks, a valid mission file."""

from __future__ import annotations

import collections
from pathlib import Path

import pytest

from gcs_alliance.cli.main import main
from gcs_alliance.mission import load_mission
from gcs_alliance.mission.generate import generate
from gcs_alliance.mission.load import parse_mission


def test_thousand_vehicles_on_four_networks_validate(tmp_path: Path) -> None:
    out = tmp_path / "m.yaml"
    assert main(["mission", "generate", "--count", "1000", "--networks", "4", "-o", str(out)]) == 0
    m = load_mission(out)
    assert len(m.fleet) == 1000
    assert list(m.networks) == ["net1", "net2", "net3", "net4"]
    per = collections.Counter(m.network_of(i) for i in range(1000))
    assert per == {"net1": 250, "net2": 250, "net3": 250, "net4": 250}
    assert sorted(v.sysid for i, v in enumerate(m.fleet) if m.network_of(i) == "net3") == list(
        range(1, 251)
    )
    assert len(set(m.ids)) == 1000 and max(m.ids) == 3250
    assert sum(o.required_uavs for o in m.objectives) == 500
    # one line per vehicle: the file stays about 1000 lines, not 4000
    assert 1000 < len(out.read_text().splitlines()) < 1100
    assert main(["mission", "validate", str(out)]) == 0


def test_one_network_has_no_networks_section() -> None:
    m = parse_mission(generate(30))
    assert m.networks == {} and m.ids == tuple(range(1, 31))


def test_urls_and_uneven_split() -> None:
    m = parse_mission(generate(10, 3, urls=["udpin:127.0.0.1:1", "udpin:127.0.0.1:2", "x:3"]))
    assert [m.networks[n].urls for n in m.networks] == [
        ("udpin:127.0.0.1:1",), ("udpin:127.0.0.1:2",), ("x:3",)
    ]  # fmt: skip
    assert [m.network_of(i) for i in range(10)].count("net3") == 2  # 4 + 4 + 2


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["-n", "1000", "-k", "3"], "334 per network, more than 255 sysids: give --networks 4"),
        (["-n", "1"], "--count must be at least 2"),
        (["-n", "4", "-k", "5"], "--networks 5 is more than --count 4"),
        (["-n", "4", "-k", "2", "--url", "udpin:127.0.0.1:1"], "1 URL(s) for 2 network(s)"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["mission", "generate", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err

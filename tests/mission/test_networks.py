"""Vehicle identity beyond 255 (issue 13): (network, sysid) in the mission file."""

from __future__ import annotations

import copy
import hashlib
from pathlib import Path
from typing import Any

import pytest
import yaml

from gcs_alliance.cli.main import main
from gcs_alliance.errors import MissionFileError
from gcs_alliance.mission import load_mission
from gcs_alliance.mission.load import parse_mission

CONFIGS = Path(__file__).parents[2] / "configs"
PAPER = CONFIGS / "paper_drones2022.yaml"


def _paper() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(PAPER.read_text())
    return data


def _two_networks() -> dict[str, Any]:
    """The paper's five vehicles on two networks, sysids 1, 2, 3 and 1, 2."""
    data = _paper()
    data["networks"] = {"north": "udpin:127.0.0.1:14550", "south": ["udpin:127.0.0.1:14560"]}
    for i, v in enumerate(data["fleet"]):
        v["network"] = "north" if i < 3 else "south"
        v["sysid"] = i + 1 if i < 3 else i - 2
    return data


def _error(data: dict[str, Any]) -> str:
    with pytest.raises(MissionFileError) as err:
        parse_mission(data, "test.yaml")
    return str(err.value)


MISSIONS = [p for p in sorted(CONFIGS.glob("*.yaml")) if not p.name.startswith("study")]


@pytest.mark.parametrize("path", MISSIONS, ids=lambda p: p.name)
def test_existing_configs_stay_valid_on_one_network(path: Path) -> None:
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    m = load_mission(path)
    assert m.networks == {}
    assert m.ids == tuple(v.sysid for v in m.fleet)  # one network: ids are the sysids
    assert m.labels() == tuple(str(v.sysid) for v in m.fleet)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before


def test_paper_config_file_is_unchanged_by_the_networks_field() -> None:
    # the file does not mention networks and needs no edit: same text as committed
    assert "network" not in PAPER.read_text()
    assert load_mission(PAPER).sysids == (1, 2, 3, 4, 5)


def test_two_networks_give_unique_ids_and_labels() -> None:
    m = parse_mission(_two_networks())
    assert [v.sysid for v in m.fleet] == [1, 2, 3, 1, 2]
    assert m.ids == (1, 2, 3, 1001, 1002)
    assert m.labels() == ("north/1", "north/2", "north/3", "south/1", "south/2")
    assert m.networks["north"].urls == ("udpin:127.0.0.1:14550",)
    assert m.networks["south"].urls == ("udpin:127.0.0.1:14560",)
    assert m.vehicle(1002) is m.fleet[4]


def test_one_declared_network_is_every_vehicles_default() -> None:
    data = _paper()
    data["networks"] = {"radio": {"urls": ["serial:/dev/ttyUSB0:57600"]}}
    m = parse_mission(data)
    assert [m.network_of(i) for i in range(5)] == ["radio"] * 5
    assert m.ids == (1, 2, 3, 4, 5)
    assert m.labels()[0] == "1"


def test_same_sysid_on_one_network_names_both_vehicles_and_the_network() -> None:
    data = _two_networks()
    data["fleet"][4]["sysid"] = 1
    msg = _error(data)
    assert "fleet: duplicate sysid 1 on network 'south' (fleet[3] and fleet[4])" in msg


def test_undeclared_network_names_the_vehicle_and_the_declared_ones() -> None:
    data = _two_networks()
    data["fleet"][2]["network"] = "east"
    msg = _error(data)
    assert "fleet[2] (sysid 3): network 'east' is not declared; networks: north, south" in msg


def test_network_without_networks_section_is_refused() -> None:
    data = _paper()
    data["fleet"][0]["network"] = "north"
    msg = _error(data)
    assert "fleet[0] (sysid 1): network 'north' is not declared" in msg
    assert "no networks section" in msg


def test_vehicle_without_network_among_several_is_refused() -> None:
    data = _two_networks()
    del data["fleet"][1]["network"]
    msg = _error(data)
    assert "fleet[1] (sysid 2): no network; the file declares 2 (north, south)" in msg


def test_unused_network_and_url_mix_and_empty_urls_are_refused() -> None:
    data = _two_networks()
    data["networks"]["spare"] = "udpin:127.0.0.1:14570"
    assert "network 'spare' has no vehicle" in _error(data)
    data = _two_networks()
    data["fleet"][0]["url"] = "udpout:127.0.0.1:14541"
    assert "fleet[0] (sysid 1): url and networks do not mix" in _error(data)
    data = _two_networks()
    data["networks"]["north"] = []
    assert "networks.north.urls: must have at least 1 item(s)" in _error(data)
    data = _two_networks()
    data["networks"]["bad name!"] = data["networks"].pop("north")
    assert "networks" in _error(data)


def test_validate_command_reports_the_network_error_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = copy.deepcopy(_two_networks())
    data["fleet"][3]["network"] = "west"
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["mission", "validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "fleet[3] (sysid 1): network 'west' is not declared" in err
    assert "Traceback" not in err
    path.write_text(yaml.safe_dump(_two_networks()))
    assert main(["mission", "validate", str(path)]) == 0


def test_run_refuses_unknown_network_and_bare_urls_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(_two_networks()))
    out = str(tmp_path / "run")
    argv = ["run", "--mission", str(path), "--out", out, "--quiet", "--no-ui"]
    assert main([*argv, "--network", "west=udpin:127.0.0.1:0"]) == 2
    err = capsys.readouterr().err
    assert "the mission has no network 'west' (it has north, south)" in err
    assert main([*argv, "udpout:127.0.0.1:14540"]) == 2
    assert "give a network's URL as --network NAME=URL" in capsys.readouterr().err
    assert main([*argv, "--network", "north=udpout:127.0.0.1:notaport"]) == 2
    assert "notaport" in capsys.readouterr().err
    paper = ["run", "--mission", str(PAPER), "--out", out, "--quiet", "--no-ui"]
    assert main([*paper, "--network", "north=udpin:127.0.0.1:0"]) == 2
    assert "declares no networks" in capsys.readouterr().err

"""Mission files: every broken file is refused with its field path, exit 2, no traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gcs_alliance.cli.main import main
from gcs_alliance.errors import MissionFileError
from gcs_alliance.mission import load_mission

ROOT = Path(__file__).resolve().parents[2]
BROKEN = sorted((Path(__file__).parent / "broken").glob("*.yaml"))
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))


def _expected(path: Path) -> str:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: ")
    return first.removeprefix("# expect: ")


def test_there_are_broken_files() -> None:
    assert len(BROKEN) >= 15


@pytest.mark.parametrize("path", BROKEN, ids=[p.stem for p in BROKEN])
def test_broken_file_refused_with_path_and_rule(
    path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["mission", "validate", str(path)])
    out = capsys.readouterr()
    assert code == 2
    assert _expected(path) in out.err
    assert "Traceback" not in out.err + out.out
    assert "INVALID" in out.err


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_shipped_configs_are_valid(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["mission", "validate", str(path)]) == 0
    assert "OK" in capsys.readouterr().out


def test_every_error_is_reported_at_once(tmp_path: Path) -> None:
    text = (ROOT / "configs" / "paper_drones2022.yaml").read_text()
    text = text.replace("required_uavs: 3", "required_uavs: 0").replace(
        "d_wing_m: 6.0", "d_wing_m: -1"
    )
    bad = tmp_path / "two.yaml"
    bad.write_text(text)
    with pytest.raises(MissionFileError) as info:
        load_mission(bad)
    paths = {e.path for e in info.value.errors}
    assert {"objectives[0].required_uavs", "parameters.d_wing_m"} <= paths


def test_eq5_message_names_both_sides(tmp_path: Path) -> None:
    text = (ROOT / "configs" / "paper_drones2022.yaml").read_text()
    bad = tmp_path / "eq5.yaml"
    bad.write_text(text.replace("d_expect_m: 290.0", "d_expect_m: 200.0"))
    with pytest.raises(MissionFileError) as info:
        load_mission(bad)
    (err,) = info.value.errors
    assert err.path == "parameters.d_expect_m"
    assert "224.5 m, got 200" in err.message


def test_missing_file_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["mission", "validate", "/nonexistent/mission.yaml"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_console_script_exits_2_without_traceback() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "gcs_alliance", "mission", "validate", str(BROKEN[0])],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert _expected(BROKEN[0]) in proc.stderr

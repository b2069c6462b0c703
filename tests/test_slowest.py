"""tests/slowest.txt, the order make test hands the slowest files out in (tests/conftest.py),
names files that exist, longest first."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import SLOWEST, slowest_files

ROOT = Path(__file__).resolve().parents[1]


def test_every_listed_file_exists_and_the_longest_come_first() -> None:
    listed = slowest_files()
    assert len(listed) >= 10
    missing = [name for name in listed if not (ROOT / name).is_file()]
    assert missing == [], f"{SLOWEST} lists files that are gone: {missing}"
    seconds = list(listed.values())
    assert seconds == sorted(seconds, reverse=True)


def test_a_malformed_line_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "slowest.txt"
    bad.write_text("# comment\n12 tests/a.py\nabc tests/b.py\n")
    with pytest.raises(pytest.UsageError, match=r"slowest.txt:3: expected 'SECONDS"):
        slowest_files(bad)

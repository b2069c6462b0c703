"""The order the test files are handed out in (make test runs two workers, a file per worker).

pytest-xdist's ``--dist loadfile`` gives each idle worker the next file of the queue; by
default it sorts the queue by the number of tests in a file, which puts the long one-test
end-to-end files last, where one of them can keep one worker busy for a minute while the other
has nothing left. Here the files of ``tests/slowest.txt`` go first, longest first, then the
other files that hold a ``slow`` test, then the rest in collection order (make test passes
``--no-loadscope-reorder`` so that xdist keeps this order). The tests within a file keep
their order, so module fixtures and parameters are set up as before.
"""

from __future__ import annotations

from pathlib import Path

import pytest

SLOWEST = Path(__file__).with_name("slowest.txt")
FLIGHT_DIRS = ("tests/e2e/", "tests/ui/")
E2E_TIMEOUT_S = 900.0


def slowest_files(path: Path = SLOWEST) -> dict[str, float]:
    """``tests/slowest.txt``: file (relative to the repository) -> seconds."""
    out: dict[str, float] = {}
    for number, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        seconds, _, name = line.partition(" ")
        try:
            out[name.strip()] = float(seconds)
        except ValueError:
            raise pytest.UsageError(
                f"{path}:{number}: expected 'SECONDS tests/FILE.py', got {line!r}"
            ) from None
    return out


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    listed = slowest_files()
    slow_files = {i.nodeid.split("::")[0] for i in items if i.get_closest_marker("slow")}

    def rank(item: pytest.Item) -> tuple[int, float]:
        name = item.nodeid.split("::")[0]
        if name in listed:
            return (0, -listed[name])
        return (1, 0.0) if name in slow_files else (2, 0.0)

    items.sort(key=rank)  # stable: a file's tests keep their order
    for item in items:
        # Flights over loopback wait up to FLIGHT_TIMEOUT_S (tests/e2e/conftest.py, 480 s of
        # wall time on a busy machine), past pyproject's 300 s per test.
        name = item.nodeid.split("::")[0]
        if name.startswith(FLIGHT_DIRS) and item.get_closest_marker("timeout") is None:
            item.add_marker(pytest.mark.timeout(E2E_TIMEOUT_S))

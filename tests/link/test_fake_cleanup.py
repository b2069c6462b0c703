"""The fake vehicles a test leaves open are closed after it (tests/link/fake_vehicle.py's
autouse fixture), so that a failed test's socket cannot fail a later test. The two tests run in
this order on one worker (`--dist loadfile`)."""

from __future__ import annotations

from tests.link.fake_vehicle import FakeVehicle

LEFT: list[FakeVehicle] = []


async def test_a_test_that_leaves_its_fake_open() -> None:
    fake = await FakeVehicle.start(7)
    assert fake.transport is not None and not fake.transport.is_closing()
    LEFT.append(fake)  # no close(): as a test that fails half-way


async def test_finds_it_closed_after_that_test() -> None:
    assert len(LEFT) == 1
    transport = LEFT[0].transport
    assert transport is not None and transport.is_closing()

"""Fixtures for every test here: the fake vehicles a test leaves open are closed after it."""

from tests.link.fake_vehicle import close_leftover_fakes

__all__ = ["close_leftover_fakes"]

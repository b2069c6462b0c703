"""Link faults in the core's terms (gcs_alliance/core/comms.py, docs/algorithm.md §11.1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs_alliance.core.comms import (
    LinkFaults,
    channel_start,
    delay_steps,
    transmit,
    viewed_accelerations,
)
from gcs_alliance.core.control import ControlGains, Guidance, accelerations
from gcs_alliance.mission.load import load_mission
from gcs_alliance.sim.engine import fly

TINY = Path(__file__).resolve().parents[1] / "study" / "tiny_mission.yaml"
DT = 0.1


def _run(faults: LinkFaults, steps: int, seed: int = 1, n: int = 3) -> list[np.ndarray]:
    """held_step of every link after each step, the payload being the step number."""
    source = np.tile(np.arange(n), n)
    ch = channel_start(source, np.zeros((n, 1)), faults, DT)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(steps):
        ch = transmit(ch, np.full((n, 1), float(k)), k, faults, DT, rng)
        assert np.array_equal(ch.held[:, 0], np.where(ch.held_step >= 0, ch.held_step, 0))
        out.append(ch.held_step.copy())
    return out


def test_delay_rounds_up_to_whole_steps() -> None:
    assert delay_steps(0.0, DT) == 0
    assert delay_steps(0.3, DT) == 3
    assert delay_steps(0.31, DT) == 4


def test_latency_delays_every_message_by_whole_steps() -> None:
    held = _run(LinkFaults(latency_s=0.3), 10)
    for k, h in enumerate(held):
        assert np.all(h == (k - 3 if k >= 3 else -1))


def test_no_fault_delivers_at_once() -> None:
    for k, h in enumerate(_run(LinkFaults(), 5)):
        assert np.all(h == k)


def test_loss_drops_about_that_share_and_never_goes_back_in_time() -> None:
    held = np.array(_run(LinkFaults(loss=0.3), 400, n=4))
    fresh = held == np.arange(400)[:, None]
    assert 0.62 < fresh.mean() < 0.78
    assert np.all(np.diff(held, axis=0) >= 0)


def test_jitter_never_reorders_what_a_receiver_holds() -> None:
    held = np.array(_run(LinkFaults(latency_s=0.2, jitter_s=0.5), 300))
    assert np.all(np.diff(held, axis=0) >= 0)
    age = np.arange(300)[:, None] - held
    assert age[10:].min() >= 2 and age[10:].max() <= 7


def test_same_seed_higher_loss_holds_older_messages() -> None:
    # Common random numbers: the same draws, so a higher loss drops a superset.
    low = np.array(_run(LinkFaults(loss=0.1), 200, seed=5))
    high = np.array(_run(LinkFaults(loss=0.4), 200, seed=5))
    assert np.all(high <= low)
    assert np.any(high < low)


def test_transmit_leaves_its_input_alone() -> None:
    ch = channel_start(np.arange(2), np.zeros((2, 2)), LinkFaults(latency_s=0.1), DT)
    before = [a.copy() for a in (ch.sent, ch.pending, ch.held, ch.held_step)]
    transmit(ch, np.ones((2, 2)), 0, LinkFaults(latency_s=0.1), DT, np.random.default_rng(0))
    for a, b in zip(before, (ch.sent, ch.pending, ch.held, ch.held_step), strict=True):
        assert np.array_equal(a, b)


def test_faults_are_checked() -> None:
    with pytest.raises(ValueError, match="loss"):
        LinkFaults(loss=1.0)
    with pytest.raises(ValueError, match="latency_s"):
        LinkFaults(latency_s=-0.1)


def test_true_views_give_the_plain_law() -> None:
    rng = np.random.default_rng(3)
    n = 6
    pos = rng.uniform(-300, 300, (n, 2))
    vel = rng.uniform(-12, 12, (n, 2))
    guidance = Guidance(
        alliance=np.array([0, 0, 0, 1, 1, -1]),
        leader=np.array([1, 1, 1, 4, 4, -1]),
        offsets=rng.uniform(-100, 100, (n, 2)),
        nav_velocity=rng.uniform(-12, 12, (n, 2)),
    )
    gains = ControlGains()
    views = np.repeat(pos[None], n, axis=0), np.repeat(vel[None], n, axis=0)
    got = viewed_accelerations(*views, guidance, gains, 11.1)
    want = accelerations(pos, vel, guidance, gains, v_min=11.1)
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_a_delayed_view_changes_the_command() -> None:
    n = 3
    pos = np.array([[0.0, 0.0], [0.0, 100.0], [100.0, 0.0]])
    vel = np.tile([10.0, 10.0], (n, 1))
    guidance = Guidance(
        alliance=np.zeros(n, dtype=np.intp),
        leader=np.zeros(n, dtype=np.intp),
        offsets=pos.copy(),
        nav_velocity=vel.copy(),
    )
    view_pos = np.repeat(pos[None], n, axis=0)
    view_pos[1, 0] -= vel[0] * 1.0  # vehicle 1 sees the leader where it was 1 s ago
    view_vel = np.repeat(vel[None], n, axis=0)
    u = viewed_accelerations(view_pos, view_vel, guidance, ControlGains())
    true_pos = np.repeat(pos[None], n, axis=0)
    plain = viewed_accelerations(true_pos, view_vel, guidance, ControlGains())
    assert not np.allclose(u[1], plain[1])
    np.testing.assert_array_equal(u[[0, 2]], plain[[0, 2]])


def _trace(faults: LinkFaults | None) -> tuple[str, float, np.ndarray]:
    mission = load_mission(TINY)
    steps = list(fly(mission, faults=faults, rng=np.random.default_rng(0)))
    last = steps[-1]
    return last.tick.decision.phase.value, last.snap.time, last.snap.positions


def test_zero_faults_fly_the_plain_flight() -> None:
    phase, t, pos = _trace(None)
    phase0, t0, pos0 = _trace(LinkFaults())
    assert (phase0, t0) == (phase, t) and phase == "done"
    np.testing.assert_allclose(pos0, pos, atol=1e-6)


def test_a_seeded_faulty_flight_replays() -> None:
    faults = LinkFaults(loss=0.2, latency_s=0.4, jitter_s=0.2)
    a, b = _trace(faults), _trace(faults)
    assert a[:2] == b[:2]
    np.testing.assert_array_equal(a[2], b[2])

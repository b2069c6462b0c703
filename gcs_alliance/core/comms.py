"""Link faults in the core's own terms (docs/algorithm.md §11.1): each vehicle's control law sees
its neighbours' states late and sometimes not at all, and its acceleration command reaches it
late or not at all.

Two channels, each a set of links from a sender to a receiver, with one message per link per
control step:

- **neighbour states**: vehicle ``j`` sends its ``[north, east, v_north, v_east]`` to every
  other vehicle ``i`` (n x n links; the diagonal is unused, a vehicle knows its own state);
- **setpoints**: vehicle ``i``'s acceleration command goes to vehicle ``i`` (n links).

Every message is lost with probability ``loss``; the others arrive after
``latency_s + U(0, jitter_s)`` (uniform, as ``sitl_mock``'s jitter), rounded up to whole control
steps. A receiver keeps the newest message it has (by send time: a message overtaken by a
newer one is ignored), so a loss makes what it holds older, never missing. Before the first
message arrives a vehicle holds the start state of its neighbours (everyone knows the start
formation) and a zero command (it flies straight on).

Pure: state in, new state out; the random generator is passed in (CONTRIBUTING.md rule 9).
Each step draws the same number of uniforms whatever the probabilities, so two runs with the
same seed and different ``loss`` see the same draws (common random numbers: a higher loss drops
a superset of the messages).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs_alliance.core.control import ControlGains, Guidance, accelerations
from gcs_alliance.core.dynamics import FloatArray
from gcs_alliance.core.jit import jit as _jit

IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class LinkFaults:
    """What the links do to the messages (probability, seconds).

    ``loss``: probability that one message is lost, each neighbour state and each setpoint.
    ``latency_s``: fixed delay of every message; ``jitter_s``: extra delay, uniform in
    [0, jitter_s]. ``setpoint_latency_s`` / ``setpoint_loss``: the setpoint channel's own
    values, None for the same as the neighbour channel's.
    """

    loss: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    setpoint_latency_s: float | None = None
    setpoint_loss: float | None = None

    def __post_init__(self) -> None:
        for name in ("loss", "setpoint_loss"):
            p = getattr(self, name)
            if p is not None and not 0.0 <= p < 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {p}")
        for name in ("latency_s", "jitter_s", "setpoint_latency_s"):
            d = getattr(self, name)
            if d is not None and not (math.isfinite(d) and d >= 0.0):
                raise ValueError(f"{name} must be >= 0, got {d}")

    @property
    def draws(self) -> bool:
        """Whether the faults depend on the generator's draws: some loss or jitter. Without,
        every trial flies the same (the draws are made and never change a message)."""
        return self.loss > 0.0 or self.jitter_s > 0.0 or (self.setpoint_loss or 0.0) > 0.0

    @property
    def setpoint(self) -> LinkFaults:
        """The setpoint channel's faults, as a neighbour channel's."""
        loss, latency = self.setpoint_loss, self.setpoint_latency_s
        return LinkFaults(
            loss=self.loss if loss is None else loss,
            latency_s=self.latency_s if latency is None else latency,
            jitter_s=self.jitter_s,
        )


@dataclass(frozen=True)
class Channel:
    """Messages on L links from S senders, payloads of D floats, H steps of delay at most.

    ``source`` (L,): the sender of each link. ``sent`` (H, S, D): each sender's payload at step
    s, in slot s mod H. ``pending`` (H, L): the send step of the newest message of each link
    that arrives at step a, in slot a mod H (-1: none). ``held`` (L, D), ``held_step`` (L,):
    the newest message each link's receiver has, and its send step (-1: the start value).
    """

    source: IntArray
    sent: FloatArray
    pending: IntArray
    held: FloatArray
    held_step: IntArray


def delay_steps(delay_s: float, dt: float) -> int:
    """Whole control steps a message of ``delay_s`` takes: the first step at or after arrival."""
    return max(0, math.ceil(delay_s / dt - 1e-9))


def channel_start(source: IntArray, start: FloatArray, faults: LinkFaults, dt: float) -> Channel:
    """A channel whose receivers hold ``start[source]`` ((S, D) start payloads)."""
    horizon = delay_steps(faults.latency_s + faults.jitter_s, dt) + 1
    n_links = source.shape[0]
    return Channel(
        source=source,
        sent=np.repeat(start[None], horizon, axis=0),
        pending=np.full((horizon, n_links), -1, dtype=np.intp),
        held=start[source].copy(),
        held_step=np.full(n_links, -1, dtype=np.intp),
    )


def transmit(
    channel: Channel,
    payload: FloatArray,
    step: int,
    faults: LinkFaults,
    dt: float,
    rng: np.random.Generator,
) -> Channel:
    """Step ``step``: every sender sends ``payload`` (S, D) on each of its links, then every
    receiver takes the messages that arrive at this step. Draws 2 L uniforms."""
    n_links = channel.pending.shape[1]
    lost_draw = rng.random(n_links)
    jitter_draw = rng.random(n_links)
    sent, pending = channel.sent.copy(), channel.pending.copy()
    held, held_step = channel.held.copy(), channel.held_step.copy()
    _transmit(
        sent,
        pending,
        held,
        held_step,
        channel.source,
        np.ascontiguousarray(payload, dtype=np.float64),
        step,
        lost_draw,
        jitter_draw,
        faults.loss,
        faults.latency_s,
        faults.jitter_s,
        dt,
    )
    return Channel(channel.source, sent, pending, held, held_step)


@_jit
def _transmit(
    sent: Any,  # (H, S, D), written
    pending: Any,  # (H, L) intp, written
    held: Any,  # (L, D), written
    held_step: Any,  # (L,) intp, written
    source: Any,  # (L,) intp
    payload: Any,  # (S, D)
    step: int,
    lost_draw: Any,  # (L,) uniforms
    jitter_draw: Any,  # (L,) uniforms
    loss: float,
    latency_s: float,
    jitter_s: float,
    dt: float,
) -> None:
    """:func:`transmit` on copies of the channel's arrays, in place (one pass, compiled)."""
    horizon = pending.shape[0]
    sent[step % horizon] = payload
    for link in range(pending.shape[1]):
        if lost_draw[link] >= loss:
            k = max(0, math.ceil((latency_s + jitter_draw[link] * jitter_s) / dt - 1e-9))
            slot = (step + min(k, horizon - 1)) % horizon
            pending[slot, link] = max(pending[slot, link], step)
    now = step % horizon
    for link in range(pending.shape[1]):
        arrived = pending[now, link]
        pending[now, link] = -1
        if arrived > held_step[link]:
            held[link] = sent[arrived % horizon, source[link]]
            held_step[link] = arrived


@dataclass(frozen=True)
class LinkState:
    """Both channels of a fleet of n vehicles, at control step ``step``."""

    step: int
    neighbours: Channel  # n x n links, link i * n + j from j to i
    setpoints: Channel  # n links, link i to vehicle i


def link_start(
    positions: FloatArray, velocities: FloatArray, faults: LinkFaults, dt: float
) -> LinkState:
    """The links before the first step: start states held, no command. (n, 2) each, m, m/s."""
    n = positions.shape[0]
    states = np.hstack([positions, velocities]).astype(np.float64)
    return LinkState(
        step=0,
        neighbours=channel_start(np.tile(np.arange(n), n), states, faults, dt),
        setpoints=channel_start(np.arange(n), np.zeros((n, 2)), faults.setpoint, dt),
    )


def neighbour_views(
    link: LinkState, positions: FloatArray, velocities: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """What each vehicle knows of the fleet: (n, n, 2) positions and velocities, row i the
    fleet as vehicle i holds it, its own row its true state."""
    n = positions.shape[0]
    held = link.neighbours.held.reshape(n, n, 4)
    pos, vel = held[:, :, :2].copy(), held[:, :, 2:].copy()
    own = np.arange(n)
    pos[own, own] = positions
    vel[own, own] = velocities
    return pos, vel


def viewed_accelerations(
    view_positions: FloatArray,
    view_velocities: FloatArray,
    guidance: Guidance,
    gains: ControlGains,
    v_min: ArrayLike = 0.0,
) -> FloatArray:
    """Each vehicle's command from its own view of the fleet, (n, 2) m/s^2.

    The law of :func:`gcs_alliance.core.control.accelerations` (docs/algorithm.md §8) for vehicle
    i on the fleet as i sees it (``view_*[i]``, (n, n, 2)). One compiled call over n copies of
    the fleet side by side (n^2 rows), with only the pairs that touch each copy's own vehicle:
    a vehicle's acceleration sums its own pairs only. Every pair is tested (O(n^2)); the law
    itself drops the pairs beyond d_commu and the guard those that cannot close in its horizon.
    With every view the truth this is :func:`accelerations` up to the order of the sums.
    """
    n = view_positions.shape[0]
    if n == 0:
        return np.zeros((0, 2))
    base, copy_of, pairs = _blocks(n)
    leader = guidance.law_leader[copy_of]  # an escaping follower navigates in every view
    blocks = Guidance(
        alliance=guidance.alliance[copy_of],
        leader=np.where(leader >= 0, base + leader, -1),
        offsets=guidance.offsets[copy_of],
        nav_velocity=guidance.nav_velocity[copy_of],
    )
    floor = np.broadcast_to(np.asarray(v_min, dtype=np.float64), (n,))[copy_of]
    u = accelerations(
        view_positions.reshape(n * n, 2),
        view_velocities.reshape(n * n, 2),
        blocks,
        gains,
        pairs,
        floor,
    )
    own: FloatArray = u[np.arange(n) * (n + 1)]
    return own


@functools.lru_cache(maxsize=16)
def _blocks(n: int) -> tuple[IntArray, IntArray, IntArray]:
    """For n copies of an n-vehicle fleet side by side: each row's copy's first row (n^2,),
    the vehicle each row copies (n^2,), and the pairs (own vehicle of a copy, another vehicle of
    that copy), (n (n - 1), 2). Read-only."""
    rows = np.arange(n * n, dtype=np.intp)
    base, copy_of = (rows // n) * n, rows % n
    me = np.repeat(np.arange(n, dtype=np.intp), n)
    other = np.tile(np.arange(n, dtype=np.intp), n)
    keep = me != other
    pairs = np.stack([me[keep] * (n + 1), me[keep] * n + other[keep]], axis=1)
    for a in (base, copy_of, pairs):
        a.setflags(write=False)
    return base, copy_of, np.ascontiguousarray(pairs)


def link_step(
    link: LinkState,
    positions: FloatArray,
    velocities: FloatArray,
    guidance: Guidance,
    gains: ControlGains,
    v_min: ArrayLike,
    faults: LinkFaults,
    dt: float,
    rng: np.random.Generator,
) -> tuple[LinkState, FloatArray]:
    """One control step over faulty links: the states go out and come in, each vehicle computes
    its command from what it holds, the commands go out; returns the new links and the command
    each vehicle applies now, (n, 2) m/s^2 (the newest that reached it)."""
    step = link.step
    states = np.hstack([positions, velocities]).astype(np.float64)
    neighbours = transmit(link.neighbours, states, step, faults, dt, rng)
    link = LinkState(step, neighbours, link.setpoints)
    view_pos, view_vel = neighbour_views(link, positions, velocities)
    u = viewed_accelerations(view_pos, view_vel, guidance, gains, v_min)
    setpoints = transmit(link.setpoints, u, step, faults.setpoint, dt, rng)
    return LinkState(step + 1, neighbours, setpoints), setpoints.held.copy()

"""Setpoints out: SET_POSITION_TARGET_LOCAL_NED to one vehicle as a superseded stream, or to a
whole fleet in one batch (the control loop's path), as ``net.setpoints``.

One vehicle (:meth:`Setpoints.send`): the message is built as data and offered to its link's
stream ``(sysid, "SETPOINT")``: non-blocking, and an unsent older setpoint for that vehicle is
dropped and counted. A batch (:meth:`Setpoints.send_batch`): every payload is packed in one
numpy pass (:func:`~gcs_alliance.link.codec.pack_setpoints`) and each frame is handed to its
link's transport at once, superseding a setpoint still queued for the same vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from gcs_alliance.fleet.state import VehicleRef
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.codec import pack_setpoints, setpoint_finite

if TYPE_CHECKING:
    from gcs_alliance.link.network import Network

SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"
#: the stream a vehicle's setpoints go out on (per link: ``(sysid, STREAM)``)
STREAM = "SETPOINT"


class Setpoints:
    """The setpoint output of a :class:`~gcs_alliance.link.network.Network` (``net.setpoints``)."""

    def __init__(self, net: Network) -> None:
        self._net = net

    def send(
        self,
        ref: VehicleRef,
        *,
        position: msgs.Vec3 | None = None,
        z: float | None = None,
        velocity: msgs.Vec3 | None = None,
        acceleration: msgs.Vec3 | None = None,
        yaw: float | None = None,
        yaw_rate: float | None = None,
        type_mask: int | None = None,
        frame: int = msgs.MAV_FRAME_LOCAL_NED,
    ) -> None:
        """Stream a SET_POSITION_TARGET_LOCAL_NED to a vehicle (non-blocking; an unsent older
        setpoint for it is dropped and counted). Units and mask: see
        :func:`gcs_alliance.link.messages.set_position_target_local_ned`."""
        net = self._net
        v = net.fleet.get(ref)
        message = msgs.set_position_target_local_ned(
            v.sysid,
            time_boot_ms=net.time_boot_ms(),
            position=position,
            z=z,
            velocity=velocity,
            acceleration=acceleration,
            yaw=yaw,
            yaw_rate=yaw_rate,
            type_mask=type_mask,
            frame=frame,
            target_component=v.compid,
        )
        given = [*(position or ()), *(velocity or ()), *(acceleration or ())]
        given += [x for x in (z, yaw, yaw_rate) if x is not None]
        if not all(math.isfinite(x) for x in given):  # NaN and inf never reach a vehicle
            net.link(v.link).counters.tx_refused += 1
            return
        net.link(v.link).offer((v.sysid, STREAM), message, v.peer)

    def send_batch(
        self,
        refs: Sequence[VehicleRef],
        values: npt.ArrayLike,
        *,
        type_mask: int,
        frame: int = msgs.MAV_FRAME_LOCAL_NED,
    ) -> npt.NDArray[np.float64]:
        """One SET_POSITION_TARGET_LOCAL_NED to each of ``refs``, sent now (the control loop's
        batch path: one numpy pack of every payload, :func:`pack_setpoints`, byte for byte
        what :meth:`send` sends; no :class:`~gcs_alliance.link.messages.OutMessage` or
        pymavlink object per vehicle). ``values`` (n, 11): x, y, z, vx, vy, vz, afx, afy, afz,
        yaw, yaw_rate, the fields ``type_mask`` does not ignore in the units of
        :func:`~gcs_alliance.link.messages.set_position_target_local_ned`.

        With signing on, each frame is signed by its link's signer. Each frame takes its link's
        next sequence number, is counted (``tx_frames``,
        ``tx_by_type``) and logged to the tlog (one write for the batch), and supersedes a
        setpoint for the same vehicle still queued by :meth:`send` (counted in
        ``tx_dropped``). The ``on_sent`` callbacks are not called: the caller knows what it
        sent and when. Returns (n,) the time (``net.now()``) each frame was handed to its
        transport, NaN for one that was not: a frame that cannot be encoded (a value too large
        for a float32) or sent, counted in ``tx_errors``; one with a NaN or inf in a field the
        mask uses, counted in ``tx_refused``.
        """
        net = self._net
        get, links = net.fleet.get, net.links
        vehicles = [get(r) for r in refs]
        n = len(vehicles)
        seq, targets, comps = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64)
        for i, v in enumerate(vehicles):
            seq[i] = links[v.link].take_seq()
            targets[i] = v.sysid
            comps[i] = v.compid
        cfg = net.config
        signing = cfg.signing_key is not None
        finite = setpoint_finite(values, type_mask)
        frames = pack_setpoints(
            seq, (cfg.gcs_sysid, cfg.gcs_compid), targets, comps, net.time_boot_ms(),
            values, type_mask, frame, 1 if signing else 0,
        )  # fmt: skip
        if signing:  # each frame signed by its link's signer (its link id, its timestamps)
            for i, (v, fr) in enumerate(zip(vehicles, frames, strict=True)):
                signer = links[v.link].signer
                if fr is not None and signer is not None:
                    frames[i] = signer.sign_flagged(fr)
        sent = np.full(n, np.nan)
        clock = net.now
        logged: list[bytes | bytearray] = []
        for i, (v, fr) in enumerate(zip(vehicles, frames, strict=True)):
            if not finite[i]:  # NaN or inf in a used field: never sent (counted)
                links[v.link].counters.tx_refused += 1
                continue
            ok = links[v.link].send_frame(fr, v.peer, SETPOINT, (v.sysid, STREAM))
            if ok and fr is not None:  # (a None frame is never sent)
                sent[i] = clock()
                logged.append(fr)
        tlog = net.tlog
        if tlog is not None and logged:
            tlog.write_many(logged)
        return sent


__all__ = ["SETPOINT", "STREAM", "Setpoints"]

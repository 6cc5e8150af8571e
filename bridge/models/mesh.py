"""The ground team's mesh radio, costed: a UAV broadcast flooded hop by hop through the ground radios.

Used by :class:`bridge.models.radio.RadioModel` when ``sitl.radio.ground_relay`` is on and
``sitl.radio.ground_mesh.model`` is ``flood``, the default (pure, no I/O; both engines through
RadioModel). ``free`` is the idealisation the relay started as, kept as a labelled upper bound.

The flood, as a mesh radio floods a broadcast (802.11s forwards a group-addressed frame once per
mesh station, de-duplicated by sequence number, up to its TTL; Meshtastic rebroadcasts a packet once
per node up to its hop limit):

* The sender's own transmission reaches the ground radios within R of it (the UAV's radio range, as
  the survivability metric links a UAV to an agent), each link lost with ``hop_loss``.
* A ground radio that has the broadcast transmits it once, if its channel has the airtime left
  (below); that transmission reaches every ground radio within L (``network.ground_link_range_m``,
  the metric's ground graph) and every UAV within R, each link lost independently with ``hop_loss``.
  A radio forwards at most ``max_hops`` deep (hop limit / TTL). UAVs do not forward on the mesh.
* Because every radio transmits once and each (transmitter, listener) link is one trial, a listener
  hears the broadcast iff a path of surviving links reaches it, first after ``hops`` forwards (the
  length of the shortest surviving path); it receives it at ``send time + latency_s + hops x
  hop_latency_s``. Loss compounds along a path: a chain of k forwards delivers with (1 - p)^(k+1).

Airtime: each forward puts the broadcast's bytes on the air once, and it occupies the channel of the
forwarder and of every ground radio within L of it (they hear it; one collision domain per
neighbourhood, the carrier-sense model of a single-channel mesh). ``bandwidth_bytes_s`` is what one
such channel carries per second; a radio whose channel has less than the broadcast's bytes left in
this step does not forward it (checked at the transmitter, as carrier sense does: a listener
between forwarders that do not hear each other can be over-committed, and collisions are not
modelled; dropped, not queued: a UAV broadcast is superseded by the next one a
step later, so a queue would deliver stale pictures and, under a load that stays above the
bandwidth, grow without bound). Unused airtime does not carry over. The bytes of a broadcast are
what the engine passes: raw MAVLink frames (sitl: their lengths, as sent) or an in-process
:class:`~planner.types.UavBroadcast` (its LOCAL_POSITION_NED + NAMED_VALUE_INT 'cov' frames, 70 B,
plus its shared-picture payload's ``size_bytes``, the nominal untruncated frame sizes).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from groundsim.checks import check_fields
from groundsim.telemetry import hearing

BROADCAST_BASE_B = 40 + 30  # LOCAL_POSITION_NED (10 + 28 + 2) + NAMED_VALUE_INT 'cov' (10 + 18 + 2)
MODELS = ("free", "flood")


@dataclass(frozen=True)
class MeshParams:
    """``sitl.radio.ground_mesh:`` keys (defaults: an 802.11s-class MANET radio, docs/MODEL.md).

    Attributes:
        model: ``flood`` (this module's costed flood) or ``free`` (the labelled idealisation: every
            UAV of the sender's network component, same step, no airtime, no hop loss).
        bandwidth_bytes_s: what one radio's channel carries (bytes/s), shared by its transmissions
            and those of the ground radios within L of it. 375000 = 802.11 group-addressed frames at
            the 6 Mbit/s OFDM basic rate, about half of it left after MAC overhead and contention.
        hop_latency_s: store-and-forward delay per ground forward (s).
        hop_loss: probability that one link (transmitter -> listener) of the flood is lost;
            group-addressed 802.11 frames are not acknowledged nor retried (RFC 9119).
        max_hops: how many ground forwards deep a broadcast may go (802.11s TTL 31 in Linux
            mac80211; Meshtastic's hop limit is 3 by default, 7 at most).
    """

    model: str = field(default="flood", metadata={"choices": MODELS})
    bandwidth_bytes_s: float = field(default=375000.0, metadata={"min": 0.0})
    hop_latency_s: float = field(default=0.005, metadata={"min": 0.0, "max": 60.0})
    hop_loss: float = field(default=0.05, metadata={"min": 0.0, "max": 1.0})
    max_hops: int = field(default=31, metadata={"min": 1, "max": 10000})

    def __post_init__(self) -> None:
        check_fields(self)


def broadcast_bytes(payload) -> int:
    """Bytes one broadcast puts on the air (module doc): raw frames, or an in-process broadcast."""
    if isinstance(payload, (list, tuple)) and all(isinstance(f, (bytes, bytearray)) for f in payload):
        return int(sum(len(f) for f in payload))
    picture = getattr(payload, "payload", None)
    return BROADCAST_BASE_B + (int(picture.size_bytes) if picture is not None else 0)


class GroundMesh:
    """The flood of one step's broadcasts over the ground network (state: airtime counters).

    Attributes:
        bytes_on_air: bytes the ground radios transmitted (all steps so far).
        forwards: ground transmissions so far.
        refused: forwards refused for lack of airtime so far.
        peak_channel_b: the most airtime one radio's channel carried in one step (bytes).
    """

    def __init__(self, params: MeshParams) -> None:
        self.params = params
        self.bytes_on_air = 0
        self.forwards = 0
        self.refused = 0
        self.peak_channel_b = 0.0
        self._last_s: float | None = None

    def flood_step(self, time_s: float, senders: list[int], sizes_b: list[int], uav_xy_m: np.ndarray,
                   ground_xy_m: np.ndarray, ground_link_m: float, range_m: float, live: np.ndarray,
                   rng: np.random.Generator) -> np.ndarray:
        """Flood each sender's broadcast in turn (the order of ``senders``); ``(S, U)`` int forwards
        to each UAV (-1: not reached; the sender itself -1).

        ``live (U,)``: the UAVs on the radio. The airtime of this step is ``bandwidth_bytes_s`` times
        the time since the previous call (1 s on the first), per radio's channel.
        """
        p = self.params
        g = np.ascontiguousarray(ground_xy_m, dtype=np.float64).reshape(-1, 2)
        n, u = g.shape[0], uav_xy_m.shape[0]
        out = np.full((len(senders), u), -1, dtype=np.int64)
        interval = 1.0 if self._last_s is None else max(time_s - self._last_s, 0.0)
        self._last_s = time_s
        if n == 0 or not senders:
            return out
        link = hearing(g, g, ground_link_m)  # (N, N) ground radios within L of each other
        np.fill_diagonal(link, False)
        domain = link.astype(np.int64) + np.eye(n, dtype=np.int64)  # whose channel a forward occupies
        to_uav = hearing(g, uav_xy_m, range_m)  # (U, N): UAV u within R of ground radio n
        to_uav &= live[:, None]
        full = p.bandwidth_bytes_s * interval
        channel = np.full(n, full)
        for k, (s, size) in enumerate(zip(senders, sizes_b)):
            out[k] = self._flood_one(s, float(size), link, domain, to_uav, channel, rng)
        self.peak_channel_b = max(self.peak_channel_b, float(full - channel.min()))
        return out

    def _flood_one(self, sender: int, size: float, link: np.ndarray, domain: np.ndarray, to_uav: np.ndarray,
                   channel: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One broadcast's flood (module doc); spends ``channel`` in place."""
        p = self.params
        n, u = link.shape[0], to_uav.shape[0]
        hops = np.full(u, -1, dtype=np.int64)
        frontier = to_uav[sender] & self._survive(rng, n)  # the sender's own transmission
        have = frontier.copy()
        pending_uav = to_uav.any(axis=1)
        pending_uav[sender] = False
        depth = 0
        while frontier.any() and depth < p.max_hops:
            depth += 1
            ok = frontier & (channel >= size)
            self.refused += int(np.count_nonzero(frontier) - np.count_nonzero(ok))
            tx = np.flatnonzero(ok)
            if tx.size == 0:
                break
            channel -= size * domain[tx].sum(axis=0)
            self.forwards += int(tx.size)
            self.bytes_on_air += int(size) * int(tx.size)
            cand_u = np.flatnonzero(pending_uav & to_uav[:, tx].any(axis=1))
            if cand_u.size:  # each (forwarder, UAV within R) link is one trial
                heard = (to_uav[np.ix_(cand_u, tx)] & self._survive(rng, (cand_u.size, tx.size))).any(axis=1)
                got = cand_u[heard]
                hops[got] = depth
                pending_uav[got] = False
            cand_g = np.flatnonzero(~have & link[tx].any(axis=0))
            frontier = np.zeros(n, dtype=bool)
            if cand_g.size:
                heard = (link[np.ix_(tx, cand_g)] & self._survive(rng, (tx.size, cand_g.size))).any(axis=0)
                frontier[cand_g[heard]] = True
                have |= frontier
        return hops

    def _survive(self, rng: np.random.Generator, shape) -> np.ndarray:
        """Links that survive ``hop_loss`` (no draw when it is 0: the stream is left as it was)."""
        if self.params.hop_loss <= 0.0:
            return np.ones(shape, dtype=bool)
        return rng.random(shape) >= self.params.hop_loss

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
from numba import njit

from groundsim._kernels import hearing_kernel
from groundsim.checks import check_fields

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

    def summary(self, seconds: float) -> dict:
        """summary.json's ``ground_mesh``: the airtime the ground team's radios spent relaying the
        UAVs' broadcasts over ``seconds`` of the run (bytes, transmissions, refusals, per second and
        against one radio's ``bandwidth_bytes_s``)."""
        per_s = max(float(seconds), 1e-9)
        tried = self.forwards + self.refused
        return {"model": "flood", "bytes_on_air": int(self.bytes_on_air), "forwards": int(self.forwards),
                "refused": int(self.refused), "refused_frac": round(self.refused / tried, 6) if tried else 0.0,
                "bytes_per_s": round(self.bytes_on_air / per_s, 3),
                "peak_channel_bytes": round(float(self.peak_channel_b), 3),
                "bandwidth_bytes_s": float(self.params.bandwidth_bytes_s)}

    def flood_step(self, time_s: float, senders: list[int], sizes_b: list[int], uav_xy_m: np.ndarray,
                   ground_xy_m: np.ndarray, ground_link_m: float, range_m: float, live: np.ndarray,
                   rng: np.random.Generator) -> np.ndarray:
        """Flood each sender's broadcast in turn (the order of ``senders``); ``(S, U)`` int forwards
        to each UAV (-1: not reached; the sender itself -1).

        ``live (U,)``: the UAVs on the radio. The airtime of this step is ``bandwidth_bytes_s`` times
        the time since the previous call (1 s on the first), per radio's channel.
        """
        p = self.params
        g = _rows(ground_xy_m)
        n, u = g.shape[0], uav_xy_m.shape[0]
        interval = 1.0 if self._last_s is None else max(time_s - self._last_s, 0.0)
        self._last_s = time_s
        if n == 0 or not senders:
            return np.full((len(senders), u), -1, dtype=np.int64)
        full = p.bandwidth_bytes_s * interval
        # the links (groundsim.telemetry.hearing's test) are found in the same compiled call, which
        # also makes the forwards table and the channels (a step's few small arrays, in one call)
        out, counts, low = flood_call(g, _rows(uav_xy_m), np.ascontiguousarray(live, dtype=np.bool_),
                                      float(ground_link_m), float(range_m), float(full),
                                      np.array(senders, dtype=np.int64), np.array(sizes_b, dtype=np.float64),
                                      int(p.max_hops), float(p.hop_loss), rng)
        self.forwards += int(counts[0])
        self.bytes_on_air += int(counts[1])
        self.refused += int(counts[2])
        self.peak_channel_b = max(self.peak_channel_b, full - low)
        return out


def _rows(a) -> np.ndarray:
    """``(k, 2)`` float64 C rows, without a copy when already so."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 2 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 2)


@njit(cache=True)
def _survives(rng, hop_loss: float) -> bool:
    """One link's trial (module doc); no draw when ``hop_loss`` is 0 (the stream is left as it was)."""
    return hop_loss <= 0.0 or rng.random() >= hop_loss


@njit(cache=True)
def _linked(g, a, b, link2):
    """Radio ``b`` within L of radio ``a`` (``groundsim.telemetry.hearing``'s test, centre ``a``)."""
    dx = g[b, 0] - g[a, 0]
    dy = g[b, 1] - g[a, 1]
    return dx * dx + dy * dy <= link2


@njit(cache=True)
def _link_lists(g, link_m):
    """``(start (N + 1,), nbr)``: each ground radio's links (the others within ``link_m``,
    :func:`_linked`) as adjacency lists, in any order (the flood uses them as sets). Candidates
    come from a grid of cells a little wider than L, or about one radio each if wider (only the
    3 x 3 cells around a radio can hold its links); every pair is tested when a position is not
    finite."""
    n = g.shape[0]
    link2 = link_m * link_m
    cell = link_m * (1.0 + 1e-9) + 1e-9
    finite = True
    x0, y0, x1, y1 = np.inf, np.inf, -np.inf, -np.inf
    for i in range(n):
        if not (np.isfinite(g[i, 0]) and np.isfinite(g[i, 1])):
            finite = False
            break
        x0, y0 = min(x0, g[i, 0]), min(y0, g[i, 1])
        x1, y1 = max(x1, g[i, 0]), max(y1, g[i, 1])
    if finite and n:  # cells at least L wide, about one radio each where L is short
        cell = max(cell, max(x1 - x0, y1 - y0) / np.ceil(np.sqrt(n)))
    nx = int((x1 - x0) / cell) + 1 if finite and n else 1
    ny = int((y1 - y0) / cell) + 1 if finite and n else 1
    deg = np.zeros(n + 1, dtype=np.int64)
    if not finite or nx * ny > 4 * n + 64:
        for a in range(n):
            for b in range(n):
                if b != a and _linked(g, a, b, link2):
                    deg[a + 1] += 1
        start = np.cumsum(deg)
        nbr = np.empty(start[n], dtype=np.int64)
        fill = start[:n].copy()
        for a in range(n):
            for b in range(n):
                if b != a and _linked(g, a, b, link2):
                    nbr[fill[a]] = b
                    fill[a] += 1
        return start, nbr
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    count = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        cx[i] = min(int((g[i, 0] - x0) / cell), nx - 1)
        cy[i] = min(int((g[i, 1] - y0) / cell), ny - 1)
        count[cx[i] * ny + cy[i] + 1] += 1
    first = np.cumsum(count)
    members = np.empty(n, dtype=np.int64)
    put = first[: nx * ny].copy()
    for i in range(n):
        c = cx[i] * ny + cy[i]
        members[put[c]] = i
        put[c] += 1
    for rnd in range(2):  # count, then fill
        if rnd == 1:
            start = np.cumsum(deg)
            nbr = np.empty(start[n], dtype=np.int64)
            fill = start[:n].copy()
        for a in range(n):
            for i in range(max(cx[a] - 1, 0), min(cx[a] + 2, nx)):
                for j in range(max(cy[a] - 1, 0), min(cy[a] + 2, ny)):
                    c = i * ny + j
                    for e in range(first[c], first[c + 1]):
                        b = members[e]
                        if b != a and _linked(g, a, b, link2):
                            if rnd == 0:
                                deg[a + 1] += 1
                            else:
                                nbr[fill[a]] = b
                                fill[a] += 1
    return start, nbr


@njit(cache=True)
def flood_call(ground_xy, uav_xy, live, link_m, range_m, full, senders, sizes, max_hops, hop_loss, rng):
    """:func:`flood_kernel` with every radio's channel at ``full`` bytes: returns ``(out (S, U),
    counts (forwards, bytes on air, refused), the least airtime a channel kept)``."""
    out = np.full((senders.shape[0], uav_xy.shape[0]), -1, dtype=np.int64)
    channel = np.full(ground_xy.shape[0], full)
    counts = np.zeros(3, dtype=np.int64)
    flood_kernel(ground_xy, uav_xy, live, link_m, range_m, channel, senders, sizes, max_hops, hop_loss, rng, out,
                 counts)
    return out, counts, channel.min()


@njit(cache=True)
def flood_kernel(ground_xy, uav_xy, live, link_m, range_m, channel, senders, sizes, max_hops, hop_loss, rng, out,
                 counts):
    """Each sender's flood in turn (module doc), in place: ``out (S, U)`` forwards to each UAV (-1
    left where not reached), ``channel (N,)`` spent, ``counts`` += (forwards, bytes on air, refused).

    The links are :func:`groundsim.telemetry.hearing`'s (its kernel, the same arithmetic): ground
    radios within ``link_m`` of each other (not themselves), live UAVs within ``range_m`` of a radio.

    The trials are drawn from ``rng`` in the order the numpy flood drew them (one ``random`` array
    per round, row by row): the sender's own transmission to every ground radio, then per round
    the (UAV still waiting and within R of a forwarder, forwarder) pairs, then the (forwarder,
    ground radio not reached yet and within L of a forwarder) pairs, radios ascending. A forward
    occupies the channel of its radio and of every radio within L of it (``link``, no diagonal).
    A round costs its forwarders' links, not the N radios (a flood is often many rounds of a few)."""
    g, link2 = ground_xy, link_m * link_m
    start, nbr = _link_lists(g, link_m)
    to_uav = hearing_kernel(ground_xy, uav_xy, range_m)  # (U, N): UAV u within R of ground radio n
    for v in range(to_uav.shape[0]):
        if not live[v]:
            to_uav[v, :] = False
    n, u = g.shape[0], to_uav.shape[0]
    busy = np.zeros(n, dtype=np.int64)
    touched = np.empty(n, dtype=np.int64)
    have = np.zeros(n, dtype=np.bool_)
    frontier = np.empty(n, dtype=np.int64)
    tx = np.empty(n, dtype=np.int64)
    cand = np.empty(n, dtype=np.int64)
    heard_g = np.zeros(n, dtype=np.bool_)
    pending = np.zeros(u, dtype=np.bool_)
    for k in range(senders.shape[0]):
        sender, size = senders[k], sizes[k]
        have[:] = False
        f = 0
        for j in range(n):  # the sender's own transmission (ascending radios)
            if _survives(rng, hop_loss) and to_uav[sender, j]:
                frontier[f] = j
                f += 1
                have[j] = True
        for v in range(u):
            pending[v] = v != sender and to_uav[v].any()
        depth = 0
        while f > 0 and depth < max_hops:
            depth += 1
            m = 0
            for q in range(f):
                if channel[frontier[q]] >= size:
                    tx[m] = frontier[q]
                    m += 1
            counts[2] += f - m
            if m == 0:
                break
            nt = 0  # the airtime: size x (forwarders within L of j, j itself included), once per j
            for t in range(m):
                a = tx[t]
                for e in range(start[a] - 1, start[a + 1]):
                    j = a if e < start[a] else nbr[e]
                    if busy[j] == 0:
                        touched[nt] = j
                        nt += 1
                    busy[j] += 1
            for q in range(nt):
                j = touched[q]
                channel[j] -= size * busy[j]
                busy[j] = 0
            counts[0] += m
            counts[1] += np.int64(size) * m
            for v in range(u):  # each (forwarder, UAV within R) link is one trial
                if not pending[v]:
                    continue
                near = False
                for t in range(m):
                    near = near or to_uav[v, tx[t]]
                if not near:
                    continue
                heard = False
                for t in range(m):
                    heard = _survives(rng, hop_loss) and to_uav[v, tx[t]] or heard
                if heard:
                    out[k, v] = depth
                    pending[v] = False
            c = 0  # ground radios not reached yet within L of a forwarder, ascending
            for t in range(m):
                a = tx[t]
                for e in range(start[a], start[a + 1]):
                    j = nbr[e]
                    if not have[j] and not heard_g[j]:
                        heard_g[j] = True  # (as a mark: each candidate once)
                        cand[c] = j
                        c += 1
            cs = np.sort(cand[:c])
            for q in range(c):
                heard_g[cs[q]] = False
            for t in range(m):  # row by row: forwarder t, then every candidate
                a = tx[t]
                for q in range(c):
                    heard_g[q] = _survives(rng, hop_loss) and _linked(g, a, cs[q], link2) or heard_g[q]
            f = 0
            for q in range(c):
                if heard_g[q]:
                    frontier[f] = cs[q]
                    f += 1
                    have[cs[q]] = True
                heard_g[q] = False

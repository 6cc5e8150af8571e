"""Live view of a running run: a publisher the step loop calls, serving the viewer page on 127.0.0.1.

The run thread only calls :meth:`LivePublisher.publish`, which never blocks and never touches a
socket: it appends the step's metrics to two lists and replaces the latest frame (list append
and attribute assignment are atomic, so no lock is shared with the server). Each browser gets a
server thread that wakes ``rate_hz`` times a second and sends, as server-sent events, the latest
frame (if new) and the metrics it has not sent yet. Frames in between are dropped, nothing is
queued, so a run goes as fast with ten slow browsers as with none; a closed page only ends its
own thread.
"""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np

from bridge.models.operations import base_xy_m, fleet_size, flies_operation
from bridge.run import metrics as declared
from bridge.view.page import render_html
from bridge.view.payload import battery_u8, frame_ranks, relaying

#: A client that does not take a write within this many seconds is dropped.
CLIENT_WRITE_TIMEOUT_S = 5.0


def _field(row, name: str) -> int:
    return int(row[name] if isinstance(row, dict) else getattr(row, name))


class LivePublisher:
    """Publishes a running run's steps to browsers (``GET /`` the page, ``GET /events`` the stream).

    Args:
        meta: the page's static data: ``field_size_m``, ``radio_range_m``, ``ground_link_range_m``
            (metres), ``n_ground``, ``n_uavs``, ``total_steps``, ``title``; an operation's run also
            ``base_m`` ``[x, y]`` (metres).
        host, port: where to listen (127.0.0.1 only by default; port 0 = a free one).
        rate_hz: frames per second sent to each browser at most.
    """

    def __init__(self, meta: dict, host: str = "127.0.0.1", port: int = 0, rate_hz: float = 20.0) -> None:
        self.meta = dict(meta)
        self.rate_hz = float(rate_hz)
        self._host, self._port = host, int(port)
        self._metrics: dict[str, list[int]] = {k: [] for k in declared.viewed()}  # bridge/run/metrics.py: the viewed ones
        self._step0: int | None = None
        self._latest: tuple | None = None  # (seq, step, ground (N,2) f32, uav (U,2) f32, fleet or None)
        self._seq = 0
        self._closed = False
        self._clients = 0
        self._lock = threading.Lock()  # server threads only (client count); publish never takes it
        self._server: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None

    @classmethod
    def for_scenario(cls, scenario, port: int = 0, rate_hz: float = 20.0) -> "LivePublisher":
        """A publisher with ``scenario``'s geometry and length (an operation's: its fleet and base)."""
        op = flies_operation(scenario)
        return cls({"field_size_m": scenario.field_size_m, "radio_range_m": scenario.uav.radio_range_m,
                    "ground_link_range_m": scenario.network.ground_link_range_m,
                    "n_ground": scenario.ground.n_agents, "n_uavs": fleet_size(scenario),
                    "total_steps": scenario.steps,
                    "title": f"survnet live · {scenario.name} · {scenario.planner.kind} · {scenario.engine}",
                    **({"base_m": list(base_xy_m(scenario))} if op else {})},
                   port=port, rate_hz=rate_hz)

    # -- run side ------------------------------------------------------------------------------
    def publish(self, step: int, ground_xy, uav_xy, metrics_row, fleet=None) -> None:
        """Record step ``step``: ``(N, 2)`` and ``(U, 2)`` positions (m), its metrics (the loop's row, a dict; or a StepMetrics)
        and an operation's ``fleet`` (:class:`bridge.run.result.FleetFrame`: phases, battery %; None without one).

        Never blocks: O(N) copy of the positions, one list append per viewed metric.
        """
        if self._step0 is None:
            self._step0 = int(step)
        for k, values in self._metrics.items():
            values.append(_field(metrics_row, k))
        self._seq += 1
        # copies: the caller may reuse its arrays; float32 is what the page draws
        own = None if fleet is None else (np.array(fleet.phase, dtype=np.int8), battery_u8(fleet.battery_pct))
        self._latest = (self._seq, int(step), np.array(ground_xy, dtype=np.float32), np.array(uav_xy, dtype=np.float32),
                        own)

    # -- server side ---------------------------------------------------------------------------
    @property
    def url(self) -> str:
        """``http://127.0.0.1:PORT/`` once started."""
        assert self._server is not None, "start() first"
        return f"http://{self._host}:{self._server.server_address[1]}/"

    @property
    def clients(self) -> int:
        """Browsers connected to the event stream now."""
        return self._clients

    def start(self) -> "LivePublisher":
        """Listen and serve in a daemon thread (the run never waits for it)."""
        pub = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # no per-request lines on the run's terminal
                pass

            def do_GET(self) -> None:  # noqa: N802 - http.server's spelling
                path = self.path.split("?")[0]
                if path in ("/", "/index.html"):
                    body = render_html({"mode": "live", **pub.meta, "metrics": {"speed_gene": []}}).encode()
                    self.send_response(200)
                    self.send_header("Content-Type", "text/html; charset=utf-8")
                    self.send_header("Content-Length", str(len(body)))
                    self.end_headers()
                    self.wfile.write(body)
                elif path == "/events":
                    pub._stream(self)
                else:
                    self.send_error(404)

        self._server = ThreadingHTTPServer((self._host, self._port), Handler)
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.1},
                                        name="survnet-live", daemon=True)
        self._thread.start()
        return self

    def _message(self, sent_seq: int, sent_metrics: int) -> tuple[dict, int, int]:
        """What one client has not seen yet: the latest frame (if newer) and the new metrics."""
        msg: dict = {}
        latest = self._latest
        if latest is not None and latest[0] != sent_seq:
            seq, step, g, u, fleet = latest
            relays = relaying(None if fleet is None else fleet[0], len(u))  # the UAVs on station, as the page's
            rank = frame_ranks(g, u[relays], self.meta["ground_link_range_m"], self.meta["radio_range_m"])
            msg["frame"] = {"step": step, "ground": np.round(g, 2).ravel().tolist(),
                            "uav": np.round(u, 2).ravel().tolist(), "rank": rank.tolist()}
            if fleet is not None:
                msg["frame"]["phase"], msg["frame"]["battery"] = fleet[0].tolist(), fleet[1].tolist()
            sent_seq = seq
        n = min((len(v) for v in self._metrics.values()), default=0)
        if n > sent_metrics:
            msg["metrics"] = {"from": sent_metrics, "step0": self._step0,
                              **{k: v[sent_metrics:n] for k, v in self._metrics.items()}}
            sent_metrics = n
        return msg, sent_seq, sent_metrics

    def _stream(self, h: BaseHTTPRequestHandler) -> None:
        h.connection.settimeout(CLIENT_WRITE_TIMEOUT_S)
        h.send_response(200)
        h.send_header("Content-Type", "text/event-stream")
        h.send_header("Cache-Control", "no-cache")
        h.end_headers()
        with self._lock:
            self._clients += 1
        sent_seq, sent_metrics = 0, 0
        try:
            while not self._closed:
                msg, sent_seq, sent_metrics = self._message(sent_seq, sent_metrics)
                if msg:
                    h.wfile.write(b"data: " + json.dumps(msg, separators=(",", ":")).encode() + b"\n\n")
                    h.wfile.flush()
                time.sleep(1.0 / self.rate_hz)
            msg, _, _ = self._message(sent_seq, sent_metrics)  # the final state, then the end marker
            if msg:
                h.wfile.write(b"data: " + json.dumps(msg, separators=(",", ":")).encode() + b"\n\n")
            h.wfile.write(b"event: end\ndata: {}\n\n")
            h.wfile.flush()
        except OSError:  # page closed, or too slow: only this client's thread ends
            pass
        finally:
            with self._lock:
                self._clients -= 1

    def close(self, linger_s: float = 0.5) -> None:
        """Tell every browser the run ended (waits up to ``linger_s`` for them), then stop serving."""
        self._closed = True
        deadline = time.monotonic() + linger_s
        while self._clients and time.monotonic() < deadline:
            time.sleep(0.02)
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()

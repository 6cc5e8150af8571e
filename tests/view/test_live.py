"""The live view's publisher, driven from a plain loop (no engine, no browser): it never blocks the run."""

import json
import socket
import threading
import time
import urllib.request

import numpy as np
import pytest

from bridge.view.live import LivePublisher

META = {"field_size_m": 1000.0, "radio_range_m": 300.0, "ground_link_range_m": 30.0, "n_ground": 50,
        "n_uavs": 4, "total_steps": 100000, "title": "test"}


def _frame(t):
    rng = np.random.default_rng(t)
    return rng.uniform(0, 1000, (50, 2)), np.full((4, 2), float(t)), {"components": t % 7 + 1, "largest": 20, "coverage": 5}


def _events(url, n, timeout=10.0):
    """The first ``n`` data events of the stream at ``url`` (parsed JSON), plus any end marker."""
    out = []
    with urllib.request.urlopen(url + "events", timeout=timeout) as r:
        event = None
        for raw in r:
            line = raw.decode().rstrip("\n")
            if line.startswith("event: "):
                event = line[7:]
            elif line.startswith("data: "):
                out.append((event or "message", json.loads(line[6:])))
                event = None
                if len(out) >= n:
                    break
    return out


@pytest.fixture
def pub():
    p = LivePublisher(META, rate_hz=50).start()
    yield p
    p.close(linger_s=0.1)


def test_page_is_served_in_live_mode(pub):
    assert pub.url.startswith("http://127.0.0.1:")
    html = urllib.request.urlopen(pub.url, timeout=5).read().decode()
    assert '"mode":"live"' in html and '"total_steps":100000' in html


def test_stream_sends_latest_frame_and_all_metrics(pub):
    for t in range(1, 301):
        pub.publish(t, *_frame(t))
    (_, first), = _events(pub.url, 1)
    assert first["frame"]["step"] == 300  # frames in between were dropped, not queued
    np.testing.assert_allclose(np.array(first["frame"]["uav"]).reshape(4, 2), 300.0)
    assert first["metrics"]["from"] == 0 and first["metrics"]["step0"] == 1
    assert first["metrics"]["components"] == [t % 7 + 1 for t in range(1, 301)]  # metrics are never dropped
    assert len(first["frame"]["rank"]) == 50


def test_follows_a_running_loop_and_ends(pub):
    stop = threading.Event()

    def run():
        t = 0
        while not stop.is_set():
            t += 1
            pub.publish(t, *_frame(t))
            time.sleep(0.001)

    th = threading.Thread(target=run)
    th.start()
    try:
        evs = _events(pub.url, 5)
    finally:
        stop.set()
        th.join()
    steps = [m["frame"]["step"] for _, m in evs if "frame" in m]
    assert steps == sorted(steps) and len(set(steps)) == len(steps) >= 4
    froms = [m["metrics"]["from"] for _, m in evs if "metrics" in m]
    lens = [len(m["metrics"]["components"]) for _, m in evs if "metrics" in m]
    assert all(a + n == b for a, n, b in zip(froms, lens, froms[1:]))  # contiguous deltas


def test_publish_never_waits_for_a_stuck_client(pub):
    """A client that connects and never reads (a frozen tab) must not slow the loop."""
    host, port = pub.url[7:-1].split(":")
    stuck = socket.create_connection((host, int(port)))
    stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    stuck.sendall(b"GET /events HTTP/1.1\r\nHost: x\r\n\r\n")
    deadline = time.monotonic() + 5
    while pub.clients < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert pub.clients == 1
    frames = [_frame(t) for t in range(50)]
    t0 = time.perf_counter()
    for t in range(20000):
        pub.publish(t + 1, *frames[t % 50])
    elapsed = time.perf_counter() - t0
    stuck.close()
    # ~5 µs a call; a publish that waited on the socket would take the 5 s client timeout
    assert elapsed < 2.0, elapsed


def test_closed_page_ends_only_its_thread(pub):
    for t in range(1, 11):
        pub.publish(t, *_frame(t))
    _events(pub.url, 1)  # connect, read one event, close
    deadline = time.monotonic() + 5
    while pub.clients and time.monotonic() < deadline:
        pub.publish(11, *_frame(11))
        time.sleep(0.05)
    assert pub.clients == 0
    pub.publish(12, *_frame(12))
    (_, m), = _events(pub.url, 1)
    assert m["frame"]["step"] == 12


def test_close_sends_end_marker():
    p = LivePublisher(META, rate_hz=50).start()
    p.publish(1, *_frame(1))
    got = []
    th = threading.Thread(target=lambda: got.extend(_events(p.url, 3)))
    th.start()
    time.sleep(0.3)
    p.close(linger_s=2.0)
    th.join(5)
    assert got and got[-1][0] == "end"


@pytest.mark.parametrize("engine,steps", [("inprocess", 4000), ("sitl", 150)])
def test_survnet_run_live_serves_the_running_run(tmp_path, engine, steps):
    """`survnet run --live` in both engines: the page's stream follows the run, which ends normally."""
    import subprocess
    import sys

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "bridge.cli", "run", "scenarios/paper_boids.yaml", "--steps", str(steps),
           "--engine", engine, "--set", "sitl.mock_base_port=0", "--out", str(out), "--quiet", "--no-plots",
           "--live", "--no-open"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("live view: http://127.0.0.1:"), (line, proc.stderr.read() if proc.poll() else "")
        evs = _events(line.split(": ", 1)[1].strip(), 4, timeout=60)  # then the page is closed mid-run
        steps_seen = [m["frame"]["step"] for _, m in evs if "frame" in m]
        assert steps_seen == sorted(steps_seen) and steps_seen[0] >= 1
        assert proc.wait(timeout=240) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert (out / "metrics.csv").is_file()
    assert len((out / "metrics.csv").read_text().splitlines()) == steps + 1


def test_live_port_in_use_is_exit_2(tmp_path, capsys):
    from bridge.cli import main

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        assert main(["run", "scenarios/paper_boids.yaml", "--steps", "5", "--out", str(tmp_path / "r"), "--quiet",
                     "--live", "--live-port", str(port), "--no-open"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("survnet: error: --live-port") and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_an_operations_frames_carry_phase_and_battery_and_only_uavs_on_station_relay(pub):
    """Two clusters of ground agents 500 m apart, a UAV over each (out of radio range, R = 300 m): joined
    by a UAV on station between them, not by one on the ground there."""
    from bridge.run.result import FleetFrame

    ground = np.full((50, 2), 600.0)
    ground[:25, 0] = 100.0
    uav = np.array([[100.0, 600.0], [350.0, 600.0], [600.0, 600.0], [350.0, 600.0]])
    on, off = FleetFrame(np.array([0, 0, 0, -1]), np.array([80.0, 55.5, 30.2, np.nan])), \
        FleetFrame(np.array([0, 3, 0, -1]), np.array([80.0, 55.5, 30.2, np.nan]))
    for t, fleet in ((1, on), (2, off)):
        pub.publish(t, ground, uav, {"components": 0, "largest": 0, "coverage": 0}, fleet)
        (_, m), = _events(pub.url, 1)
        frame = m["frame"]
        assert frame["phase"] == fleet.phase.tolist() and frame["battery"] == [80, 56, 30, 255]
        assert len(set(frame["rank"])) == (1 if t == 1 else 2)  # UAV 1 on the ground links nobody


def test_survnet_run_live_of_an_operation_shows_what_the_run_records(tmp_path):
    """The live page of an operation gets the base and each frame's phases and batteries, those the
    run writes to trajectories.npz for that step."""
    import subprocess
    import sys

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "bridge.cli", "run", "scenarios/paper_boids.yaml", "--steps", "1500",
           "--planner", "relay", "--set", "uav.endurance_min=5", "--set", "uav.spares=2", "--out", str(out),
           "--quiet", "--no-plots", "--live", "--no-open"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("live view: http://127.0.0.1:"), (line, proc.stderr.read() if proc.poll() else "")
        url = line.split(": ", 1)[1].strip()
        html = urllib.request.urlopen(url, timeout=10).read().decode()
        assert '"base_m":[500.0,500.0]' in html and '"n_uavs":6' in html
        frames = [m["frame"] for _, m in _events(url, 6, timeout=60) if "frame" in m]
        assert proc.wait(timeout=240) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    with np.load(out / "trajectories.npz") as z:
        phase, battery, steps = z["uav_phase"], z["uav_battery_pct"], list(z["step"])
    assert frames
    for f in frames:
        k = steps.index(f["step"])
        assert f["phase"] == phase[k].tolist()
        assert f["battery"] == np.round(battery[k]).astype(int).tolist()

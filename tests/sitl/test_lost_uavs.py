"""Lost UAVs against `survnet mock` processes in real time: frozen (SIGSTOP) and resumed, or killed.

Before: a mock SIGKILLed mid-run gave `done: 300 steps`, exit 0 and `partial: false`; a frozen mock
that resumed after its UAVs were lost was still armed in GUIDED at 10 m, holding its last setpoint.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge import cli
from bridge.config import scenario_from_dict
from bridge.run.loop import RunHooks
from bridge.sitl.engine import run_sitl
from bridge.sitl.mavlink.link import connect
from tests.sitl.mock_process import mock_process

pytestmark = pytest.mark.e2e

BOIDS = str(Path(__file__).resolve().parents[2] / "scenarios" / "paper_boids.yaml")
LAND, RTL = 9, 6


def _scenario(urls, steps, **sitl):
    return scenario_from_dict({"seed": 4, "steps": steps, "engine": "sitl",
                               "uav": {"mobility": "multicopter", "n_uavs": len(urls)},
                               "ground": {"n_agents": 40}, "output": {"plots": False},
                               "sitl": {"autopilots": ",".join(urls), "speedup": 10.0, "position_source": "global",
                                        **sitl}})


def _signals_at(proc, plan: dict[int, signal.Signals]):
    """An on_step that sends ``proc`` the signal planned for each step."""

    def on_step(step, *_):
        if step in plan:
            os.kill(proc.pid, plan[step])

    return on_step


def _vehicle_state(url: str, timeout_s: float = 20.0, want=None) -> tuple[int, bool]:
    """(custom_mode, armed) from a HEARTBEAT of the vehicle at ``url`` (a second GCS on SERIAL1);
    with ``want(mode, armed)``, the first HEARTBEAT that satisfies it (else the last one seen)."""
    link = connect(url, 250, 190, time.monotonic)
    last = None
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for m in link.poll():
                if m.get_type() == "HEARTBEAT" and m.type == mavlink.MAV_TYPE_QUADROTOR:
                    last = (int(m.custom_mode), bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED))
                    if want is None or want(*last):
                        return last
            time.sleep(0.02)
    finally:
        link.close()
    assert last is not None, f"no HEARTBEAT from {url}"
    return last


@pytest.mark.parametrize("action, mode", [("land", LAND), pytest.param("rtl", RTL, marks=pytest.mark.slow)])
def test_a_frozen_autopilot_that_resumes_is_told_to_land_and_the_run_goes_on(action, mode):
    """UAV 1's mock is frozen at step 5 (lost after telemetry_timeout_s), resumed at step 25."""
    with mock_process(1) as a, mock_process(1) as b:
        # (land is the default: the key left out, the test runs on code that has none)
        sc = _scenario(a.serial0 + b.serial0, 70, **({"lost_uav_action": action} if action != "land" else {}))
        r = run_sitl(sc, RunHooks(on_step=_signals_at(b.proc, {5: signal.SIGSTOP, 25: signal.SIGCONT})))
        ev = r.extra["events"]
        assert r.steps_done == 70 and not r.partial, r.extra
        assert any("UAV 1 lost: no telemetry" in e for e in ev), ev
        name = action.upper()
        assert any(f"UAV 1 answered again: {name} sent" in e for e in ev), ev
        assert any(f"UAV 1 answered again: {name} confirmed" in e for e in ev), ev
        # it answered again while UAV 0 flew on: flown without its relay from the loss to the end
        assert r.extra["uavs_alive_at_end"] == 1 and r.extra["uav_steps_alive"][0] == 70
        lost_at = r.extra["uav_steps_alive"][1]
        assert 5 <= lost_at < 25 and r.extra["uav_steps_lost"] == 70 - lost_at
        # a second GCS sees it in LAND (landed, disarmed) or RTL: never GUIDED and armed
        got = _vehicle_state(b.serial1[0], want=lambda m, armed: m == mode and (action == "rtl" or not armed))
        assert got[0] == mode and (action == "rtl" or not got[1]), got
        assert _vehicle_state(a.serial1[0])[1] is False  # the survivor landed at the end


def test_every_uav_frozen_ends_the_run_at_once_and_they_land_when_resumed():
    """The issue's frozen mock: the run used to exit 0 with every UAV lost, and the vehicles, once
    resumed, hovered armed in GUIDED. LAND now waits in their sockets."""
    with mock_process(2) as mock:
        r = run_sitl(_scenario(mock.serial0, 200), RunHooks(on_step=_signals_at(mock.proc, {5: signal.SIGSTOP})))
        assert r.partial and r.steps_done < 200, r.extra
        failure = r.extra["failure"]
        assert failure.startswith(f"at step {r.steps_done + 1}: every UAV lost (UAV 0: no telemetry"), failure
        assert any("still silent: LAND sent without an answer" in e for e in r.extra["events"]), r.extra["events"]
        os.kill(mock.proc.pid, signal.SIGCONT)
        for url in mock.serial1:
            got = _vehicle_state(url, want=lambda m, armed: m == LAND)
            assert got[0] == LAND, got


class _KillAt:
    """survnet's progress bar, replaced: SIGKILLs ``proc`` when ``at`` steps are done."""

    proc = None
    at = 10

    def __init__(self, total, quiet, desc):
        self.n = 0

    def __call__(self, n):
        self.n += n
        if self.n == self.at:
            _KillAt.proc.kill()

    def close(self):
        pass


def test_a_mock_killed_with_every_uav_on_it_fails_the_run(tmp_path, capsys, monkeypatch):
    """The issue's SIGKILL at step 76: `done: 300 steps`, exit 0, partial false, before."""
    out = tmp_path / "r"
    with mock_process(2) as mock:
        _KillAt.proc = mock.proc
        monkeypatch.setattr(cli, "_Progress", _KillAt)
        rc = cli.main(["run", BOIDS, "--engine", "sitl", "--steps", "300", "--out", str(out), "--no-plots",
                       "--autopilot", ",".join(mock.serial0), "--set", "uav.n_uavs=2", "--set", "sitl.speedup=10",
                       "--set", "uav.mobility=multicopter", "--set", "sitl.position_source=global"])
    err = capsys.readouterr().err
    assert rc == 1, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["partial"] is True and 10 <= summary["steps_done"] < 300
    assert f"survnet: error: run failed at step {summary['steps_done'] + 1}: every UAV lost (UAV 0: " in err, err
    assert "Traceback" not in err
    ev = summary["sitl"]["events"]
    assert any("lost UAV 0 cannot be reached" in e for e in ev), ev
    assert summary["sitl"]["lost_uavs"] == {"0": "unreachable", "1": "unreachable"}


def test_the_lost_uav_action_is_validated_like_every_key(tmp_path, capsys):
    rc = cli.main(["run", BOIDS, "--engine", "sitl", "--out", str(tmp_path / "r"), "--set", "sitl.lost_uav_action=hover"])
    err = capsys.readouterr().err
    assert rc == 2 and "sitl.lost_uav_action: 'hover' is not allowed; choose one of: land, rtl" in err, err
    assert not (tmp_path / "r").exists()


class _CuttableLink:
    """A TCP relay in front of an autopilot's SERIAL0: :meth:`cut` closes the connections through
    it (the bridge sees its link closed); new ones are relayed again at once (the link comes back)."""

    def __init__(self, target_url: str) -> None:
        import socket
        import threading

        host, port = target_url.split(":")[1:]
        self.target = (host, int(port))
        self.server = socket.create_server(("127.0.0.1", 0))
        self.url = f"tcp:127.0.0.1:{self.server.getsockname()[1]}"
        self.socks: list = []
        self._threading = threading
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        import socket

        while True:
            try:
                client, _ = self.server.accept()
            except OSError:
                return
            upstream = socket.create_connection(self.target)
            self.socks += [client, upstream]
            for a, b in ((client, upstream), (upstream, client)):
                self._threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    @staticmethod
    def _pump(a, b) -> None:
        try:
            while data := a.recv(65536):
                b.sendall(data)
        except OSError:
            pass
        for s in (a, b):
            try:
                s.close()
            except OSError:
                pass

    def cut(self) -> None:
        import socket

        for s in self.socks:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self.socks = []

    def close(self) -> None:
        self.cut()
        self.server.close()


def test_a_closed_link_that_comes_back_is_opened_again_and_its_uav_told_to_land():
    with mock_process(1) as a, mock_process(1) as b:
        relay = _CuttableLink(b.serial0[0])
        try:
            sc = _scenario(a.serial0 + [relay.url], 40)
            r = run_sitl(sc, RunHooks(on_step=lambda step, *_: relay.cut() if step == 5 else None))
        finally:
            relay.close()
        ev = r.extra["events"]
        assert r.steps_done == 40 and not r.partial, r.extra
        # (seen by the watchdog, or by the step that reads the link: 'autopilot link closed' / 'link closed')
        assert any("UAV 1 lost: " in e and "link closed" in e for e in ev), ev
        assert any("UAV 1 answered again: LAND sent" in e for e in ev), ev
        assert r.extra["lost_uavs"] == {"1": "landed"}, ev
        got = _vehicle_state(b.serial1[0], want=lambda m, armed: m == LAND and not armed)
        assert got == (LAND, False), got


class _DyingLink:
    """A lost autopilot's link whose peer process is exiting: it reads as open, then closed."""

    def __init__(self, closes_at: float) -> None:
        self.closes_at = closes_at

    @property
    def closed(self) -> bool:
        return time.monotonic() >= self.closes_at

    def close(self) -> None:
        self.closes_at = 0.0


class _SilentClient:
    n_heartbeats = 3
    armed = True

    def __init__(self, link) -> None:
        self.link = link
        self.sent = []

    def pump(self, *_):
        from bridge.sitl.mavlink.link import LinkError

        if self.link.closed:
            raise LinkError("closed by peer")

    def send_mode(self, mode):
        self.sent.append(mode)

    def mode_label(self, mode):
        return "LAND"


def test_a_lost_link_that_closes_just_after_its_sibling_is_unreachable_not_silent():
    """Rehearsal on a loaded machine: a killed mock's second socket closed a few ms after the
    first, so the end of the run found its link open, sent LAND to nobody and called the UAV
    "still silent". Its link closing within the grace makes it unreachable."""
    from bridge.sitl.lost import LostUavs

    def refuse(i):
        raise OSError("connection refused")

    events: list[str] = []
    lost = LostUavs("land", refuse, events)
    dying, frozen = _SilentClient(_DyingLink(time.monotonic() + 0.15)), _SilentClient(_DyingLink(float("inf")))
    lost.add(0, 10, dying)
    lost.add(1, 10, frozen)
    assert lost.final_tasks() == []
    assert lost.outcomes() == {"0": "unreachable", "1": "silent"}, events
    assert any("lost UAV 0 cannot be reached (its link closed)" in e for e in events), events
    assert any("lost UAV 1 still silent: LAND sent without an answer" in e for e in events), events
    assert frozen.sent  # the frozen one finds LAND in its socket when it resumes

"""MAVLink 2 signing of the bridge's links (bridge/sitl/mavlink/signing.py, docs/SITL.md "Signing").

Once the bridge has given its autopilot the key (SETUP_SIGNING on SERIAL0, disarmed), unsigned,
wrong-key and replayed ARM / DO_SET_MODE / SET_POSITION_TARGET_LOCAL_NED have no effect on SERIAL1;
the world's signed servers ignore such frames too; a signed sitl run gives the same metrics as an
unsigned one; MAVProxy with the same key file flies the mock over a signed SERIAL1.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import socket
import stat
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from bridge.cli import main
from bridge.config import ConfigError, scenario_from_dict
from bridge.forms.key_file import passphrase_to_key, read_key
from bridge.models import wire
from bridge.run.loop import RunHooks
from bridge.sitl.engine import run_sitl
from bridge.sitl.mavlink import codec, framing, signing
from bridge.sitl.mavlink.link import MavLink, connect
from bridge.sitl.mavlink.servers import Server, service_planner_links
from bridge.sitl.vehicle.client import VehicleClient, drive
from bridge.sitl.vehicle.connection import ClientConfig
from mock_autopilot import CopterMode, MockFleet
from mock_autopilot.geodesy import GeoOrigin
from tests.conftest import wait_for
from tests.mock_autopilot.conftest import Gcs

KEY = passphrase_to_key("survnet-test-passphrase-0123456789")
WRONG = passphrase_to_key("not-the-key-passphrase-9876543210")


# ---- key files ------------------------------------------------------------------------------

def test_keys_new_writes_0600_and_never_overwrites(tmp_path, capsys):
    path = tmp_path / "swarm.key"
    assert main(["keys", "new", str(path)]) == 0
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    text = path.read_text()
    assert len(text.strip()) == 64 and text.endswith("\n")
    assert read_key(str(path)) == hashlib.sha256(text.strip().encode()).digest()
    assert main(["keys", "new", str(path)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
    assert path.read_text() == text
    other = tmp_path / "other.key"
    assert main(["keys", "new", str(other)]) == 0
    assert other.read_text() != text  # random, not derived from anything


@pytest.mark.skipif(importlib.util.find_spec("MAVProxy") is None, reason="MAVProxy not importable")
def test_the_key_is_what_mavproxy_makes_of_the_passphrase():
    from MAVProxy.modules.mavproxy_signing import SigningModule

    phrase = "0f" * 32
    assert passphrase_to_key(phrase) == SigningModule.passphrase_to_key(None, phrase)


@pytest.mark.parametrize("content, why", [(None, "No such file"), (b"", "passphrase of"),
                                          (b"short\n", "passphrase of"), (b"two words here, long enough\n", "ASCII"),
                                          (b"\xff" * 40, "not ASCII")])
def test_a_bad_key_file_is_a_config_error(tmp_path, content, why, capsys):
    path = tmp_path / "k"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(ConfigError, match=why):
        scenario_from_dict({"sitl": {"signing": {"key_file": str(path)}}})
    yml = tmp_path / "s.yaml"
    yml.write_text(f"sitl:\n  signing:\n    key_file: {path}\n")
    assert main(["config", str(yml)]) == 2
    assert "survnet: error" in capsys.readouterr().err


# ---- frames ---------------------------------------------------------------------------------

def _frame(msg, sysid=1, compid=1) -> bytes:
    return framing.pack(framing.new_encoder(sysid, compid), msg)


def _arm():
    return m.MAVLink_command_long_message(1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)


def test_signed_frames_verify_with_stock_pymavlink():
    signer = signing.LinkSigning(KEY, signing.LINK_ID_RADIO)
    frames = [signer.sign(_frame(_arm())) for _ in range(3)]
    for key, ok in ((KEY, True), (WRONG, False)):
        rx = m.MAVLink(None)
        rx.signing.secret_key = key
        rx.robust_parsing = True
        got = [x for x in rx.parse_buffer(b"".join(frames)) or [] if x.get_type() != "BAD_DATA"]
        assert (len(got) == 3) is ok and (not got or got[0].command == m.MAV_CMD_COMPONENT_ARM_DISARM)
    assert frames[0][-13] == signing.LINK_ID_RADIO
    ts = [int.from_bytes(f[-12:-6], "little") for f in frames]
    assert ts == sorted(set(ts)) and abs(ts[0] - signing.timestamp_now()) < 100_000  # within 1 s of now


def test_a_signed_decoder_drops_unsigned_wrong_key_and_replayed_frames():
    dec = codec.FastDecoder()
    dec.signing = signing.LinkSigning(KEY, 0, require=True)
    good = signing.LinkSigning(KEY, 3)
    bad = signing.LinkSigning(WRONG, 3)
    sp = codec.velocity_setpoint(0, 1, [1.0, 0.0, 0.0])
    adsb = codec.adsb_message(wire.ground_to_adsb(np.array([5]), np.zeros((1, 2)), np.zeros((1, 2)), GeoOrigin()), 0)
    assert dec.feed(_frame(sp)) == []
    assert dec.feed(bad.sign(_frame(sp))) == []
    assert dec.feed(m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(m.MAVLink(None), force_mavlink1=True)) == []
    signed = good.sign(_frame(sp))
    out = dec.feed(signed)
    assert [x.get_type() for x in out] == ["SET_POSITION_TARGET_LOCAL_NED"] and out[0].vx == 1.0
    assert dec.feed(signed) == []  # replayed: same timestamp
    batch = dec.feed(good.sign(_frame(adsb, 250)))  # the ADSB fast path behind a signature
    assert [x.get_type() for x in batch] == ["ADSB_BATCH"] and len(batch[0]) == 1
    assert dec.signing.rejected == 4
    assert dec.dropped == 5  # the MAVLink 1 frame counts twice: refused, then its tail skipped as garbage


def test_a_link_tracks_a_bounded_number_of_signing_streams():
    rx = signing.LinkSigning(KEY, 0, require=True)
    tx = signing.LinkSigning(KEY, 4)
    peer = tx.sign(_frame(_arm(), 200, 1))
    assert rx.accept(peer)
    for sysid in range(signing.MAX_STREAMS + 10):  # a key holder forging identities
        assert rx.accept(tx.sign(_frame(_arm(), sysid, 1)))
    assert len(rx.streams) == signing.MAX_STREAMS
    assert rx.accept(tx.sign(_frame(_arm(), 200, 1)))  # the real peer is not locked out
    forged = bytearray(tx.sign(_frame(_arm(), 0, 1)))
    forged[-1] ^= 0xFF
    assert not rx.accept(bytes(forged))  # and a bad signature still fails


# ---- the signed autopilot link --------------------------------------------------------------

@pytest.fixture
def signed_mock():
    """A lockstep mock whose SERIAL0 planner link has set up signing (vehicle disarmed)."""
    fleet = MockFleet(1, base_port=0, lockstep=True, boot="fast")
    fleet.start()
    link = connect(str(fleet.endpoints()[0]["serial0"]), codec.PLANNER_SYSID, codec.PLANNER_COMPID,
                   lambda: fleet.sim_time_s)
    link.sign_with(KEY, signing.LINK_ID_AUTOPILOT, require=False)
    client = VehicleClient(link, lambda: fleet.sim_time_s, ClientConfig(position_source="local"))

    def start():
        yield from client.wait_heartbeat()
        yield from client.setup_signing()

    drive([start()], lambda: fleet.advance(0.1))
    assert link.signing.require and link.signing.peer_signed
    rogue = Gcs(fleet, serial=1, sysid=255, compid=191)
    yield fleet, client, rogue
    rogue.close()
    link.close()
    fleet.close()


def _rogue_sign(rogue: Gcs, key: bytes) -> None:
    s = rogue.mav.signing
    s.secret_key, s.link_id, s.sign_outgoing = key, 9, True
    s.timestamp = max(s.timestamp, signing.timestamp_now())


def _bridge_sends(fleet, client, msg, seconds: float = 0.3) -> bytes:
    frame = client.link.send(msg)
    for _ in range(int(seconds / 0.1)):
        fleet.advance(0.1)
        client.pump()
    return frame


def _forged(rogue: Gcs, fleet, client, frames: list[bytes], seconds: float = 0.5) -> list:
    for f in frames:
        rogue.send_raw(f)
    got = rogue.step(seconds)
    client.pump()
    return [x for x in got if x.get_type() == "COMMAND_ACK"]


def test_forged_arm_and_mode_have_no_effect_on_a_signed_mock(signed_mock):
    fleet, client, rogue = signed_mock
    v = fleet.vehicles[0]
    rogue.heartbeats = False
    to_guided = m.MAVLink_command_long_message(1, 1, 176, 0, 1, CopterMode.GUIDED, 0, 0, 0, 0, 0)
    to_loiter = m.MAVLink_command_long_message(1, 1, 176, 0, 1, CopterMode.LOITER, 0, 0, 0, 0, 0)
    _bridge_sends(fleet, client, to_guided)
    assert v.mode == CopterMode.GUIDED
    # unsigned, then wrong-key
    assert _forged(rogue, fleet, client, [to_loiter.pack(rogue.mav), _arm().pack(rogue.mav)]) == []
    _rogue_sign(rogue, WRONG)
    assert _forged(rogue, fleet, client, [to_loiter.pack(rogue.mav), _arm().pack(rogue.mav)]) == []
    assert v.mode == CopterMode.GUIDED and not v.armed
    # replayed: the bridge's own signed LOITER and ARM, sent again after it undid them
    loiter_frame = _bridge_sends(fleet, client, to_loiter)
    assert v.mode == CopterMode.LOITER
    _bridge_sends(fleet, client, to_guided)
    arm_frame = _bridge_sends(fleet, client, _arm())
    assert v.armed
    _bridge_sends(fleet, client, m.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0))
    assert not v.armed and v.mode == CopterMode.GUIDED
    assert _forged(rogue, fleet, client, [loiter_frame, arm_frame]) == []
    assert v.mode == CopterMode.GUIDED and not v.armed
    # the control: the same commands signed with the key (a new stream) are obeyed on SERIAL1
    _rogue_sign(rogue, KEY)
    acks = _forged(rogue, fleet, client, [to_loiter.pack(rogue.mav)])
    assert [a.result for a in acks] == [0] and v.mode == CopterMode.LOITER


def test_forged_velocity_setpoints_have_no_effect_on_a_signed_mock(signed_mock):
    fleet, client, rogue = signed_mock
    rest = client.prepare()  # heartbeat and signing done already: streams, GUIDED, arm, takeoff
    drive([rest], lambda: fleet.advance(0.1))
    assert client.airborne and client.link.signing.require

    def speed() -> float:
        return float(np.hypot(*fleet.state.velocity_ned_m_s[0, :2]))

    def north(rogue_mav=None) -> bytes:
        msg = codec.velocity_setpoint(0, 1, [4.0, 0.0, 0.0])
        return msg.pack(rogue_mav) if rogue_mav is not None else client.link.send(msg)

    for _ in range(30):  # settle the hover
        fleet.advance(0.1)
        client.pump()
    assert speed() < 0.05
    replay = [north() for _ in range(3)]  # the bridge flies north for a moment, then stops
    for _ in range(10):
        fleet.advance(0.1)
        client.pump()
    assert speed() > 0.5
    client.send_velocity(np.zeros(3))
    for _ in range(60):
        fleet.advance(0.1)
        client.pump()
    assert speed() < 0.05

    def flood(frames_of) -> float:
        top = 0.0
        for _ in range(20):
            for f in frames_of():
                rogue.send_raw(f)
            rogue.step(0.1)
            client.pump()
            top = max(top, speed())
        return top

    assert flood(lambda: [north(rogue.mav)]) < 0.05  # unsigned
    _rogue_sign(rogue, WRONG)
    assert flood(lambda: [north(rogue.mav)]) < 0.05  # wrong key
    assert flood(lambda: replay) < 0.05  # the bridge's own frames again
    _rogue_sign(rogue, KEY)
    assert flood(lambda: [north(rogue.mav)]) > 0.5  # the control: signed with the key, it flies


# ---- the world's servers --------------------------------------------------------------------

@pytest.mark.parametrize("link_id", [signing.LINK_ID_GROUND, signing.LINK_ID_RADIO])
def test_signed_servers_ignore_unsigned_wrong_key_and_replayed_frames(link_id):
    srv = Server(0, codec.GROUND_STATION_SYSID, 1, time.monotonic)
    srv.sign_with(KEY, link_id)
    pending: list = []
    links: dict = {}
    seen: list = []

    def service(rounds: int = 5) -> None:
        nonlocal pending
        for _ in range(rounds):
            pending = service_planner_links(srv, pending, links, lambda uav, msgs: seen.extend(msgs))
            time.sleep(0.01)

    raw = socket.create_connection(("127.0.0.1", srv.port))
    hb = m.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3)
    cov = codec.sync_message("cov", 7, 0)
    try:
        raw.sendall(_frame(hb, 3, 191) + _frame(cov, 3, 191))
        service()
        raw.sendall(signing.LinkSigning(WRONG, link_id).sign(_frame(hb, 3, 191)))
        service()
        assert links == {} and seen == []
        good = signing.LinkSigning(KEY, link_id)
        first = good.sign(_frame(hb, 3, 191)) + good.sign(_frame(cov, 3, 191))
        raw.sendall(first)
        service()
        assert list(links) == [2] and [x.get_type() for x in seen] == ["HEARTBEAT", "NAMED_VALUE_INT"]
        seen.clear()
        raw.sendall(first + _frame(cov, 3, 191))  # replayed and unsigned
        service()
        assert seen == [] and links[2].signing.rejected >= 3
        # what the server sends is signed: a planner's signed link takes it
        client = MavLink(raw, 3, 191, time.monotonic)
        client.sign_with(KEY, link_id)
        links[2].send(cov)
        deadline = time.monotonic() + 2.0
        got: list = []
        while not got and time.monotonic() < deadline:
            got = client.poll(0.05)
        assert [x.get_type() for x in got] == ["NAMED_VALUE_INT"]
    finally:
        raw.close()
        srv.close()


# ---- whole runs -----------------------------------------------------------------------------

def _run(tmp_path, name: str, key_file: str) -> bytes:
    yml = tmp_path / "s.yaml"
    yml.write_text("seed: 3\nsteps: 25\nuav: {n_uavs: 3, mobility: multicopter}\nground: {n_agents: 60}\n"
                   "planner: {kind: relay}\nsitl: {mock_base_port: 0, mock_boot: fast}\n")
    out = tmp_path / name
    args = ["run", str(yml), "--engine", "sitl", "--out", str(out), "--no-plots", "--quiet"]
    if key_file:
        args += ["--set", f"sitl.signing.key_file={key_file}"]
    assert main(args) == 0
    return out


@pytest.mark.e2e
def test_a_signed_sitl_run_gives_the_same_metrics_as_an_unsigned_one(tmp_path):
    key = tmp_path / "k"
    assert main(["keys", "new", str(key)]) == 0
    plain, signed = _run(tmp_path, "plain", ""), _run(tmp_path, "signed", str(key))
    assert (signed / "metrics.csv").read_bytes() == (plain / "metrics.csv").read_bytes()
    # and the signed run really was signed: the autopilot link's frames carry signatures both ways
    rx = m.MAVLink(None)
    rx.robust_parsing = True
    msgs = rx.parse_buffer((signed / "tlogs" / "uav0.tlog").read_bytes()) or []
    flags = [x.get_header().incompat_flags & 1 for x in msgs if x.get_type() != "BAD_DATA"]
    assert sum(flags) > 0.9 * len(flags)
    rx = m.MAVLink(None)
    rx.robust_parsing = True
    rx.parse_buffer((plain / "tlogs" / "uav0.tlog").read_bytes())
    assert rx.signing.sig_count == 0


# ---- MAVProxy -------------------------------------------------------------------------------

@pytest.mark.clients
@pytest.mark.e2e
@pytest.mark.skipif(importlib.util.find_spec("MAVProxy") is None, reason="MAVProxy not importable")
def test_mavproxy_with_the_key_file_flies_the_mock_over_a_signed_serial1(tmp_path):
    key_file = tmp_path / "swarm.key"
    assert main(["keys", "new", str(key_file)]) == 0
    phrase = key_file.read_text().strip()
    fleet = MockFleet(1, base_port=0, speedup=4.0)
    fleet.start()
    v = fleet.vehicles[0]
    # the bridge's way in: SETUP_SIGNING on SERIAL0 (accepts unsigned), disarmed
    with socket.create_connection(("127.0.0.1", fleet.endpoints()[0]["serial0_port"])) as s0:
        s0.sendall(_frame(m.MAVLink_setup_signing_message(1, 0, list(read_key(str(key_file))),
                                                          signing.timestamp_now()), 255, 190))
        assert wait_for(lambda: v.signing.enabled, 5)
    port = fleet.endpoints()[0]["serial1_port"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=tcp:127.0.0.1:{port}", "--nowait",
         f"--state-basedir={tmp_path}", "--no-state", "--default-modules=cmdlong,mode,arm,signing"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        env=dict(os.environ, HOME=str(tmp_path)), cwd=str(tmp_path), text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
    reader.start()

    def send(line: str) -> None:
        proc.stdin.write(line + "\n")
        proc.stdin.flush()

    try:
        assert wait_for(lambda: v.ekf_ok, 20)
        send("mode guided")  # unsigned (no key yet): ignored on SERIAL1
        time.sleep(2.0)
        assert v.mode != CopterMode.GUIDED
        send(f"signing key {phrase}")
        send("mode guided")
        assert wait_for(lambda: v.mode == CopterMode.GUIDED, 10)
        send("arm throttle")
        assert wait_for(lambda: v.armed, 10)
        send("takeoff 10")
        assert wait_for(lambda: fleet.state.position_ned_m[0][2] < -9.5, 20)
    finally:
        try:
            proc.stdin.close()
            proc.wait(timeout=10)
        except Exception:  # noqa: BLE001 - a hung MAVProxy must not hang the suite
            proc.kill()
            proc.wait()
        reader.join(timeout=5)
        fleet.close()
    assert "Traceback" not in "".join(lines)





def _world(sc):
    """The world (run_sitl) in a thread: (thread, the external planners' URLs, {"r": result or "exc": error})."""
    urls, started, out = {}, threading.Event(), {}

    def announce(u):
        urls.update(u)
        started.set()

    def run():
        try:
            out["r"] = run_sitl(sc, RunHooks(announce=announce))
        except Exception as exc:  # noqa: BLE001 - handed to the test
            out["exc"] = exc
            started.set()

    t = threading.Thread(target=run, daemon=True)
    t.start()
    assert started.wait(30)
    return t, urls, out


def _external_scenario(key_file: str, **sitl):
    return scenario_from_dict({"seed": 4, "steps": 15, "ground": {"n_agents": 40}, "uav": {"n_uavs": 2,
                               "mobility": "multicopter"}, "engine": "sitl", "output": {"plots": False},
                               "sitl": {"mock_base_port": 0, "mock_boot": "fast", "external_planners": [1],
                                        "signing": {"key_file": key_file}, **sitl}})


@pytest.mark.e2e
def test_survnet_plan_signs_its_links_and_an_unsigned_planner_is_never_let_in(tmp_path):
    from bridge.sitl.external import run_plan

    key = tmp_path / "k"
    assert main(["keys", "new", str(key)]) == 0
    sc = _external_scenario(str(key))
    world, urls, out = _world(sc)
    u = urls[1]
    assert run_plan(sc, 1, u["autopilot"], u["radio"], u["ground"], log=lambda m: None) == 0
    world.join(120)
    assert out["r"].steps_done == 15 and not out["r"].partial, out
    # the same world, and a planner without the key: never identified, so the world gives up on it
    sc = _external_scenario(str(key), external_timeout_s=3.0)
    world, urls, out = _world(sc)
    u = urls[1]
    unsigned = _external_scenario("", external_step_timeout_s=3.0)
    plan = threading.Thread(target=lambda: out.update(plan=_try(run_plan, unsigned, 1, u["autopilot"], u["radio"],
                                                                 u["ground"], log=lambda m: None)), daemon=True)
    plan.start()
    world.join(60)
    plan.join(60)
    assert "exc" in out and "connect" in str(out["exc"]).lower(), out


def _try(fn, *a, **k):
    try:
        return fn(*a, **k)
    except Exception as exc:  # noqa: BLE001
        return exc

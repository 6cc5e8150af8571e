"""The viewer in headless Chromium: what is drawn is what trajectories.npz says.

Needs Debian's chromium and chromium-driver (``make browser``) and selenium (test extra); skips
with the reason where either is absent. Pixels are read back from the canvases themselves
(``toDataURL``), at the places the page's own transform (``data-ox/oy/scale``) puts each UAV.
"""

import base64
import io
import threading
import time

import numpy as np
import pytest

from bridge.cli import main
from bridge.view.headless import find_browser
from bridge.view.page import write_page
from bridge.view.payload import load_run

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(find_browser() is None, reason="chromium/chromedriver not installed (make browser)")]
webdriver = pytest.importorskip("selenium.webdriver", reason="selenium not installed (pip install -e '.[test]')")
Image = pytest.importorskip("PIL.Image")

UAV_RGB = np.array([214, 0, 111])  # viewer.js UAV_COLOUR
CURSOR_RGB = np.array([255, 32, 0])  # viewer.js CURSOR_COLOUR
BASE_RGB = np.array([0, 128, 106])  # viewer.js BASE_COLOUR
HOME_RGB = np.array([255, 160, 0])  # viewer.js HOME_COLOUR: the ring of a UAV going home
LOST_RGB = np.array([80, 80, 80])  # viewer.js LOST_COLOUR
TRANSIT_HOME, TURNAROUND, READY, LOST = 2, 3, 4, -1  # bridge/models/relief.py Phase (-1: lost)


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    from bridge.view.headless import make_driver

    d = make_driver(tmp_path_factory.mktemp("chromium-profile"))
    yield d
    d.quit()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("browser") / "run"
    # relay spreads the UAVs out, so each is at its own spot
    assert main(["run", "scenarios/paper_boids.yaml", "--steps", "400", "--planner", "relay", "--out", str(out),
                 "--quiet", "--no-plots"]) == 0
    return out


@pytest.fixture(scope="module")
def op_dir(tmp_path_factory):
    """An operation: 5-minute packs, 2 spares for 4 stations at the base (the field's centre), a loss at step 700."""
    out = tmp_path_factory.mktemp("browser-op") / "run"
    assert main(["run", "scenarios/paper_boids.yaml", "--steps", "900", "--planner", "relay", "--out", str(out),
                 "--quiet", "--no-plots", "--set", "uav.endurance_min=5", "--set", "uav.spares=2",
                 "--set", "uav.turnaround_min=1", "--set", "faults.uav_loss=[700]"]) == 0
    return out


def _canvas(driver, element_id):
    url = driver.execute_script(f"return document.getElementById('{element_id}').toDataURL('image/png')")
    rgba = Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))).convert("RGBA")
    white = Image.new("RGBA", rgba.size, (255, 255, 255, 255))  # as the page shows it
    return np.asarray(Image.alpha_composite(white, rgba).convert("RGB")).astype(int)


def _move_slider(driver, frame):
    driver.execute_script("const s = document.getElementById('slider'); s.value = arguments[0];"
                          "s.dispatchEvent(new Event('input'));", frame)
    deadline = time.monotonic() + 5
    while driver.execute_script("return document.body.dataset.frame") != str(frame):
        assert time.monotonic() < deadline, "page did not redraw"
        time.sleep(0.02)


def _uav_pixels(driver, uav_xy):
    """Canvas pixel (col, row) of each UAV at field position ``uav_xy`` (U, 2), by the page's transform."""
    ds = driver.execute_script("return Object.assign({}, document.getElementById('field').dataset)")
    ox, oy, scale, dpr = (float(ds[k]) for k in ("ox", "oy", "scale", "dpr"))
    return [(round((ox + y * scale) * dpr), round((oy - x * scale) * dpr)) for x, y in uav_xy]


def _is_uav(img, col, row):
    """A UAV marker (a filled 7 px disc) covers the 7 x 7 pixels around its centre; a 2 px link line cannot."""
    patch = img[row - 3:row + 4, col - 3:col + 4]
    return patch.shape[:2] == (7, 7) and np.abs(patch - UAV_RGB).max() <= 12


def test_slider_draws_uavs_where_trajectories_say(driver, run_dir, tmp_path):
    traj, _ = load_run(run_dir)
    page = write_page(run_dir, tmp_path / "view.html", max_frames=100)  # every 4th frame
    driver.get(page.resolve().as_uri())
    steps = driver.execute_script("return window.survnet.data.steps")
    cursor0 = int(driver.execute_script("return document.getElementById('chart').dataset.cursorX"))

    seen = {}
    for frame in (len(steps) // 3, len(steps) - 1):
        _move_slider(driver, frame)
        step = steps[frame]
        assert driver.execute_script("return document.body.dataset.step") == str(step)
        k = list(traj["step"]).index(step)
        img = _canvas(driver, "field")
        pix = _uav_pixels(driver, traj["uav_xy"][k])
        for col, row in pix:
            assert _is_uav(img, col, row), (step, col, row, img[row, col])
        seen[frame] = (img, pix)
        chart = _canvas(driver, "chart")
        x = int(driver.execute_script("return document.getElementById('chart').dataset.cursorX"))
        expect = driver.execute_script("return Math.round(window.survnet.chartX(arguments[0]))", step)
        assert x == expect
        assert np.abs(chart[40, x] - CURSOR_RGB).max() <= 12  # the cursor is drawn there
    (f1, (_, pix1)), (f2, (img2, pix2)) = seen.items()
    moved = [p for p in pix1 if min(np.hypot(p[0] - q[0], p[1] - q[1]) for q in pix2) > 12]
    assert moved, "UAVs did not move between the two frames; pick frames further apart"
    for col, row in moved:  # the old positions are no longer drawn as UAVs
        assert not _is_uav(img2, col, row)
    assert int(driver.execute_script("return document.getElementById('chart').dataset.cursorX")) > cursor0
    driver.save_screenshot(str(tmp_path / "viewer.png"))
    assert (tmp_path / "viewer.png").stat().st_size > 10_000


def test_hover_shows_uav_id_and_state(driver, run_dir, tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains

    page = write_page(run_dir, tmp_path / "view.html", max_frames=100)
    driver.get(page.resolve().as_uri())
    _move_slider(driver, 50)
    x, y = driver.execute_script("return window.survnet.state.drawn[2]")
    field = driver.find_element("id", "field")
    w, h = field.size["width"], field.size["height"]
    # selenium 4 offsets are from the element's centre; +1 px for the border
    ActionChains(driver).move_to_element_with_offset(field, int(x - w / 2) + 1, int(y - h / 2) + 1).perform()
    deadline = time.monotonic() + 5
    while "UAV 2" not in (tip := driver.find_element("id", "tip").text):
        assert time.monotonic() < deadline, tip
        time.sleep(0.05)
    assert "m/s" in tip and "covers" in tip

    # a ground agent away from the UAVs and from its neighbours
    g = np.array(driver.execute_script(
        "const S = window.survnet, g = S.data.ground[S.state.frame], out = [];"
        "for (let i = 0; i < S.data.n; i++) out.push([S.px(g[2 * i + 1]), S.py(g[2 * i])]); return out;"))
    uav = np.array(driver.execute_script("return window.survnet.state.drawn"))
    d_uav = np.hypot(*(g[:, None, :] - uav[None, :, :]).transpose(2, 0, 1)).min(axis=1)
    d_g = np.hypot(*(g[:, None, :] - g[None, :, :]).transpose(2, 0, 1)) + np.eye(len(g)) * 1e9
    i = int(np.flatnonzero((d_uav > 15) & (d_g.min(axis=1) > 4))[0])
    ActionChains(driver).move_to_element_with_offset(field, int(g[i, 0] - w / 2) + 1, int(g[i, 1] - h / 2) + 1).perform()
    deadline = time.monotonic() + 5
    while f"ground agent {i}\n" not in (tip := driver.find_element("id", "tip").text) + "\n":
        assert time.monotonic() < deadline, tip
        time.sleep(0.05)
    assert "component #" in tip


def _hover(driver, x, y, wanted):
    """Move the mouse to page point (x, y) of the field; the tip's text once it contains ``wanted``."""
    from selenium.webdriver.common.action_chains import ActionChains

    field = driver.find_element("id", "field")
    w, h = field.size["width"], field.size["height"]
    # selenium 4 offsets are from the element's centre; +1 px for the border
    ActionChains(driver).move_to_element_with_offset(field, int(x - w / 2) + 1, int(y - h / 2) + 1).perform()
    deadline = time.monotonic() + 5
    while wanted not in (tip := driver.find_element("id", "tip").text):
        assert time.monotonic() < deadline, tip
        time.sleep(0.05)
    return tip


def test_an_operations_page_shows_the_base_each_battery_and_who_is_going_home(driver, op_dir, tmp_path):
    traj, metrics = load_run(op_dir)
    page = write_page(op_dir, tmp_path / "view.html")  # 900 frames: every one kept
    driver.get(page.resolve().as_uri())
    phase, battery = traj["uav_phase"], traj["uav_battery_pct"]
    # a step at which metrics.csv has UAVs in transit and one of them flies home, apart from the others
    pick = None
    for k in np.flatnonzero((phase == TRANSIT_HOME).any(axis=1)):
        if metrics["in_transit"][traj["step"][k] - 1] == 0:
            continue
        xy = np.array(_uav_pixels(driver, traj["uav_xy"][k]))
        for a in np.flatnonzero(phase[k] == TRANSIT_HOME):
            others = np.delete(xy, a, axis=0)
            base = np.array(_uav_pixels(driver, [traj["base_xy_m"]])[0])
            if np.hypot(*(others - xy[a]).T).min() > 30 and np.hypot(*(base - xy[a])) > 60:
                pick = (int(k), int(a))
                break
        if pick:
            break
    assert pick, "no UAV flies home apart from the others in this run"
    k, a = pick
    _move_slider(driver, k)
    step = int(traj["step"][k])
    readout = driver.find_element("id", "step").text
    assert f"in transit {metrics['in_transit'][step - 1]}" in readout, readout
    img = _canvas(driver, "field")

    # the base: a square of its own colour at uav.base_m
    col, row = _uav_pixels(driver, [traj["base_xy_m"]])[0]
    patch = img[row - 8:row + 9, col - 8:col + 9]
    assert (np.abs(patch - BASE_RGB).max(axis=2) <= 12).sum() > 100, "no base marker at uav.base_m"
    # the UAV going home: its disc, ringed in amber
    col, row = _uav_pixels(driver, [traj["uav_xy"][k][a]])[0]
    assert _is_uav(img, col, row)
    ring = [img[int(round(row + 11 * np.sin(t))), int(round(col + 11 * np.cos(t)))] for t in np.arange(8) * np.pi / 4]
    assert sum(np.abs(px - HOME_RGB).max() <= 40 for px in ring) >= 5, ring
    # its hover: which UAV, its battery, going home
    x, y = driver.execute_script("return window.survnet.state.drawn[arguments[0]]", a)
    tip = _hover(driver, x, y, f"UAV {a}\n")
    assert f"battery {int(np.round(battery[k, a]))}%" in tip and "going home" in tip, tip
    assert "not relaying" in tip
    driver.save_screenshot(str(tmp_path / "operation.png"))


def test_an_operations_page_draws_the_uavs_on_the_ground_at_the_base_and_the_lost_one(driver, op_dir, tmp_path):
    traj, _ = load_run(op_dir)
    page = write_page(op_dir, tmp_path / "view.html")
    driver.get(page.resolve().as_uri())
    phase, xy = traj["uav_phase"], traj["uav_xy"]
    # a frame after the loss at step 700 with a UAV on the ground at the base and none taking off there
    airborne_at_base = ~np.isin(phase, (TURNAROUND, READY, LOST)) & (
        np.hypot(*(xy - traj["base_xy_m"]).transpose(2, 0, 1)) < 20)
    fits = (phase == LOST).any(axis=1) & np.isin(phase, (TURNAROUND, READY)).any(axis=1) & ~airborne_at_base.any(axis=1)
    assert fits.any(), "no frame with a lost UAV and one on the ground alone at the base"
    k = int(np.flatnonzero(fits)[-1])
    lost = np.flatnonzero(phase[k] == LOST)
    ground = np.flatnonzero(np.isin(phase[k], (TURNAROUND, READY)))
    assert len(lost) == 1
    _move_slider(driver, k)
    img = _canvas(driver, "field")
    # the lost UAV: a grey cross where it came down, no UAV disc
    col, row = _uav_pixels(driver, [traj["uav_xy"][k][lost[0]]])[0]
    assert not _is_uav(img, col, row)
    assert (np.abs(img[row - 5:row + 6, col - 5:col + 6] - LOST_RGB).max(axis=2) <= 30).sum() >= 12
    # a UAV on the ground: a hollow disc (white inside, its colour around) at the base; the last one
    # drawn, as several there overlap
    col, row = _uav_pixels(driver, [traj["uav_xy"][k][ground[-1]]])[0]
    assert np.abs(img[row, col] - 255).max() <= 12 and not _is_uav(img, col, row)
    around = [img[int(round(row + 5 * np.sin(t))), int(round(col + 5 * np.cos(t)))] for t in np.arange(8) * np.pi / 4]
    assert sum(np.abs(px - UAV_RGB).max() <= 40 for px in around) >= 6, around
    x, y = driver.execute_script("return window.survnet.state.drawn[arguments[0]]", int(lost[0]))
    assert "lost" in _hover(driver, x, y, f"UAV {lost[0]}\n")
    x, y = driver.execute_script("return window.survnet.state.drawn[arguments[0]]", int(ground[0]))
    assert "on the ground at the base" in _hover(driver, x, y, "on the ground")


def test_play_advances_and_reports_frame_rate(driver, run_dir, tmp_path):
    page = write_page(run_dir, tmp_path / "view.html")
    driver.get(page.resolve().as_uri())
    driver.execute_script("document.getElementById('speed').value = '100';"
                          "document.getElementById('speed').dispatchEvent(new Event('change'));"
                          "document.getElementById('play').click()")
    time.sleep(1.6)
    fps, step = driver.execute_script("return [window.survnet.state.fps, window.survnet.state.step]")
    assert step > 50 and fps > 5


def test_live_page_follows_a_publishing_loop(driver):
    from bridge.view.live import LivePublisher

    meta = {"field_size_m": 1000.0, "radio_range_m": 300.0, "ground_link_range_m": 30.0, "n_ground": 20,
            "n_uavs": 2, "total_steps": 5000, "title": "live test"}
    pub = LivePublisher(meta, rate_hz=30).start()
    stop = threading.Event()
    last = {}

    def loop():
        t = 0
        while not stop.is_set() and t < 5000:
            t += 1
            uav = np.array([[200.0 + t * 0.1, 300.0], [700.0, 600.0 - t * 0.1]])
            last["t"] = t
            pub.publish(t, np.full((20, 2), 500.0), uav, {"components": 3, "largest": 10, "coverage": 4})
            time.sleep(0.002)

    th = threading.Thread(target=loop)
    th.start()
    try:
        driver.get(pub.url)
        deadline = time.monotonic() + 10
        while driver.execute_script("return window.survnet.data.steps.length") < 10:
            assert time.monotonic() < deadline, "no frames arrived"
            time.sleep(0.05)
        driver.execute_script("document.getElementById('follow').checked = false")
        time.sleep(0.1)
        step = int(driver.execute_script("return document.body.dataset.step"))
        img = _canvas(driver, "field")
        uav = [[200.0 + step * 0.1, 300.0], [700.0, 600.0 - step * 0.1]]
        for col, row in _uav_pixels(driver, uav):
            assert _is_uav(img, col, row)
        assert driver.execute_script("return window.survnet.data.comp.length") >= step
    finally:
        stop.set()
        th.join()
        pub.close(linger_s=1.0)
    deadline = time.monotonic() + 5
    while "finished" not in driver.find_element("id", "status").text:
        assert time.monotonic() < deadline, driver.find_element("id", "status").text
        time.sleep(0.05)

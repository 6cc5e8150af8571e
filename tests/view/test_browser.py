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

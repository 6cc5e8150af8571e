"""Frame rate of the viewer page in headless Chromium (Debian chromium + chromium-driver, `make browser`).

    survnet run scenarios/paper_boids.yaml --out /tmp/x        # 22000 steps x 100 agents, ~15 s
    .venv/bin/python benchmarks/bench_view.py /tmp/x [--seconds 5] [--repeats 3]

Prints the page's size and load time (navigation to first drawn frame), then, for each playback
speed, the requestAnimationFrame rate while playing (the page's own counter, frames/s; 60 is the
browser's cap) and the JS time of one redraw (ms), mean ± sd over the repeats; then the time of a
full redraw forced to pixels (400 frames across the run, uncapped by the display).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from bridge.view.headless import make_driver
from bridge.view.page import write_page


def _play(driver, speed: int, seconds: float) -> tuple[float, float, int]:
    driver.execute_script(
        "const s = document.getElementById('speed'); s.value = String(arguments[0]);"
        "s.dispatchEvent(new Event('change')); window.survnet.setFrame(0);"
        "if (!window.survnet.state.playing) document.getElementById('play').click();", speed)
    time.sleep(0.5)  # skip the first, partial second of the fps counter
    fps = []
    for _ in range(max(1, int(seconds))):
        time.sleep(1.0)
        fps.append(driver.execute_script("return window.survnet.state.fps"))
    ms, step = driver.execute_script("return [window.survnet.state.drawMs, window.survnet.state.step]")
    driver.execute_script("if (window.survnet.state.playing) document.getElementById('play').click();")
    return statistics.mean(fps), ms, step


def _forced(driver, trail: int, n: int = 400) -> float:
    """ms per full redraw, rasterised (getImageData waits for the pixels), ``n`` frames across the run."""
    return driver.execute_script(
        "const S = window.survnet, n = arguments[1], F = S.data.steps.length; S.state.trail = arguments[0];"
        "const t0 = performance.now();"
        "for (let i = 0; i < n; i++) { S.setFrame(Math.floor(i * (F - 1) / (n - 1))); S.drawNow(); }"
        "return (performance.now() - t0) / n;", trail, n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--speeds", default="500,2000,10000", help="playback speeds, steps/s")
    args = ap.parse_args()
    page = write_page(args.run_dir, Path(tempfile.mkdtemp()) / "view.html")
    print(f"page {page.stat().st_size / 1e6:.1f} MB")
    results: dict[int, list] = {int(s): [] for s in args.speeds.split(",")}
    loads, forced = [], []
    for _ in range(args.repeats):
        driver = make_driver(tempfile.mkdtemp(prefix="bench-view-"))
        try:
            t0 = time.perf_counter()
            driver.get(page.resolve().as_uri())
            while not driver.execute_script("return window.survnet && window.survnet.state.frames > 0"):
                time.sleep(0.01)
            loads.append(time.perf_counter() - t0)
            frames = driver.execute_script("return window.survnet.data.steps.length")
            for speed in results:
                results[speed].append(_play(driver, speed, args.seconds))
            forced.append((_forced(driver, 1000), _forced(driver, 10**9)))
        finally:
            driver.quit()
    sd = lambda xs: statistics.stdev(xs) if len(xs) > 1 else 0.0  # noqa: E731
    print(f"{frames} frames in the page; load to first frame {statistics.mean(loads):.2f} ± {sd(loads):.2f} s")
    for speed, rs in results.items():
        fps, ms = [r[0] for r in rs], [r[1] for r in rs]
        print(f"play {speed:>6} steps/s: {statistics.mean(fps):5.1f} ± {sd(fps):4.1f} fps, "
              f"redraw {statistics.mean(ms):.2f} ± {sd(ms):.2f} ms (JS), {args.repeats} x {args.seconds:g} s")
    for k, name in ((0, "1000-step trails"), (1, "whole trails")):
        ms = [f[k] for f in forced]
        print(f"rasterised redraw, {name}: {statistics.mean(ms):.2f} ± {sd(ms):.2f} ms "
              f"(= {1000 / statistics.mean(ms):.0f} frames/s uncapped)")


if __name__ == "__main__":
    main()

"""Fuzz campaign: hostile frames thrown at every receive path, counting crashes (target 0).

    python benchmarks/fuzz_campaign.py --path decoder --frames 1000000
    python benchmarks/fuzz_campaign.py --path all --frames 1000000   # one path after another

Paths (tests/fuzzing.py): ``decoder`` and ``decoder-signed`` (bridge.sitl.mavlink.codec.FastDecoder),
``mock-vehicle`` (the mock's parser and handlers), ``ground-station`` and ``radio-hub`` (the world's
servers over loopback TCP), ``lockstep-port`` (the mock's control port; a "frame" is a line). The
mix per frame: random bytes, valid frames with random payload bytes, valid frames with
extreme/NaN/inf fields, truncated frames, one frame inside another, MAVLink 1.

Printed per path: frames sent and frames/s, crashes (an exception out of the receiver, a handler
error the mock swallowed, a NaN the bridge should have filtered, a non-finite vehicle state),
still-answering checks passed/run (every ``--check-every`` frames and at the end), RSS before and
after (KiB, this process: at the start, after the first check, at the end; run one path per
process for a clean figure). docs/SITL.md "Fuzzing"
has the figures.
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests import fuzzing as F  # noqa: E402

PATHS = {
    "decoder": lambda seed: F.DecoderTarget(seed=seed),
    "decoder-signed": lambda seed: F.DecoderTarget(signed=True, seed=seed),
    "mock-vehicle": lambda seed: F.MockVehicleTarget(),
    "ground-station": lambda seed: F.GroundStationTarget(),
    "radio-hub": lambda seed: F.RadioHubTarget(),
    "lockstep-port": lambda seed: F.LockstepPortTarget(seed),
}


def run_path(name: str, frames: int, seed: int, batch: int, check_every: int) -> dict:
    """Fuzz one path; returns its figures (frames, seconds, crashes, checks, RSS)."""
    target = PATHS[name](seed)
    rss0 = F.rss_kib()  # after the target is set up: what follows is the fuzzing's own growth
    rss_warm = None
    gen = F.FrameGen(seed, target.msg_ids, target.sysids, target.signers)
    crashes: list[str] = []
    checks = passed = 0
    sent = 0
    t0 = time.perf_counter()
    next_check = check_every
    try:
        while sent < frames:
            n = min(batch, frames - sent)
            data = target.lines(n) if name == "lockstep-port" else gen.chunk(n)
            try:
                target.feed(data)
                target.settle()
            except Exception as exc:  # noqa: BLE001 - every failure is a finding, counted
                crashes.append(f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}")
            sent += n
            if sent >= next_check or sent >= frames:
                next_check += check_every
                checks += 1
                if rss_warm is None:
                    rss_warm = F.rss_kib()  # after the first check_every frames (caches filled)
                try:
                    passed += bool(target.answering())
                except Exception as exc:  # noqa: BLE001
                    crashes.append(f"answering: {type(exc).__name__}: {exc}")
    finally:
        dt = time.perf_counter() - t0
        target.close()
    return {"path": name, "frames": sent, "seconds": dt, "frames_per_s": sent / dt if dt > 0 else 0.0,
            "crashes": len(crashes), "first_crashes": crashes[:3], "checks": checks, "checks_passed": passed,
            "rss_before_kib": rss0, "rss_warm_kib": rss_warm, "rss_after_kib": F.rss_kib(), "mix": dict(gen.counts),
            "reconnects": getattr(target, "reconnects", None),
            "decoded": getattr(target, "messages", None)}


def main(argv: list[str] | None = None) -> int:
    """Run the campaign; exit 1 if anything crashed or stopped answering."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--path", default="all", choices=["all", *PATHS])
    p.add_argument("--frames", type=int, default=1_000_000, help="frames per path (default 1,000,000)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--batch", type=int, default=200, help="frames per feed/service round")
    p.add_argument("--check-every", type=int, default=100_000, help="frames between still-answering checks")
    a = p.parse_args(argv)
    bad = False
    for name in (PATHS if a.path == "all" else [a.path]):
        r = run_path(name, a.frames, a.seed, a.batch, a.check_every)
        bad |= r["crashes"] > 0 or r["checks_passed"] < r["checks"]
        extra = f", client reconnects {r['reconnects']}" if r["reconnects"] is not None else ""
        if r["decoded"] is not None:
            extra += f", {r['decoded']:,} messages decoded"
        print(f"{name}: {r['frames']:,} frames in {r['seconds']:.1f} s ({r['frames_per_s']:,.0f} frames/s), "
              f"crashes {r['crashes']}, still answering {r['checks_passed']}/{r['checks']}, "
              f"RSS {r['rss_before_kib']:,} KiB at start, {r['rss_warm_kib']:,} after the first check, "
              f"{r['rss_after_kib']:,} at the end{extra}", flush=True)
        if name != "lockstep-port":
            print("  mix: " + ", ".join(f"{k} {v:,}" for k, v in r["mix"].items()), flush=True)
        for c in r["first_crashes"]:
            print("  crash: " + c.replace("\n", "\n    "), flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

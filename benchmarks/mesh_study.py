"""The ground-relay study of docs/RESULTS.md: swarm-ga with no relay, the free relay and the costed
mesh (bridge/models/mesh.py), with the mesh's airtime, which planner_study.py cannot record.

Run (one CSV row per run, appended; rows already present are skipped, so it resumes):

    python benchmarks/mesh_study.py run --out docs/results/mesh_study.csv --seeds 101-106 --steps 4000 \
        --scenarios boids,random_walk --links 30 --variants none,free,wifi,wifi-1M,lora

Report (markdown: per scenario, L and variant, means over the seeds):

    python benchmarks/mesh_study.py report docs/results/mesh_study.csv [more.csv ...]

Each run goes through planner_study.run_one (same scenarios, same statistics). The airtime is read
from the RadioModel the engine built (its ``mesh`` counters): this script wraps RadioModel.__init__
to keep hold of it, instrumentation only, the model is untouched.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import planner_study  # noqa: E402

from bridge.models import radio as radio_module  # noqa: E402

RELAY = {"sitl.radio.ground_relay": True}
# docs/MODEL.md "Ground relay" gives the sources of these numbers
VARIANTS = {
    "none": {},
    "free": {**RELAY, "sitl.radio.ground_mesh.model": "free"},
    "wifi": {**RELAY, "sitl.radio.ground_mesh.model": "flood"},  # the MeshParams defaults: 802.11s class
    # 2.4 GHz meshes often send group-addressed frames at the 1 Mbit/s DSSS basic rate (RFC 9119)
    "wifi-1M": {**RELAY, "sitl.radio.ground_mesh.model": "flood", "sitl.radio.ground_mesh.bandwidth_bytes_s": 62500.0},
    "bw-16k": {**RELAY, "sitl.radio.ground_mesh.model": "flood", "sitl.radio.ground_mesh.bandwidth_bytes_s": 16000.0},
    "bw-4k": {**RELAY, "sitl.radio.ground_mesh.model": "flood", "sitl.radio.ground_mesh.bandwidth_bytes_s": 4000.0},
    "lora": {**RELAY, "sitl.radio.ground_mesh.model": "flood", "sitl.radio.ground_mesh.bandwidth_bytes_s": 1367.0,
             "sitl.radio.ground_mesh.hop_latency_s": 0.5, "sitl.radio.ground_mesh.hop_loss": 0.1,
             "sitl.radio.ground_mesh.max_hops": 3},  # Meshtastic ShortFast class
}
FIELDS = ["scenario", "link_m", "variant", "seed", "steps", "mean_largest", "frac_largest_gt_90",
          "mean_coverage", "mesh_bytes_s", "mesh_forwards_s", "mesh_refused_frac", "mesh_peak_channel_b", "wall_s"]

_MODELS: list = []


def _keep(init):
    def wrapped(self, *a, **k):
        init(self, *a, **k)
        _MODELS.append(self)
    return wrapped


radio_module.RadioModel.__init__ = _keep(radio_module.RadioModel.__init__)


def run_one(scenario: str, link_m: float, variant: str, seed: int, steps: int) -> dict:
    """One run's row: planner_study's statistics plus the mesh's airtime per simulated second."""
    _MODELS.clear()
    row = planner_study.run_one(scenario, link_m, "swarm-ga", seed, steps, dict(VARIANTS[variant]))
    mesh = [m.mesh for m in _MODELS if m.mesh is not None]
    b = sum(m.bytes_on_air for m in mesh)
    f = sum(m.forwards for m in mesh)
    r = sum(m.refused for m in mesh)
    out = {k: row[k] for k in ("mean_largest", "frac_largest_gt_90", "mean_coverage", "wall_s")}
    out.update(scenario=scenario, link_m=link_m, seed=seed, steps=steps, variant=variant)
    out.update(mesh_bytes_s=b / steps if mesh else "", mesh_forwards_s=f / steps if mesh else "",
               mesh_refused_frac=r / max(f + r, 1) if mesh else "",
               mesh_peak_channel_b=max(m.peak_channel_b for m in mesh) if mesh else "")
    return out


def _done(path: Path) -> set:
    if not path.exists():
        return set()
    with path.open() as fh:
        return {(r["scenario"], float(r["link_m"]), r["variant"], int(r["seed"]), int(r["steps"]))
                for r in csv.DictReader(fh)}


def cmd_run(a) -> None:
    out = Path(a.out)
    done = _done(out)
    for scenario in a.scenarios.split(","):
        for link in (float(x) for x in a.links.split(",")):
            for seed in planner_study._seeds(a.seeds):  # noqa: SLF001
                for variant in a.variants.split(","):
                    if (scenario, link, variant, seed, a.steps) in done:
                        continue
                    row = run_one(scenario, link, variant, seed, a.steps)
                    new = not out.exists()
                    with out.open("a", newline="") as fh:
                        w = csv.DictWriter(fh, FIELDS)
                        if new:
                            w.writeheader()
                        w.writerow(row)
                    print(",".join(str(row[k]) for k in FIELDS), flush=True)


def cmd_report(a) -> None:
    rows = []
    for path in a.csv:
        with Path(path).open() as fh:
            rows += list(csv.DictReader(fh))
    cells: dict = {}
    for r in rows:
        cells.setdefault((r["scenario"], float(r["link_m"]), int(r["steps"]), r["variant"]), []).append(r)
    print("| scenario | L (m) | steps | ground relay | seeds | mean largest | P(largest > 90) | "
          "mesh airtime (kB/s, all radios) | forwards/s | forwards refused | busiest channel (kB in a step) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    order = {v: i for i, v in enumerate(VARIANTS)}
    for (sc, link, steps, var), rs in sorted(cells.items(), key=lambda kv: (*kv[0][:3], order.get(kv[0][3], 9))):
        seeds = sorted(int(r["seed"]) for r in rs)
        m = np.mean([float(r["mean_largest"]) for r in rs])
        p = np.mean([float(r["frac_largest_gt_90"]) for r in rs])
        if rs[0]["mesh_bytes_s"]:
            air = np.mean([float(r["mesh_bytes_s"]) for r in rs]) / 1000.0
            fw = np.mean([float(r["mesh_forwards_s"]) for r in rs])
            ref = np.mean([float(r["mesh_refused_frac"]) for r in rs])
            peaks = [float(r["mesh_peak_channel_b"]) for r in rs if r.get("mesh_peak_channel_b")]
            peak = f"{max(peaks) / 1000.0:.1f}" if peaks else "-"
            extra = f"{air:.1f} | {fw:.0f} | {100 * ref:.1f}% | {peak}"
        else:
            extra = "- | - | - | -"
        print(f"| {sc} | {link:g} | {steps} | {var} | {seeds[0]}-{seeds[-1]} ({len(seeds)}) | {m:.1f} | {p:.3f} | {extra} |")


def main() -> None:
    planner_study.run_report_cli(__doc__, cmd_run, cmd_report, {
        "seeds": "101-106", "steps": 4000, "scenarios": "boids,random_walk", "links": "30",
        "variants": ",".join(VARIANTS)})


if __name__ == "__main__":
    main()

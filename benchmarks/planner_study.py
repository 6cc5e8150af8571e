"""The planner study of docs/RESULTS.md: runs cells one at a time (one core) and reports them.

Run (appends one CSV row per run; rows already present are skipped, so it resumes):

    python benchmarks/planner_study.py run --out docs/results/study.csv --seeds 101-103 --steps 22000 \
        --scenarios boids,random_walk --links 30,50,100 --planners static,paper-ga,relay,swarm-ga,oracle

Report (markdown, per cell: mean / median / 95% bootstrap interval over seeds of each run's mean
largest component, mean P(largest > 90), P(1 component), median components, mean coverage, and
swarm-ga's share of the static-to-oracle gap):

    python benchmarks/planner_study.py report docs/results/study.csv

``--set KEY=VALUE`` overrides any scenario key (e.g. ``sitl.radio.budget_bytes_s=250``, or
``engine=sitl`` with ``uav.mobility=multicopter`` and ``sitl.mock_base_port=0`` to fly the bundled
mocks over MAVLink); its text is stored in the row's ``variant`` column. ``planner.swarm.ground_link_range_m`` always follows L.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bridge.config import load_scenario, parse_value  # noqa: E402
from bridge.engines import run_scenario  # noqa: E402

SCENARIOS = {"boids": "scenarios/paper_boids.yaml", "random_walk": "scenarios/paper_random_walk.yaml"}
FIELDS = ["scenario", "link_m", "planner", "seed", "steps", "variant", "mean_largest", "frac_largest_gt_90",
          "frac_one_component", "median_components", "mean_coverage", "wall_s"]


def _seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def run_one(scenario: str, link_m: float, planner: str, seed: int, steps: int, sets: dict,
            series: Path | None = None) -> dict:
    """One run's row (statistics over its steps; largest > 90 means > 0.9 N).

    ``series``: if given, the per-step components and largest component are saved there (.npz).
    """
    over = {"planner.kind": planner, "seed": seed, "steps": steps, "network.ground_link_range_m": link_m,
            "output.plots": False, "output.record_stride": steps}
    over.update(sets)
    sc = load_scenario(ROOT / SCENARIOS[scenario], over)
    t0 = time.perf_counter()
    r = run_scenario(sc)
    if r.partial:
        raise SystemExit(f"planner_study: {scenario} L={link_m:g} {planner} seed {seed}: partial run: {r.extra}")
    n = sc.ground.n_agents
    if series is not None:
        series.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(series, components=r.components.astype(np.int16), largest=r.largest.astype(np.int16))
    return {"mean_largest": float(np.mean(r.largest)), "frac_largest_gt_90": float(np.mean(r.largest > 0.9 * n)),
            "frac_one_component": float(np.mean(r.components == 1)),
            "median_components": float(np.median(r.components)), "mean_coverage": float(np.mean(r.coverage)),
            "wall_s": time.perf_counter() - t0}


@contextmanager
def results_csv(out: Path, fields: list[str], key_of):
    """A results table to extend: the ``key_of(row)`` of the rows ``out`` holds already (to skip
    them), a ``csv.DictWriter`` appending to it (the header written once, when new) and its file."""
    done = set()
    if out.exists():
        with out.open() as f:
            done = {key_of(r) for r in csv.DictReader(f)}
    new = not out.exists() or out.stat().st_size == 0  # a run killed before its first row left it empty
    with out.open("a", newline="") as f:
        w = csv.DictWriter(f, fields)
        if new:
            w.writeheader()
        yield done, w, f


def run_report_cli(doc: str, cmd_run, cmd_report, run_options: dict) -> None:
    """A study script's command line: ``run --out CSV [--option ...]`` (``run_options``: name ->
    default, its type that of the default) and ``report CSV [CSV ...]``; calls the chosen one."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--out", required=True)
    for name, default in run_options.items():
        r.add_argument(f"--{name}", type=type(default), default=default)
    r.set_defaults(fn=cmd_run)
    p = sub.add_parser("report")
    p.add_argument("csv", nargs="+")
    p.set_defaults(fn=cmd_report)
    a = ap.parse_args()
    a.fn(a)


def cmd_run(a) -> None:
    sets = {}
    for kv in a.set or []:
        k, _, v = kv.partition("=")
        sets[k] = parse_value(v)  # as `survnet run --set` reads it
    variant = ";".join(a.set or [])
    key_of = lambda r: (r["scenario"], float(r["link_m"]), r["planner"], int(r["seed"]), int(r["steps"]),  # noqa: E731
                        r["variant"])
    with results_csv(Path(a.out), FIELDS, key_of) as (done, w, f):
        for seed in _seeds(a.seeds):
            for scen in a.scenarios.split(","):
                for link in (float(x) for x in a.links.split(",")):
                    for pl in a.planners.split(","):
                        key = (scen, link, pl, seed, a.steps, variant)
                        if key in done:
                            continue
                        series = None
                        if seed == _seeds(a.seeds)[0]:  # the first seed's time series, for the figure
                            series = _series_path(scen, link, pl, seed, a.steps, variant)
                        row = run_one(scen, link, pl, seed, a.steps, sets, series)
                        w.writerow({"scenario": scen, "link_m": link, "planner": pl, "seed": seed, "steps": a.steps,
                                    "variant": variant, **{k: f"{v:.6g}" for k, v in row.items()}})
                        f.flush()
                        print(scen, link, pl, seed, f"{row['mean_largest']:.2f}", f"{row['wall_s']:.1f}s", flush=True)


def _series_path(scen: str, link: float, planner: str, seed: int, steps: int, variant: str) -> Path:
    """Where a run's time series is kept; a variant (e.g. the sitl engine) gets its own file."""
    tag = "" if not variant else "-" + "".join(c if c.isalnum() or c in "._=" else "_" for c in variant)
    return ROOT / "runs" / "study-series" / f"{scen}-L{link:g}-{planner}-seed{seed}-{steps}{tag}.npz"


def bootstrap_ci(x: np.ndarray, n: int = 10000, seed: int = 0) -> tuple[float, float]:
    """95% percentile bootstrap interval of the mean of ``x`` (resampling seeds)."""
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), (n, len(x)))].mean(axis=1)
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def cmd_report(a) -> None:
    with open(a.csv) as f:
        rows = [r for r in csv.DictReader(f) if r["variant"] == (a.variant or "")]
    if a.seeds:
        keep = set(_seeds(a.seeds))
        rows = [r for r in rows if int(r["seed"]) in keep]
    cells: dict = {}
    for r in rows:
        cells.setdefault((r["scenario"], float(r["link_m"]), r["planner"]), []).append(r)
    order = ["static", "paper-ga", "relay", "swarm-ga", "oracle"]
    print("| scenario | L (m) | planner | seeds | mean largest | median | 95% CI | P(largest > 90) | P(1 comp.) "
          "| median comps | mean coverage | gap share |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for scen, link in sorted({(s, link_m) for s, link_m, _ in cells}):
        ml = {p: np.array([float(r["mean_largest"]) for r in cells[(scen, link, p)]])
              for p in order if (scen, link, p) in cells}
        for p in order:
            rs = cells.get((scen, link, p))
            if not rs:
                continue
            x = ml[p]
            lo, hi = bootstrap_ci(x)
            col = lambda k, rs=rs: np.array([float(r[k]) for r in rs])  # noqa: E731
            share = ""
            if p == "swarm-ga" and "static" in ml and "oracle" in ml:
                share = f"{(x.mean() - ml['static'].mean()) / (ml['oracle'].mean() - ml['static'].mean()):.0%}"
            print(f"| {scen} | {link:g} | {p} | {len(rs)} | {x.mean():.1f} | {np.median(x):.1f} | {lo:.1f}-{hi:.1f} "
                  f"| {col('frac_largest_gt_90').mean():.3f} | {col('frac_one_component').mean():.3f} "
                  f"| {np.median(col('median_components')):.1f} | {col('mean_coverage').mean():.1f} | {share} |")


def cmd_figure(a) -> None:
    """Components over time of each planner in ``--planners`` side by side, one seed (from runs/study-series)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = a.planners.split(",")
    fig, axes = plt.subplots(1, len(names), figsize=(6 * len(names), 3.6), sharey=True)
    for ax, pl in zip(np.atleast_1d(axes), names):
        d = np.load(_series_path(a.scenario, a.link, pl, a.seed, a.steps, ""))
        c = d["components"]
        ax.plot(np.arange(1, len(c) + 1), c, lw=0.4)
        ax.set_title(f"{pl}: {a.scenario}, L = {a.link:g} m, seed {a.seed}\n"
                     f"mean largest {d['largest'].mean():.1f}, P(largest > 90) {np.mean(d['largest'] > 90):.3f}")
        ax.set_xlabel("step")
    np.atleast_1d(axes)[0].set_ylabel("connected components")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--out", required=True)
    r.add_argument("--seeds", default="1-3")
    r.add_argument("--steps", type=int, default=22000)
    r.add_argument("--scenarios", default="boids,random_walk")
    r.add_argument("--links", default="30,50,100")
    r.add_argument("--planners", default="static,paper-ga,relay,swarm-ga,oracle")
    r.add_argument("--set", action="append")
    p = sub.add_parser("report")
    p.add_argument("csv")
    p.add_argument("--variant", default="")
    p.add_argument("--seeds", default="", help="only these seeds, e.g. 101-103")
    g = sub.add_parser("figure")
    g.add_argument("--scenario", default="boids")
    g.add_argument("--link", type=float, default=30.0)
    g.add_argument("--seed", type=int, default=101)
    g.add_argument("--steps", type=int, default=22000)
    g.add_argument("--planners", default="swarm-ga,oracle")
    g.add_argument("--out", default=str(ROOT / "docs" / "results" / "swarm_vs_oracle.png"))
    a = ap.parse_args()
    {"run": cmd_run, "report": cmd_report, "figure": cmd_figure}[a.cmd](a)


if __name__ == "__main__":
    main()

"""Each per-step metric is declared once (bridge/run/metrics.py): recorder, result, csv, summary and
viewer all follow the declaration, so one more metric is one declaration (shown here with the kind
of metric the operations issue adds: UAVs relaying, i.e. on station)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from bridge.config import load_scenario
from bridge.inprocess.engine import run_inprocess
from bridge.run import metrics as declared
from bridge.run.loop import RunHooks
from bridge.run.outputs import write_outputs
from bridge.view.payload import load_run, prepare, to_payload

BOIDS = str(Path(__file__).resolve().parents[2] / "scenarios" / "paper_boids.yaml")

RELAYING = declared.Metric("uavs_relaying", "UAVs", "UAVs that exist and relay this step",
                           lambda s: int(np.count_nonzero(s.relays)),
                           summary=(("mean_uavs_relaying", lambda col: float(np.mean(col))),), view=True)


def _run(tmp_path: Path, steps: int = 12):
    sc = load_scenario(BOIDS, {"steps": steps, "output.plots": False, "seed": 3})
    rows = []
    result = run_inprocess(sc, RunHooks(on_step=lambda t, g, u, row, fleet: rows.append(row)))
    summary = write_outputs(tmp_path, sc, result, steps, result.summary_block)
    return sc, result, summary, rows


def test_one_more_declaration_reaches_the_result_the_csv_the_summary_and_the_viewer(tmp_path, monkeypatch):
    monkeypatch.setattr(declared, "METRICS", declared.METRICS + (RELAYING,))
    sc, result, summary, rows = _run(tmp_path)
    n = sc.uav.n_uavs
    assert result.uavs_relaying.tolist() == [n] * 12  # in process no UAV is lost
    with open(tmp_path / "metrics.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert list(table[0])[:7] == ["step", "components", "largest", "second", "third", "coverage", "uavs_relaying"]
    assert [int(r["uavs_relaying"]) for r in table] == [n] * 12
    assert summary["diagnostics"]["mean_uavs_relaying"] == n
    assert rows[0]["uavs_relaying"] == n  # the live view's row
    traj, cols = load_run(tmp_path)
    page = to_payload(prepare(traj, cols))
    assert page["metrics"]["uavs_relaying"] == [n] * 12


def test_the_declared_metrics_write_the_columns_and_diagnostics_runs_always_had(tmp_path):
    _, result, summary, rows = _run(tmp_path, 8)
    assert declared.names() == ("components", "largest", "second", "third", "coverage")
    assert list(summary["diagnostics"])[0] == "mean_coverage"
    assert summary["diagnostics"]["mean_coverage"] == pytest.approx(float(np.mean(result.coverage)))
    assert list(summary["statistics"]) == ["frac_one_component", "frac_largest_gt_90pct", "frac_all_in_one_component",
                                           "frac_components_lt_20", "frac_largest_gt_70pct", "median_components",
                                           "mean_components", "mean_largest"]
    assert [r["largest"] for r in rows] == result.largest.tolist()
    page = json.loads(json.dumps(to_payload(prepare(*load_run(tmp_path)))))
    assert sorted(k for k in page["metrics"] if k not in ("step", "speed_gene")) == ["components", "coverage", "largest"]


def test_an_unknown_attribute_of_a_result_is_still_an_attribute_error(tmp_path):
    _, result, _, _ = _run(tmp_path, 2)
    with pytest.raises(AttributeError, match="no attribute 'uavs_relaying'"):
        result.uavs_relaying  # noqa: B018 - not declared in this run

"""Mock vs measured ArduCopter 4.7 velocity step responses: figures table and a PNG.

The SITL measurements exist as figures (dead time, t63, t90, zero crossing, overshoot,
timeout curve), so the plot shows the mock's traces with the measured points on them.

    .venv/bin/python benchmarks/mock_step_response.py [--out runs/mock_step_response.png]
"""

from __future__ import annotations

import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from mock_autopilot import dynamics as dyn  # noqa: E402
from mock_autopilot import step_response as sr  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="runs/mock_step_response.png")
    args = ap.parse_args()
    params = dyn.DynamicsParams.from_defaults()
    fig_model = sr.figures(params)
    print(f"{'figure':24s} {'ArduCopter':>10s} {'mock':>8s} {'error':>7s}")
    for key, meas in sr.MEASURED.items():
        model = fig_model[key]
        print(f"{key:24s} {meas:10.3f} {model:8.3f} {100 * (model - meas) / meas:+6.1f}%")
    M = sr.MEASURED
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    cases = [
        ("0 -> 5 m/s", sr.simulate_step(params, 0, 5, 6.0), 5.0,
         [(M["delay_s"], 0.0, "dead time"), (M["t63_5_s"], 0.632 * 5, "t63"),
          (M["t90_5_s"], 0.9 * 5, "t90")]),
        ("0 -> 10 m/s", sr.simulate_step(params, 0, 10, 8.0), 10.0,
         [(M["t63_10_s"], 6.32, "t63")]),
        ("+5 -> -5 m/s", sr.simulate_step(params, 5, -5, 6.0), -5.0,
         [(M["zero_cross_s"], 0.0, "zero crossing")]),
        ("GUID_TIMEOUT 3 s from 5 m/s", sr.simulate_step(params, 5, 5, 8.0, hold_s=3.0), 0.0,
         [(M["timeout_decel_start_s"], 5.0, "decel starts"),
          (M["timeout_below_0p1_s"], 0.1, "< 0.1 m/s")]),
    ]
    for ax, (title, tr, final, points) in zip(axes.flat, cases):
        ax.plot(tr.t_s, tr.v_m_s, label="mock_autopilot")
        ax.axhline(final, color="grey", lw=0.6, ls=":")
        for t, v, name in points:
            ax.plot([t], [v], "o", color="C3")
            ax.annotate(name, (t, v), textcoords="offset points", xytext=(6, -12), fontsize=8)
        ax.plot([], [], "o", color="C3", label="ArduCopter 4.7 SITL (measured)")
        ax.set_title(title)
        ax.set_xlabel("time since setpoint (s)")
        ax.set_ylabel("north velocity (m/s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

"""The ``survnet`` command: ``run``, ``sweep``, ``plan`` and ``mock``. The composition root: wires I/O together.

Exit status: 0 success, 1 a run failed, 2 bad input (nothing written), 130 interrupted (outputs
written and marked partial).
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

import yaml

from bridge.config import ConfigError, Scenario, load_scenario
from bridge.inprocess import run_inprocess

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def _parse_set(items: list[str]) -> dict:
    overrides = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. planner.ga.window_steps=5")
        key, _, raw = item.partition("=")
        try:
            overrides[key.strip()] = yaml.safe_load(raw)
        except yaml.YAMLError:
            overrides[key.strip()] = raw
    return overrides


def _run_overrides(args: argparse.Namespace) -> dict:
    overrides = _parse_set(args.set or [])
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.steps is not None:
        overrides["steps"] = args.steps
    if args.planner is not None:
        overrides["planner.kind"] = args.planner
    if args.engine is not None:
        overrides["engine"] = args.engine
    if getattr(args, "autopilot", None):
        overrides["sitl.autopilots"] = args.autopilot
    if getattr(args, "external_planners", None):
        overrides["sitl.external_planners"] = str(args.external_planners)
    if getattr(args, "external_timeout", None) is not None:
        overrides["sitl.external_timeout_s"] = args.external_timeout
    if args.record_stride is not None:
        overrides["output.record_stride"] = args.record_stride
    if args.no_plots:
        overrides["output.plots"] = False
    return overrides


def default_out_dir(scenario: Scenario) -> Path:
    """``runs/<scenario>-<planner>-<engine>-seed<S>``."""
    return Path("runs") / f"{scenario.name}-{scenario.planner.kind}-{scenario.engine}-seed{scenario.seed}"


class _Progress:
    """tqdm progress bar (steps/s and ETA) on stderr; silent with --quiet."""

    def __init__(self, total: int, quiet: bool, desc: str) -> None:
        self._bar = None
        if not quiet:
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="step", desc=desc, mininterval=0.5, dynamic_ncols=True)

    def __call__(self, n: int) -> None:
        if self._bar is not None:
            self._bar.update(n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _sigterm_as_interrupt(signum, frame):  # noqa: ARG001
    raise KeyboardInterrupt


def cmd_run(args: argparse.Namespace) -> int:
    """``survnet run``: one scenario, one seed, one output folder."""
    try:
        scenario = load_scenario(args.scenario, _run_overrides(args))
    except ConfigError as exc:
        print(f"survnet: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.print_homes:
        from bridge.sitl.direct import autopilot_homes

        for i, home in enumerate(autopilot_homes(scenario)):
            print(f"uav {i}: arducopter -S --model + -I {i} --sysid {i + 1} --home {home}   # tcp:127.0.0.1:{5760 + 10 * i}")
        return EXIT_OK
    out_dir = Path(args.out) if args.out else default_out_dir(scenario)
    previous = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    bar = _Progress(scenario.steps, args.quiet, f"{scenario.name} {scenario.planner.kind}")
    try:
        if scenario.engine == "sitl":
            from bridge.sitl.engine import run_sitl

            from bridge.sitl.external import ExternalPlannerError

            try:
                result = run_sitl(scenario, progress=bar, out_dir=out_dir, announce=_announcer(args, scenario, out_dir))
            except ExternalPlannerError as exc:
                print(f"survnet: error: {exc}", file=sys.stderr)
                return EXIT_FAILED
        else:
            result = run_inprocess(scenario, progress=bar)
    finally:
        bar.close()
        signal.signal(signal.SIGTERM, previous)
    from bridge.outputs import write_outputs

    extra = {"sitl": result.extra} if scenario.engine == "sitl" else None
    summary = write_outputs(out_dir, scenario, result, scenario.steps, extra)
    stats = summary["statistics"]
    state = "PARTIAL (interrupted)" if result.partial else "done"
    print(f"{state}: {result.steps_done} steps in {result.wall_time_s:.1f} s -> {out_dir}")
    if stats:
        print("  " + ", ".join(f"{k}={v:.3f}" for k, v in stats.items()))
    return EXIT_INTERRUPTED if result.partial else EXIT_OK


def _announcer(args: argparse.Namespace, scenario: Scenario, out_dir: Path):
    """Prints, for each UAV planned outside, the ``survnet plan`` command that joins this run."""

    def announce(urls: dict) -> None:
        extra = [f"--seed {scenario.seed}"]
        if args.planner is not None:
            extra.append(f"--set planner.kind={args.planner}")
        extra += [f"--set {item}" for item in (args.set or [])]
        print(f"waiting up to {scenario.sitl.external_timeout_s:g} s for external planners "
              f"(UAVs {','.join(map(str, urls))}); start each with:", flush=True)
        for i, u in urls.items():
            print(f"  survnet plan --uav {i} --autopilot {u['autopilot']} --radio {u['radio']} "
                  f"--ground {u['ground']} {args.scenario} {' '.join(extra)} --tlog {out_dir / 'tlogs' / f'uav{i}.tlog'}",
                  flush=True)

    return announce


def cmd_plan(args: argparse.Namespace) -> int:
    """``survnet plan``: one UAV's planner alone (as on a companion computer), over its three links."""
    from bridge.sitl.external import run_plan

    overrides = _parse_set(args.set or [])
    if args.seed is not None:
        overrides["seed"] = args.seed
    try:
        scenario = load_scenario(args.scenario, overrides)
    except ConfigError as exc:
        print(f"survnet: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    previous = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    try:
        return run_plan(scenario, args.uav, args.autopilot, args.radio, args.ground, tlog_path=args.tlog,
                        connect_timeout_s=args.connect_timeout, log=lambda m: print(m, file=sys.stderr, flush=True))
    except ValueError as exc:
        print(f"survnet: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        signal.signal(signal.SIGTERM, previous)


def cmd_sweep(args: argparse.Namespace) -> int:
    """``survnet sweep``: scenarios x planners x grid values x seeds, in parallel processes."""
    from bridge import sweep

    try:
        seeds = sweep.parse_seeds(args.seeds)
        jobs = sweep.plan_jobs(args.scenarios, args.planners.split(","), sweep.parse_grid(args.grid or []),
                               seeds, args.steps, Path(args.out))
    except (ConfigError, ValueError) as exc:
        print(f"survnet: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    previous = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    try:
        sweep.run_sweep(jobs, Path(args.out), args.jobs or sweep.default_workers(), args.quiet)
    except KeyboardInterrupt:
        print(f"interrupted: finished runs are in {args.out}/sweep.csv", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, previous)
    print((Path(args.out) / "sweep.md").read_text())
    print(f"{len(jobs)} runs -> {args.out} (sweep.csv, sweep.md, one folder per run)")
    return EXIT_OK


def cmd_mock(argv: list[str]) -> int:
    """``survnet mock ...``: the bundled MAVLink autopilot (same flags as ``python -m mock_autopilot``)."""
    from mock_autopilot.__main__ import main as mock_main

    return int(mock_main(argv) or 0)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``survnet`` command."""
    parser = argparse.ArgumentParser(prog="survnet", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run one scenario and write its output folder")
    run.add_argument("scenario", help="scenario YAML file, e.g. scenarios/paper_boids.yaml")
    run.add_argument("--steps", type=int, help="number of steps (default: the scenario's)")
    run.add_argument("--seed", type=int, help="the run's single seed (default: the scenario's)")
    run.add_argument("--out", help="output folder (default: runs/<scenario>-<planner>-<engine>-seed<S>)")
    run.add_argument("--engine", help="inprocess (default) or sitl (MAVLink, bundled mocks or --autopilot)")
    run.add_argument("--autopilot", metavar="URL[,URL...]",
                     help="sitl: external autopilots, one tcp:HOST:PORT per UAV (default: start the bundled mocks)")
    run.add_argument("--external-planners", metavar="I[,I...]",
                     help="sitl: UAVs whose planner runs elsewhere (`survnet plan`); prints their URLs and waits")
    run.add_argument("--external-timeout", type=float, metavar="S",
                     help="seconds to wait for the external planners to connect (default 120)")
    run.add_argument("--planner", help="paper-ga, static, relay, swarm-ga, oracle (in-process only: the centralized ceiling), or your own package.module:ClassName (overrides planner.kind)")
    run.add_argument("--record-stride", type=int, help="record trajectories every N steps (default 1)")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override any scenario key, e.g. --set ground.neighbourhood=global (repeatable)")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    run.add_argument("--print-homes", action="store_true",
                     help="print each UAV's start corner as an ArduPilot SITL --home, then exit (nothing run)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=cmd_run)

    sw = sub.add_parser("sweep", help="run a grid of scenarios, planners, config values and seeds")
    sw.add_argument("scenarios", nargs="+", help="scenario YAML files")
    sw.add_argument("--planners", default="paper-ga,static", help="comma-separated planner kinds")
    sw.add_argument("--seeds", default="1-5", help="e.g. 1-5 or 1,3,7")
    sw.add_argument("--grid", action="append", metavar="KEY=V1,V2",
                    help="a config key and the values to sweep, e.g. ground.neighbourhood=vision,global")
    sw.add_argument("--steps", type=int, help="steps per run (default: each scenario's)")
    sw.add_argument("--out", default="runs/sweep", help="output folder")
    sw.add_argument("--jobs", type=int, help="parallel processes (default: one per core)")
    sw.add_argument("--quiet", action="store_true")
    sw.set_defaults(func=cmd_sweep)

    pl = sub.add_parser("plan", help="one UAV's planner alone, joining a `survnet run --external-planners` world")
    pl.add_argument("scenario", help="the scenario YAML the world runs (same file, seed and --set overrides)")
    pl.add_argument("--uav", type=int, required=True, help="this planner's UAV id (0-based)")
    pl.add_argument("--autopilot", required=True, metavar="URL", help="its autopilot, tcp:HOST:PORT")
    pl.add_argument("--radio", required=True, metavar="URL", help="the radio hub, tcp:HOST:PORT")
    pl.add_argument("--ground", required=True, metavar="URL", help="the ground-telemetry source, tcp:HOST:PORT")
    pl.add_argument("--seed", type=int, help="the run's seed (default: the scenario's)")
    pl.add_argument("--set", action="append", metavar="KEY=VALUE", help="scenario overrides, as given to the world")
    pl.add_argument("--tlog", help="write the autopilot link's tlog here (e.g. RUN/tlogs/uav<I>.tlog)")
    pl.add_argument("--connect-timeout", type=float, default=30.0, help="seconds to retry connecting (default 30)")
    pl.set_defaults(func=cmd_plan)

    sub.add_parser("mock", help="start bundled mock autopilot instances (see `survnet mock --help`)", add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``survnet`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "mock":
        return cmd_mock(argv[1:])
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())

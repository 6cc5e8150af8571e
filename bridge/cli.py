"""The ``survnet`` command: ``run``, ``sweep``, ``plan`` and ``mock``. The composition root: wires I/O together.

Exit status: 0 success, 1 a run failed, 2 bad input (nothing written), 130 interrupted (outputs
written and marked partial).
"""

from __future__ import annotations

import argparse
import signal
import sys
from dataclasses import replace
from pathlib import Path

import yaml

from bridge.config import ConfigError, Scenario, load_scenario, parse_value, scenario_to_dict
from bridge.engines import make_engine
from bridge.forms.key_file import new_key_file
from bridge.forms.urls import parse_url
from bridge.run import folder as outdir
from bridge.run import owned_files as runfolder
from bridge.run.atomic import remove_temporaries
from bridge.run.checkpoint import CHECKPOINT_NAME, FRAMES_NAME, Checkpointer
from bridge.run.interrupts import sigterm_as_interrupt
from bridge.run.loop import RunHooks, RunRefused, run_loop
from bridge.run.outputs import package_version, write_outputs
from bridge.sweep.cli import add_arguments as add_sweep_arguments
from bridge.sweep.cli import cmd_sweep as sweep_main
from bridge.view.cli import add_live_args, add_view_parser, start_live, view_main
from planner import import_problem

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def _parse_set(items: list[str]) -> dict:
    overrides = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. planner.ga.window_steps=5")
        key, _, raw = item.partition("=")
        overrides[key.strip()] = parse_value(raw)
    return overrides


#: command-line flags that set a scenario key: (attribute, key)
_FLAG_KEYS = (("seed", "seed"), ("steps", "steps"), ("planner", "planner.kind"), ("engine", "engine"),
              ("autopilot", "sitl.autopilots"), ("ardupilot", "sitl.ardupilot.binary"), ("px4", "sitl.px4.binary"),
              ("external_planners", "sitl.external_planners"), ("external_timeout", "sitl.external_timeout_s"),
              ("record_stride", "output.record_stride"))


def _run_overrides(args: argparse.Namespace) -> tuple[dict, dict]:
    """(overrides, flags): the scenario keys the command line sets, and how each was given."""
    overrides = _parse_set(getattr(args, "set", None) or [])
    flags = {}
    for attr, key in _FLAG_KEYS:
        value = getattr(args, attr, None)
        if value is not None:
            overrides[key] = value
            flags[key] = f"--{attr.replace('_', '-')} {value}"
    if getattr(args, "ardupilot", None) or getattr(args, "px4", None):
        overrides.setdefault("engine", "sitl")
    if getattr(args, "px4", None) and not getattr(args, "ardupilot", None):
        overrides.setdefault("sitl.firmware", "px4")  # --px4 alone: every UAV is a PX4
    if getattr(args, "no_plots", False):
        overrides["output.plots"] = False
    return overrides, flags


def default_out_dir(scenario: Scenario) -> Path:
    """``runs/<scenario>-<planner>-<engine>-seed<S>``."""
    return Path("runs") / f"{scenario.name}-{scenario.planner.kind}-{scenario.engine}-seed{scenario.seed}"


class _Progress:
    """tqdm progress bar (steps/s and ETA) on stderr; silent with --quiet."""

    def __init__(self, total: int, quiet: bool, desc: str) -> None:
        self._bar = None
        if not quiet:
            from tqdm import tqdm  # noqa: PLC0415 - 75 ms, only with a progress bar

            self._bar = tqdm(total=total, unit="step", desc=desc, mininterval=0.5, dynamic_ncols=True)

    def __call__(self, n: int) -> None:
        if self._bar is not None:
            self._bar.update(n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _origin(args: argparse.Namespace, key: str) -> str:
    """Where the command line's scenario ``key`` came from, for an error: its flag (``--planner X``,
    ``--set KEY=VALUE``), else the scenario file."""
    overrides, flags = _run_overrides(args)
    if key not in overrides:
        return str(args.scenario)
    return flags.get(key) or f"--set {key}={overrides[key]}"


def _load(args: argparse.Namespace) -> Scenario | None:
    """The scenario the command line names, or None after printing ``survnet: error: ...``."""
    try:
        return load_scenario(args.scenario, *_run_overrides(args))
    except ConfigError as exc:
        print(f"survnet: error: {exc}", file=sys.stderr)
        return None


def cmd_run(args: argparse.Namespace) -> int:
    """``survnet run``: one scenario, one seed, one output folder."""
    scenario = _load(args)
    if scenario is None:
        return EXIT_USAGE
    if args.print_homes:
        _print_homes(scenario)
        return EXIT_OK
    problem = import_problem(scenario.planner.kind)  # the scenario names code: import it only now
    if problem:
        print(f"survnet: error: {_origin(args, 'planner.kind')}: planner.kind: {problem}", file=sys.stderr)
        return EXIT_USAGE
    out_dir = Path(args.out) if args.out else default_out_dir(scenario)

    try:
        prepared = outdir.prepare(out_dir, scenario, force=args.force, resume=args.resume, protect=(Path(args.scenario),))
    except outdir.OutDirError as exc:
        print(f"survnet: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if prepared.complete:
        print(f"nothing to do: {out_dir} holds this run, complete (summary.json)")
        return EXIT_OK

    try:
        live = start_live(args, scenario)  # None without --live
    except (OSError, OverflowError) as exc:
        print(f"survnet: error: --live-port {args.live_port}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    try:
        checkpoint = _start_folder(out_dir, scenario, prepared)
    except OSError as exc:  # a file --force was to delete, or the marker, cannot be
        if live is not None:
            live.close()
        print(f"survnet: error: --out {out_dir}: {exc.strerror or exc}: {exc.filename or ''}", file=sys.stderr)
        return EXIT_USAGE
    hooks = RunHooks(on_step=live.publish if live is not None else None, announce=_announcer(args, scenario, out_dir),
                     checkpoint=checkpoint, resume=prepared.resume, out_dir=out_dir)
    bar = refused = None
    try:
        with sigterm_as_interrupt():
            engine, streams = make_engine(scenario, hooks)
            if prepared.resume is not None:
                print(f"resuming {out_dir} from step {prepared.resume.step} {engine.resume_how()}", flush=True)
            bar = _Progress(scenario.steps, args.quiet, f"{scenario.name} {scenario.planner.kind}")
            result = run_loop(scenario, engine, streams, hooks=replace(hooks, progress=bar))
    except RunRefused as exc:
        refused = exc
    finally:
        if bar is not None:
            bar.close()
        if live is not None:
            live.close()
    if refused is not None:  # after the bar is closed: on its line, its redraw would hide the message
        print(f"survnet: error: {refused}", file=sys.stderr)
        return EXIT_FAILED
    try:
        summary = _write_uninterrupted(out_dir, scenario, result, result.summary_block)
    except OSError as exc:
        print(f"survnet: error: writing the outputs to {out_dir}: {exc}; no summary.json was written "
              f"(the folder is incomplete){'; --resume writes them again' if checkpoint else ''}", file=sys.stderr)
        return EXIT_FAILED
    if not result.partial:  # complete: summary.json is the marker now, the checkpoint is not needed
        for name in (CHECKPOINT_NAME, FRAMES_NAME):
            (out_dir / name).unlink(missing_ok=True)
    stats = summary["statistics"]
    failure = (result.extra or {}).get("failure")
    state = "PARTIAL (failed)" if failure else "PARTIAL (interrupted)" if result.partial else "done"
    print(f"{state}: {result.steps_done} steps in {result.wall_time_s:.1f} s -> {out_dir}")
    if stats:
        print("  " + ", ".join(f"{k}={v:.3f}" if v is not None else f"{k}=null" for k, v in stats.items()))
    for line in engine.console_lines(result.extra or {}):
        print(line)
    for event in result.checkpoint.get("events", []):
        print(f"  checkpoint: {event}")
    if failure:
        print(f"survnet: error: run failed {failure}; what was computed is in {out_dir} (partial)", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_INTERRUPTED if result.partial else EXIT_OK


def _start_folder(out_dir: Path, scenario: Scenario, prepared):
    """Make the run's folder (marked as one; survnet's own files removed with --force, temporaries
    of a killed process removed) and its checkpointer (None with ``output.checkpoint_steps: 0``).
    The last step before the run."""

    out_dir.mkdir(parents=True, exist_ok=True)
    if prepared.remove is not None:
        runfolder.remove_ours(prepared.remove)
    runfolder.mark(out_dir)
    remove_temporaries(out_dir)
    every = scenario.output.checkpoint_steps
    return Checkpointer(out_dir / CHECKPOINT_NAME, every, outdir.identity_of(scenario)) if every else None


def _write_uninterrupted(out_dir: Path, scenario: Scenario, result, extra) -> dict:
    """write_outputs with Ctrl-C and SIGTERM held until it is done: a second interrupt while
    writing must not leave one run's summary.json beside another's files (or half of either)."""

    held: list[int] = []

    def hold(signum, frame):  # noqa: ARG001
        if not held:
            print("survnet: still writing the outputs; stopping when they are complete", file=sys.stderr, flush=True)
        held.append(signum)

    previous = {sig: signal.signal(sig, hold) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return write_outputs(out_dir, scenario, result, scenario.steps, extra)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _print_homes(scenario: Scenario) -> None:
    """Runnable SITL command lines, one per UAV by its firmware, for users who start them themselves."""

    from bridge.sitl.autopilots import by_hand  # noqa: PLC0415 - pymavlink, 70 ms

    print("\n".join(by_hand(scenario)))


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


def cmd_config(args: argparse.Namespace) -> int:
    """``survnet config``: the resolved scenario (file, then overrides, then defaults) as YAML."""
    scenario = _load(args)
    if scenario is None:
        return EXIT_USAGE
    print(yaml.safe_dump(scenario_to_dict(scenario, loadable=True), sort_keys=False), end="")
    return EXIT_OK


def _tlog_refusal(path: str) -> str | None:
    """Why ``survnet plan --tlog PATH`` may not write there, or None. survnet never deletes a file it
    did not write, and cannot tell its own tlog from another tool's: it writes a new file (or over an
    empty one), never over one that holds anything."""
    p = Path(path)
    if p.is_symlink() or (p.exists() and not p.is_file()):
        return "is a folder" if p.is_dir() else "is not a regular file"
    if p.exists() and p.stat().st_size > 0:
        return "exists; survnet writes a new tlog and never over a file: give another name (nothing was written)"
    return None


def cmd_plan(args: argparse.Namespace) -> int:
    """``survnet plan``: one UAV's planner alone (as on a companion computer), over its three links."""
    from bridge.sitl.external import run_plan  # noqa: PLC0415 - the sitl stack, 150 ms

    overrides = _parse_set(args.set or [])
    if args.seed is not None:
        overrides["seed"] = args.seed
    try:
        scenario = load_scenario(args.scenario, overrides, {"seed": f"--seed {args.seed}"})
    except ConfigError as exc:
        print(f"survnet: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    try:  # refuse a bad link URL before anything (tlog, planner) is made
        for flag in ("autopilot", "radio", "ground"):
            parse_url(getattr(args, flag))
    except ValueError as exc:
        print(f"survnet: error: --{flag}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    why = _tlog_refusal(args.tlog) if args.tlog else None
    if why:
        print(f"survnet: error: --tlog {args.tlog}: {why}", file=sys.stderr)
        return EXIT_USAGE
    try:
        with sigterm_as_interrupt():
            return run_plan(scenario, args.uav, args.autopilot, args.radio, args.ground, tlog_path=args.tlog,
                            connect_timeout_s=args.connect_timeout, log=lambda m: print(m, file=sys.stderr, flush=True))
    except ValueError as exc:
        print(f"survnet: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


def cmd_sweep(args: argparse.Namespace) -> int:
    """``survnet sweep``: see bridge/sweep/cli.py."""

    return sweep_main(args)


def cmd_view(args: argparse.Namespace) -> int:
    """``survnet view``: write RUN_DIR/view.html (self-contained) and open it, or export a video."""

    return view_main(args)


def cmd_mock(argv: list[str]) -> int:
    """``survnet mock ...``: the bundled MAVLink autopilot (same flags as ``python -m mock_autopilot``)."""
    from mock_autopilot.__main__ import main as mock_main  # noqa: PLC0415 - the whole mock, only for `survnet mock`

    return int(mock_main(argv, prog="survnet") or 0)


def cmd_keys(args: argparse.Namespace) -> int:
    """``survnet keys new FILE``: a new MAVLink 2 signing key file (mode 0600, never overwritten)."""

    try:
        new_key_file(args.file)
    except FileExistsError:
        print(f"survnet: error: {args.file}: exists; refusing to overwrite a key file", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"survnet: error: {args.file}: {exc.strerror}", file=sys.stderr)
        return 2
    print(f"wrote {args.file}; set sitl.signing.key_file to it (MAVProxy: signing key $(cat {args.file}))")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``survnet`` command."""
    parser = argparse.ArgumentParser(prog="survnet", description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("--version", action="version", version=f"survnet {package_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    cf = sub.add_parser("config", help="print the resolved scenario as YAML (nothing run)")
    cf.add_argument("scenario", help="scenario YAML file")
    cf.add_argument("--seed", type=int)
    cf.add_argument("--steps", type=int)
    cf.add_argument("--planner")
    cf.add_argument("--engine")
    cf.add_argument("--set", action="append", metavar="KEY=VALUE", help="override any scenario key (repeatable)")
    cf.set_defaults(func=cmd_config)

    run = sub.add_parser("run", help="run one scenario and write its output folder")
    run.add_argument("scenario", help="scenario YAML file, e.g. scenarios/paper_boids.yaml")
    run.add_argument("--steps", type=int, help="number of steps (default: the scenario's)")
    run.add_argument("--seed", type=int, help="the run's single seed (default: the scenario's)")
    run.add_argument("--out", help="output folder (default: runs/<scenario>-<planner>-<engine>-seed<S>); "
                                   "must be missing or empty unless --force or --resume")
    again = run.add_mutually_exclusive_group()
    again.add_argument("--force", action="store_true", help="delete survnet's own files in --out first (only in a run folder: "
                                                       "see README), then run")
    again.add_argument("--resume", action="store_true",
                       help="continue the run in --out from its last checkpoint (output.checkpoint_steps); "
                            "nothing to do if it is complete")
    run.add_argument("--engine", help="inprocess (default) or sitl (MAVLink, bundled mocks or --autopilot)")
    run.add_argument("--autopilot", metavar="URL[,URL...]",
                     help="sitl: external autopilots, one link URL per UAV: tcp:HOST:PORT, udpin:HOST:PORT, "
                          "udpout:HOST:PORT, tcpin:HOST:PORT or DEVICE:BAUD (default: start the bundled mocks)")
    run.add_argument("--ardupilot", metavar="PATH",
                     help="sitl: start one ArduCopter SITL (this arducopter binary) per UAV, fly them, stop them")
    run.add_argument("--px4", metavar="PATH",
                     help="sitl: start one PX4 SITL (SIH quad, this px4 binary) per UAV; with --ardupilot too, "
                          "each UAV by sitl.firmware (e.g. --set sitl.firmware=ardupilot,ardupilot,px4,px4)")
    run.add_argument("--external-planners", metavar="I[,I...]",
                     help="sitl: UAVs whose planner runs elsewhere (`survnet plan`); prints their URLs and waits")
    run.add_argument("--external-timeout", type=float, metavar="S",
                     help="seconds to wait for the external planners to connect (default 120)")
    run.add_argument("--planner", help="paper-ga, static, relay, swarm-ga, oracle (in-process only: the centralized "
                                       "ceiling), or your own package.module:ClassName (overrides planner.kind)")
    run.add_argument("--record-stride", type=int, help="record trajectories every N steps (default 1)")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override any scenario key, e.g. --set ground.neighbourhood=global (repeatable)")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    run.add_argument("--print-homes", action="store_true",
                     help="print runnable ArduPilot / PX4 SITL command lines at the UAVs' start corners "
                          "(by sitl.firmware), then exit (nothing run)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")

    add_live_args(run)
    run.set_defaults(func=cmd_run)

    sw = sub.add_parser("sweep", help="run a grid of scenarios, planners, config values and seeds")

    add_sweep_arguments(sw)
    sw.set_defaults(func=cmd_sweep)

    pl = sub.add_parser("plan", help="one UAV's planner alone, joining a `survnet run --external-planners` world")
    pl.add_argument("scenario", help="the scenario YAML the world runs (same file, seed and --set overrides)")
    pl.add_argument("--uav", type=int, required=True, help="this planner's UAV id (0-based)")
    pl.add_argument("--autopilot", required=True, metavar="URL",
                    help="its autopilot: tcp:, tcpin:, udpin:, udpout:HOST:PORT or DEVICE:BAUD")
    pl.add_argument("--radio", required=True, metavar="URL", help="the radio hub, tcp:HOST:PORT")
    pl.add_argument("--ground", required=True, metavar="URL", help="the ground-telemetry source, tcp:HOST:PORT")
    pl.add_argument("--seed", type=int, help="the run's seed (default: the scenario's)")
    pl.add_argument("--set", action="append", metavar="KEY=VALUE", help="scenario overrides, as given to the world")
    pl.add_argument("--tlog", help="write the autopilot link's tlog here (e.g. RUN/tlogs/uav<I>.tlog)")
    pl.add_argument("--connect-timeout", type=float, default=30.0, help="seconds to retry connecting (default 30)")
    pl.set_defaults(func=cmd_plan)

    ks = sub.add_parser("keys", help="MAVLink 2 signing keys (sitl.signing.key_file)")
    ks_sub = ks.add_subparsers(dest="keys_command", required=True)
    kn = ks_sub.add_parser("new", help="write a new random key file (mode 0600; refuses to overwrite)")
    kn.add_argument("file", help="where to write it")
    kn.set_defaults(func=cmd_keys)


    add_view_parser(sub, cmd_view)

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

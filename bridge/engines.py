"""The one place an engine is chosen: ``scenario.engine`` -> a composition run by the one step loop.

``inprocess`` composes a vehicle model and an observation model (:mod:`bridge.inprocess.engine`);
``sitl`` flies autopilots over MAVLink (:mod:`bridge.sitl.engine`). Both run through
:func:`bridge.run.loop.run_loop` and return the same :class:`~bridge.run.result.RunResult`. This
module sits above both engines and the run layer: nothing below imports it.
"""

from __future__ import annotations

from bridge.models.operations import fleet_size, flies_operation, has_wind
from bridge.run.loop import NO_HOOKS, Engine, RunHooks, run_loop
from bridge.run.result import RunResult
from bridge.run.streams import RunStreams, spawn_streams


def make_engine(scenario, hooks: RunHooks = NO_HOOKS) -> tuple[Engine, RunStreams]:
    """The engine ``scenario.engine`` names, built from the run's streams (returned with it).

    ``hooks.out_dir`` and ``hooks.announce`` are the engine's (sitl: tlogs, external planners' URLs).
    """
    streams = spawn_streams(scenario.seed, fleet_size(scenario))
    if scenario.engine == "sitl":
        # imported here: the sitl stack (pymavlink, the mock) takes about 0.15 s to import, which an
        # in-process sweep worker never needs
        from bridge.sitl.engine import SitlEngine  # noqa: PLC0415 - see above
        from bridge.sitl.operations import OperationEngine  # noqa: PLC0415 - as above

        flies = flies_operation(scenario) or has_wind(scenario)  # batteries, relief, losses, wind (issue 22)
        return (OperationEngine if flies else SitlEngine)(scenario, streams, hooks), streams
    from bridge.inprocess.engine import InProcessEngine  # noqa: PLC0415 - 60 ms (the wire models): only when a run runs

    return InProcessEngine(scenario, streams), streams


def run_scenario(scenario, hooks: RunHooks = NO_HOOKS) -> RunResult:
    """Run ``scenario`` (all its steps) with the engine it names (:class:`RunHooks`: all optional).

    Raises:
        bridge.run.loop.RunRefused: the run could not start as asked (nothing to keep).
    """
    engine, streams = make_engine(scenario, hooks)
    return run_loop(scenario, engine, streams, hooks=hooks)

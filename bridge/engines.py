"""The one place an engine is chosen: ``scenario.engine`` -> a composition run by the one step loop.

``inprocess`` composes a vehicle model and an observation model (:mod:`bridge.inprocess.engine`);
``sitl`` flies autopilots over MAVLink (:mod:`bridge.sitl.engine`). Both run through
:func:`bridge.run.loop.run_loop` and return the same :class:`~bridge.run.result.RunResult`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from bridge.run.result import RunResult


def run_scenario(scenario, out_dir: Path | None = None, progress: Callable[[int], None] | None = None,
                 on_step=None, announce: Callable[[dict], None] | None = None, checkpoint=None,
                 resume=None) -> RunResult:
    """Run ``scenario`` (all its steps) with the engine it names.

    Args:
        out_dir: the run folder (sitl: tlogs, launched SITLs' folders).
        progress: called with the number of steps just completed.
        on_step: ``(t, ground_xy, uav_xy, metrics)`` after each step (must not block).
        announce: sitl with external planners: gets the URLs each must be given.
        checkpoint, resume: a :class:`~bridge.run.checkpoint.Checkpointer` and a loaded
            :class:`~bridge.run.checkpoint.Checkpoint` (``survnet run --resume``), or None.

    Raises:
        bridge.run.loop.RunRefused: the run could not start as asked (nothing to keep).
    """
    if scenario.engine == "sitl":
        # imported here: the sitl stack (pymavlink, the mock) takes about 0.15 s to import, which an
        # in-process sweep worker never needs
        from bridge.sitl.engine import run_sitl  # noqa: PLC0415 - see above

        return run_sitl(scenario, progress=progress, out_dir=out_dir, announce=announce, on_step=on_step,
                        checkpoint=checkpoint, resume=resume)
    from bridge.inprocess.engine import run_inprocess  # noqa: PLC0415 - 60 ms (pymavlink for the wire models): only when a run runs

    return run_inprocess(scenario, progress=progress, on_step=on_step, checkpoint=checkpoint, resume=resume)

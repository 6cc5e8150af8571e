"""The parts of the :class:`bridge.run.loop.Engine` contract the sitl engine answers the same way
whatever flies: how it resumes, what goes into ``summary.json`` (its ``sitl`` block, from the
engine's ``run``, ``_alive`` and ``_codec_s``) and onto the console.

Apart from :mod:`bridge.sitl.engine` (its composition) so each reads in one sitting.
"""

from __future__ import annotations

import numpy as np


class SitlContract:
    """Mixed into :class:`bridge.sitl.engine.SitlEngine` (``resume_mode`` is set per run there)."""

    def snapshot(self) -> object:
        """Not an engine that snapshots: sockets and autopilots are not state to pickle (replay)."""
        raise TypeError("the sitl engine resumes by replay, not by snapshot")

    def restore(self, state: object) -> None:
        """Not an engine that snapshots (see :meth:`snapshot`)."""
        raise TypeError("the sitl engine resumes by replay, not by snapshot")

    def planners(self) -> list:
        """None pickled: a replay builds its planners again."""
        return []

    def fleet_phases(self) -> None:
        """No operation in a plain sitl run (an operation's engine: bridge/sitl/operations.py): no fleet phases."""
        return None

    def fleet_battery_pct(self) -> None:
        """No operation in a plain sitl run: no fleet batteries."""
        return None

    def extra(self, steps_done: int) -> dict:
        """``summary.json``'s ``sitl`` block: events, autopilots, alive counts, codec time."""
        run = self.run
        alive = np.array(self._alive[:steps_done]).reshape(-1, run.n)
        steps_alive = alive.sum(axis=0)
        return {"events": run.events, "autopilots": run.autopilot_urls, "external_planners": run.external_ids,
                "uavs_alive_at_end": int(run.alive.sum()), "codec_s": round(self._codec_s, 3),
                "uav_steps_alive": [int(x) for x in steps_alive],
                # UAV-steps flown without the relays of lost UAVs (steps done x UAVs - steps alive)
                "uav_steps_lost": int(alive.shape[0] * run.n - steps_alive.sum()),
                "lost_uavs": run.lost.outcomes(),
                "uavs_released": [int(i) for i in np.flatnonzero(run.released)],
                # external autopilots: each one's speed-up as measured at start-up (None: not measured)
                **({"autopilot_speedups": [round(run.clock_rates[i] * self.sc.sitl.speedup, 2)
                                           if i in run.clock_rates else None for i in range(run.n)]}
                   if not run.lockstep else {}),
                "external_planners_dead": sorted(run.remote.dead) if run.remote is not None else [],
                **({"gcs_out": run.gcs.stats()} if run.gcs is not None else {}),
                **({"ground_mesh": run.radio.model.mesh.summary(steps_done * self.sc.dt_s)}
                   if run.radio is not None and run.radio.model.mesh is not None else {})}

    def resume_how(self) -> str:
        """``--resume`` re-flies the mission from step 0 in lockstep and checks the replayed rows."""
        return "by replay from step 0 (lockstep)"

    def summary_block(self, extra: dict) -> dict:
        """``summary.json``'s ``sitl`` block: all of ``extra``."""
        return {"sitl": extra}

    @staticmethod
    def console_lines(extra: dict) -> list[str]:
        """What went wrong without stopping the run (lost or released UAVs, dead planners, landing trouble)
        and what start-up noted of the vehicles (a home far from its corner, a slow clock)."""
        events = [e for e in extra.get("events", []) if "connected again" not in e]
        dead = extra.get("external_planners_dead") or []
        lost_steps = extra.get("uav_steps_lost") or 0
        lines = []
        if lost_steps:
            n = len(extra.get("uav_steps_alive", []))
            lines.append(f"  {lost_steps} UAV-step(s) flown without relays (lost UAVs); {extra.get('uavs_alive_at_end', 0)} "
                         f"of {n} UAVs alive at the end (summary.json sitl.uav_steps_lost)")
        if dead:
            lines.append(f"  external planner(s) of UAV {', '.join(map(str, dead))} died during the run")
        if events:
            lines.append(f"  {len(events)} event(s), notes and faults (summary.json sitl.events):")
            lines += [f"    {e}" for e in events[:8]]
            if len(events) > 8:
                lines.append(f"    ... and {len(events) - 8} more")
        return lines

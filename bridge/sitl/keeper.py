"""The setpoint keeper: in real time, a thread that re-sends a vehicle's setpoint when the step loop is late.

The step loop re-sends every streamed setpoint on time between its own pieces of work
(SitlRun._resend_due), but a piece that takes long holds them all back: on real PX4 SIH at
speed factor 2 on a loaded machine, the mission's first step loaded its kernels for 2.7 wall s
without a setpoint, and PX4 left OFFBOARD on all four UAVs (its offboard loss is 1 s of its clock,
0.5 wall s at factor 2). MAVSDK's Offboard plugin re-sends from a thread of its own for the same
reason; this does so only for a setpoint overdue by :data:`LATE_PERIODS` periods, so on time
the loop alone sends, as before. Never in lockstep: there no time passes while the loop works.
"""

from __future__ import annotations

import threading
from typing import Callable

from bridge.sitl.mavlink.link import LinkError

#: a setpoint this many periods old is re-sent by the keeper (the loop's own re-send comes at 1)
LATE_PERIODS = 2.0
#: how often the keeper looks (wall s)
LOOK_S = 0.02


class SetpointKeeper:
    """Re-sends overdue setpoints of ``clients()`` (the live vehicle clients) from its own thread.

    Link I/O is serialized across threads in bridge/sitl/mavlink/link.py; a link that fails here is
    left to the step loop, which finds it and loses that UAV as it would without the keeper.
    """

    def __init__(self, clients: Callable[[], list]) -> None:
        self._clients = clients
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="survnet-setpoint-keeper", daemon=True)
        self.resent = 0  # setpoints the keeper sent (the loop was late)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Stop and join the thread (idempotent)."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.wait(LOOK_S):
            try:
                clients = self._clients()
            except (IndexError, AttributeError, TypeError):  # the run is being torn down
                continue
            for client in clients:
                try:
                    before = client.setpoints_sent
                    client.keep_alive(LATE_PERIODS)
                    self.resent += client.setpoints_sent - before
                except (LinkError, OSError):
                    continue

"""Failsafes: GCS heartbeat loss (FS_GCS_*) and the cylinder fence (AC_Fence).

Mixed into :class:`mock_autopilot.vehicle.Vehicle`.
"""

from __future__ import annotations

import math

from mock_autopilot.modes import CopterMode, Severity

#: AC_Fence keeps a backup fence 20 m beyond a breached one (AC_FENCE_*_BACKUP_DISTANCE).
FENCE_BACKUP_M = 20.0


class Failsafes:
    """Periodic failsafe checks and their actions."""

    def _failsafe_gcs(self) -> None:
        action = int(self.params["FS_GCS_ENABLE"])
        if action == 0 or self.gcs_last_seen_us is None:
            return
        lost = self.now_us - self.gcs_last_seen_us > self.params["FS_GCS_TIMEOUT"] * 1e6
        if lost and not self.failsafe_gcs:
            self.failsafe_gcs = True
            if not self.armed:
                self.text(Severity.WARNING, "GCS Failsafe")
            elif self.land_complete:
                self.disarm(force=True)
                self.text(Severity.WARNING, "GCS Failsafe - Disarming")
            else:
                self.text(Severity.WARNING, "GCS Failsafe")
                self._failsafe_action({1: "RTL", 2: "RTL", 3: "SMARTRTL", 4: "SMARTRTL_LAND",
                                       5: "LAND", 6: "RTL", 7: "BRAKE_LAND"}.get(action, "RTL"))
        elif not lost and self.failsafe_gcs:
            self.failsafe_gcs = False
            self.text(Severity.WARNING, "GCS Failsafe Cleared")

    def _failsafe_action(self, action: str) -> bool:
        """Enter the failsafe's mode; False if the mode change was refused."""
        if action == "LAND":
            return self.set_mode(CopterMode.LAND)
        if action in ("RTL", "SMARTRTL"):
            return self.set_mode(CopterMode.RTL if action == "RTL" else CopterMode.SMART_RTL)
        if action == "SMARTRTL_LAND":
            return self.set_mode(CopterMode.SMART_RTL)
        if action == "BRAKE_LAND":
            return self.set_mode(CopterMode.BRAKE)
        return False

    def _fence(self) -> None:
        if not int(self.params["FENCE_ENABLE"]) or not self.home_set:
            if self.fence_breaches:
                self.fence_breaches = 0
            return
        ftype = int(self.params["FENCE_TYPE"])
        rel = self._pos() - self.home_ned_m
        checks = []
        if ftype & 1:
            checks.append((1, -float(rel[2]), self.params["FENCE_ALT_MAX"]))
        if ftype & 2:
            checks.append((2, math.hypot(rel[0], rel[1]), self.params["FENCE_RADIUS"]))
        new = 0
        for bit, value, limit in checks:
            if value >= limit:
                backup = self.fence_backup_m[bit]
                if not self.fence_breaches & bit or (backup and value >= backup):
                    new |= bit
                    self.fence_breaches |= bit
                    self.fence_backup_m[bit] = value + FENCE_BACKUP_M
            elif self.fence_breaches & bit:
                self.fence_breaches &= ~bit
                self.fence_backup_m[bit] = 0.0
        if not new:
            return
        names = [n for b, n in ((1, "Max Alt"), (2, "Circle")) if new & b]
        label = " and ".join(names) + (" fences" if len(names) > 1 else " fence")
        self.text(Severity.NOTICE, f"{label} breached")
        if not self.armed:
            return
        action = int(self.params["FENCE_ACTION"])
        if action == 0:
            return
        if self.land_complete:
            self.disarm(force=True)
            return
        if action == 2:
            self.set_mode(CopterMode.LAND)
        elif action == 4:
            self.set_mode(CopterMode.BRAKE)
        elif action == 3:
            self.set_mode(CopterMode.SMART_RTL)
        elif self.mode not in (CopterMode.RTL, CopterMode.LAND):
            self.set_mode(CopterMode.RTL)

"""Detection of a planner that is not getting anywhere: no progress or oscillation.

A step planner such as the potential field can settle in a local minimum (thesis 6.4):
the robot then stops, circles, or shakes back and forth. `ProgressMonitor` watches the
distance to the goal and the commanded direction over the recent plan calls and names
the symptom, so the planner reports ``stuck`` instead of looping forever.
"""

from __future__ import annotations

import math
from collections import deque

__all__ = ["ProgressMonitor"]

_REVERSAL_COS = -0.5  # consecutive directions more than 120 deg apart count as a reversal


class ProgressMonitor:
    """Watches progress toward the goal over a window of plan calls.

    ``window``: plan calls within which the distance to the goal must fall by
    ``min_progress`` [m] (else: no progress); the same window counts direction
    reversals, of which ``max_reversals`` or more mean oscillation.
    """

    def __init__(self, window: int, min_progress: float, max_reversals: int) -> None:
        self.window = window
        self.min_progress = min_progress
        self.max_reversals = max_reversals
        self.reset()

    def reset(self) -> None:
        """Forget the history (a new goal)."""
        self._anchor = math.inf
        self._since_anchor = 0
        self._previous: tuple[float, float] | None = None
        self._reversals: deque[bool] = deque(maxlen=self.window)
        self._reversal_count = 0  # sum(self._reversals), kept running

    def update(self, distance: float, direction: tuple[float, float]) -> str:
        """Record one plan call; the reason the planner is stuck, or ``""``."""
        if distance < self._anchor - self.min_progress:
            self._anchor, self._since_anchor = distance, 0
        else:
            self._since_anchor += 1
        prev = self._previous
        reversed_ = prev is not None and (
            prev[0] * direction[0] + prev[1] * direction[1] < _REVERSAL_COS
        )
        if len(self._reversals) == self.window:
            self._reversal_count -= self._reversals[0]
        self._reversals.append(reversed_)
        self._reversal_count += reversed_
        self._previous = direction
        if self._reversal_count >= self.max_reversals:
            return f"oscillation: {self._reversal_count} direction reversals in {self.window} steps"
        if self._since_anchor >= self.window:
            return (
                f"no progress: distance to goal {distance:.2f} m has not fallen by "
                f"{self.min_progress} m in {self.window} steps"
            )
        return ""

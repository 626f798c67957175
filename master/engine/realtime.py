"""Real-time pacing of the loop (``taff run --realtime FACTOR``), as on the paper's testbed (Fig. 6).

Step k of a run (counted from the first step this process runs) has the absolute deadline
``T0 + (k + 1) h / FACTOR`` on the monotonic clock, T0 taken when the loop starts: FACTOR 1 is
real time (10 s a step), 100 is 100 ms a step.  A step that ends before its deadline waits for it;
one that ends after it is a deadline miss, and the next step starts at once against its own
deadline (the deadlines never drift).  The lateness of each step (end minus deadline) goes to the
run's timing record.  A policy decides what a miss does: go on (the default) or stop the run
after ``max_misses`` misses.
"""

from __future__ import annotations

import math
import time


class DeadlinesMissed(RuntimeError):
    """The run missed more deadlines than ``--max-misses`` allows."""


class Pacer:
    """The deadlines of a run at ``factor`` times wall-clock speed (None: as fast as it goes)."""

    def __init__(self, factor: float | None, step_s: float, *, max_misses: int | None = None, clock=time.monotonic, sleep=time.sleep):
        if factor is not None and not (math.isfinite(factor) and factor > 0.0):
            raise ValueError(f"real-time factor {factor!r}: must be a positive number (1 is real time)")
        if max_misses is not None and max_misses < 0:
            raise ValueError(f"max misses {max_misses!r}: must be >= 0")
        self.factor, self.max_misses = factor, max_misses
        self.period_s = step_s / factor if factor else 0.0
        self._clock, self._sleep = clock, sleep
        self._t0 = 0.0
        self.misses = 0

    def start(self) -> None:
        """Take T0: the loop starts now."""
        self._t0 = self._clock()

    def finish(self, k: int) -> float:
        """Step ``k`` (0: the first this process runs) is done: wait for its deadline; returns its
        lateness (s; NaN when not paced), a positive one counted as a miss."""
        if not self.factor:
            return math.nan
        deadline = self._t0 + (k + 1) * self.period_s
        lateness = self._clock() - deadline
        if lateness > 0.0:
            self.misses += 1
        else:
            self._sleep(-lateness)
        return lateness

    def check(self, lateness_s: float) -> None:
        """Raise :class:`DeadlinesMissed` once the misses exceed ``max_misses`` (the policy)."""
        if self.max_misses is not None and self.misses > self.max_misses:
            raise DeadlinesMissed(f"{self.misses} deadline misses at x{self.factor:g} real time (--max-misses {self.max_misses}); "
                                  f"the last step ended {lateness_s * 1e3:.1f} ms after its deadline")


__all__ = ["DeadlinesMissed", "Pacer"]

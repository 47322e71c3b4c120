"""
The periodic source of a servo loop: absolute deadlines ``t0 + k T`` on a monotonic clock.

ROS-free; the clock and the sleep are injected, so the timing rules are tested without waiting.
Each deadline is the previous one plus the period, never "now plus the period", so waking late
does not shift the grid (no drift). A wake-up one or more whole periods after its deadline
skips the deadlines it missed and counts them, then goes on from the next one on the grid: one
cycle now, no burst of catch-up cycles (a servo loop must not write several commands in a row
to make up for a stall).
"""

import time
from typing import Callable


class Deadlines:
    """
    Wait for absolute deadlines ``start + k * period_ns``.

    :param period_ns: the period [ns].
    :param now_ns: the monotonic clock [ns].
    :param sleep_s: sleep for a duration [s].
    """

    def __init__(self, period_ns: int, now_ns: Callable[[], int] = time.monotonic_ns,
                 sleep_s: Callable[[float], None] = time.sleep) -> None:
        if period_ns <= 0:
            raise ValueError(f'period_ns must be > 0, got {period_ns}')
        self.period_ns = period_ns
        self._now_ns = now_ns
        self._sleep_s = sleep_s
        #: the next deadline [ns of the monotonic clock]
        self.next_ns = now_ns() + period_ns
        #: deadlines skipped because the loop woke up a whole period or more after them
        self.missed = 0

    def wait(self) -> int:
        """Sleep until the next deadline; return the wake-up time [ns] (for the loop timing)."""
        now = self._now_ns()
        next_ns = self.next_ns
        if now < next_ns:
            self._sleep_s((next_ns - now) * 1e-9)
            now = self._now_ns()
        elif now >= next_ns + self.period_ns:
            skipped = (now - next_ns) // self.period_ns
            self.missed += skipped
            next_ns += skipped * self.period_ns
        self.next_ns = next_ns + self.period_ns
        return now

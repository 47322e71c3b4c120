"""
The sequencer's stall bound, ROS-free: a running job needs sim time to advance.

A job waits on sim time (the stamps of joint_states), so the bound that ends a stuck wait is
*no sim-time progress for* ``timeout_s`` *of wall time* - not "no sample": a lockstep driver
re-publishes its waiting state every 0.2 s with the same stamp, which is no progress at all.

The check runs on a fast wall timer of this process. When that timer itself ran late by
several periods (this process was paused: SIGSTOP, a debugger, a swapped-out host), the
silence is this process's own, not the driver's: the bound starts over instead of blaming the
driver.
"""

from typing import Optional

#: a check this many periods after the previous one found this process paused
PAUSE_PERIODS = 3.0


class StallWatch:
    """
    Wall time since the last sim-time progress, and the reason when it exceeds the bound.

    :param timeout_s: wall time without a newer stamp before a running job is stalled [s].
    """

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        #: newest stamp seen [ns] (None: no sample yet)
        self.last_stamp_ns: Optional[int] = None
        #: wall time the newest stamp arrived [s]
        self.progress_s: Optional[float] = None
        #: wall time of the last sample of any stamp [s]
        self.sample_s: Optional[float] = None
        self._checked_s: Optional[float] = None
        #: how many checks found this process itself paused
        self.self_paused = 0

    def on_sample(self, stamp_ns: int, now_s: float) -> None:
        """Take a joint_states stamp arriving at wall time ``now_s``."""
        self.sample_s = now_s
        if self.last_stamp_ns is None or stamp_ns > self.last_stamp_ns:
            self.last_stamp_ns = stamp_ns
            self.progress_s = now_s

    def check(self, now_s: float, period_s: float) -> Optional[str]:
        """
        Tell why sim time counts as stalled at ``now_s`` (None: it is not).

        :param period_s: the period this check is called at [s]: a call later than
            :data:`PAUSE_PERIODS` periods after the previous one means this process was
            paused (its samples wait in the queue: not a stall of the driver).
        """
        previous, self._checked_s = self._checked_s, now_s
        if previous is not None and now_s - previous > PAUSE_PERIODS * period_s:
            self.self_paused += 1
            self.progress_s = now_s  # our own pause: give the driver a full bound again
            return None
        if self.progress_s is None:
            return 'no joint_states received yet'
        if now_s - self.progress_s <= self.timeout_s:
            return None
        if self.sample_s is not None and now_s - self.sample_s <= self.timeout_s:
            return (f'sim time stalled: joint_states keep the stamp {self.last_stamp_ns} ns '
                    f'for {now_s - self.progress_s:.2f} s (bound {self.timeout_s:g} s; the '
                    'driver is waiting for a command: is the controller running?)')
        return (f'no joint_states for {now_s - self.progress_s:.2f} s (bound '
                f'{self.timeout_s:g} s: driver stopped?)')

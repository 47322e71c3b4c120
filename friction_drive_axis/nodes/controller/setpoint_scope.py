"""
Which set-points the controller takes, ROS-free: a set-point belongs to one enable period.

A set-point is refused, with the reason, when

* the driver reports its output *disabled* (a target queued while disabled would fire after a
  later enable, long after whoever sent it stopped watching);
* it is stamped at or before the last sample computed (*late*: applying it at once would act
  at another time than its stamp says; it is refused, never latched);
* it is stamped more than ``setpoint_horizon_s`` after the last sample computed, or
  :data:`MAX_PENDING` set-points are already queued (the queue is bounded).

Every change of the driver's enable state (estop, a fault, disable, enable) drops the queue:
nothing sent in one enable period acts in the next (:class:`SetpointScope`).
"""

from dataclasses import dataclass
from typing import Optional

#: most set-points queued at once
MAX_PENDING = 10000


@dataclass
class Refusal:
    """Why a set-point was refused: the counter it counts in and one sentence."""

    counter: str
    reason: str


def refusal(stamp_ns: int, last_ns: Optional[int], horizon_ns: int,
            driver_enabled: Optional[bool], pending: int) -> Optional[Refusal]:
    """
    Tell why a set-point stamped ``stamp_ns`` is refused (None: it is taken).

    :param last_ns: stamp of the last sample computed (None: none yet).
    :param horizon_ns: how far after ``last_ns`` a set-point may take effect.
    :param driver_enabled: the driver's output state (None: not known yet).
    :param pending: set-points queued now.
    """
    if driver_enabled is False:
        return Refusal('disabled_setpoints', 'the driver output is disabled: set-points belong '
                       'to an enable period (~/enable first)')
    if last_ns is not None and stamp_ns <= last_ns:
        return Refusal('late_setpoints', f'stamped {stamp_ns} ns, at or before the last sample '
                       f'computed ({last_ns} ns): in the past')
    if last_ns is not None and stamp_ns - last_ns > horizon_ns:
        return Refusal('far_setpoints', f'stamped {stamp_ns} ns, more than the horizon '
                       f'{horizon_ns} ns after the last sample ({last_ns} ns)')
    if pending >= MAX_PENDING:
        return Refusal('overflow_setpoints', f'{pending} set-points already queued')
    return None


class SetpointScope:
    """The last refusal, and how many since the controller last reported them."""

    def __init__(self) -> None:
        self.last: Optional[Refusal] = None
        self.unreported = 0

    def refused(self, why: Refusal) -> None:
        """Remember a refusal."""
        self.last = why
        self.unreported += 1

    def take_unreported(self) -> int:
        """Return the refusals since the last call, and start counting again."""
        n, self.unreported = self.unreported, 0
        return n

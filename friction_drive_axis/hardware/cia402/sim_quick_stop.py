"""
The simulated CiA 402 drive's quick stop in cyclic synchronous torque, pure (no canopen).

A torque drive in quick stop active brakes the motion it senses on its own position feedback
(0x6064: the speed over the last period) at its max torque 0x6072 (per mille of the rated torque
0x6076, within its current range), against the direction the axis moved when the quick stop
began, until the speed reversed or fell inside :data:`STANDSTILL_M_S`; then it applies no torque
and leaves quick stop active as its quick stop option code 0x605A says (options 1..4: switch on
disabled, transition 12; 5..8: it stays in quick stop active, torque off). A torque drive has no
velocity ramp of its own, so options 1..4 all brake this way; option 0 disables at once, in the
state machine.
"""

from collections import Counter
from typing import Optional

from friction_drive_axis.hardware.cia402.state_machine import DeviceStateMachine

#: the speed below which the drive deems the axis standing (its standstill window, far above
#: the speed noise of its position feedback) [m/s]
STANDSTILL_M_S = 1e-3


class SimulatedQuickStop:
    """
    The braking of one quick stop at a time, a period per call.

    :param sm: the drive's state machine (left once the axis stands).
    :param count_m: one count of the position feedback [m].
    :param period_s: the cycle (SYNC) period [s].
    :param counters: the drive's counters (``quick_stops``, ``quick_stops_done``,
        ``quick_stop_periods``).
    """

    def __init__(self, sm: DeviceStateMachine, count_m: float, period_s: float,
                 counters: Counter) -> None:
        self.sm = sm
        self.count_m = count_m
        self.period_s = period_s
        self.counters = counters
        #: -1/+1: braking against that direction; 0: stopped; None: no quick stop
        self.direction: Optional[int] = None

    def end(self) -> None:
        """Forget the stop (the drive is out of quick stop active)."""
        self.direction = None

    def code(self, speed_counts: int, brake_code: int) -> int:
        """
        Return the DAC code of this period of quick stop active.

        :param speed_counts: position feedback change over the last period [counts].
        :param brake_code: the (positive) DAC code of the max torque.
        """
        speed_m_s = speed_counts * self.count_m / self.period_s
        if self.direction is None:      # the first period of this quick stop
            self.direction = (speed_m_s > 0.0) - (speed_m_s < 0.0)
            self.counters['quick_stops'] += 1
            if not self.direction:
                self.counters['quick_stops_done'] += 1
        direction = self.direction
        if direction and speed_m_s * direction > STANDSTILL_M_S:
            self.counters['quick_stop_periods'] += 1
            return -direction * brake_code
        if direction:                   # standstill reached now
            self.direction = 0
            self.counters['quick_stops_done'] += 1
        self.sm.quick_stop_done()       # options 1..4: switch on disabled (5..8: it stays)
        return 0

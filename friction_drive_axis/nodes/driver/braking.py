"""
The quick stop at a travel limit, ROS-free: brake to zero velocity, then disable.

Zeroing the output at a travel limit lets the carriage coast (seen: 0.37 m past the limit after
a ``move_to``). Like a CiA 402 drive's quick stop, the driver instead applies the available
force (its live ``force_limit_n``) against the motion until the carriage stands - the velocity
reversed, or fell below what one period of braking removes - and only then latches the fault
with the output zero. A carriage already at rest is not braked at all; a brake that does not
end within :data:`MAX_BRAKE_S` (no force available, a runaway) ends with the fault too.
"""

import math
from typing import Optional

#: the longest braking before the fault is latched anyway [s]
MAX_BRAKE_S = 2.0


class BrakingStop:
    """
    One braking stop at a time: the force per period until the carriage stands.

    :param mass_kg: the moving mass M_eq (what a braking force decelerates) [kg].
    :param period_s: the servo period [s].
    """

    def __init__(self, mass_kg: float, period_s: float) -> None:
        self.mass_kg = mass_kg
        self.period_s = period_s
        #: the fault latched when the stop ends (None: not braking)
        self.reason: Optional[str] = None
        self._direction = 0.0
        self._periods_left = 0
        #: periods braked in the last stop, and the speed it started from [m/s]
        self.braked_periods = 0
        self.start_velocity_m_s = 0.0

    @property
    def active(self) -> bool:
        """Tell whether a stop is in progress."""
        return self.reason is not None

    def _at_rest(self, velocity_m_s: float, force_n: float) -> bool:
        return abs(velocity_m_s) <= max(force_n, 0.0) / self.mass_kg * self.period_s

    def start(self, reason: str, velocity_m_s: float, force_n: float) -> bool:
        """Start a stop from ``velocity_m_s``; False when the carriage already stands."""
        self.start_velocity_m_s = velocity_m_s
        self.braked_periods = 0
        if not math.isfinite(velocity_m_s) or self._at_rest(velocity_m_s, force_n):
            return False
        self.reason = reason
        self._direction = math.copysign(1.0, velocity_m_s)
        self._periods_left = round(MAX_BRAKE_S / self.period_s)
        return True

    def force(self, velocity_m_s: float, force_n: float) -> Optional[float]:
        """Return the braking force for the next period (None: stopped, latch the fault)."""
        if (self._periods_left <= 0 or velocity_m_s * self._direction <= 0.0
                or self._at_rest(velocity_m_s, force_n)):
            return None
        self._periods_left -= 1
        self.braked_periods += 1
        return -self._direction * force_n

    def cancel(self) -> None:
        """End the stop (the output was disabled otherwise: estop, another fault)."""
        self.reason = None

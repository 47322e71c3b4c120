"""
The quick stop at a travel limit, ROS-free: brake to zero velocity, then disable.

Zeroing the output at a travel limit lets the carriage coast (seen: 0.37 m past the limit after
a ``move_to``). Each backend says how its axis stops
(:meth:`~friction_drive_axis.hardware.backend.AxisBackend.quick_stop`): the generic
:class:`BrakingStop` here (``sim``, ``can``), or a device's own (a CiA 402 drive's quick stop,
:class:`DeviceQuickStop`). The driver's servo loop only runs the :class:`QuickStop` it is given.

:class:`BrakingStop`: like a CiA 402 drive's quick stop, the driver applies the available force
(its live ``force_limit_n``) against the motion until the carriage stands - the velocity
reversed, or fell below what one period of braking removes - and only then latches the fault
with the output zero. A carriage already at rest is not braked at all; a brake that does not
end within :data:`MAX_BRAKE_S` (no force available, a runaway) ends with the fault too.
"""

import math
from typing import Optional

#: the longest braking before the fault is latched anyway [s]
MAX_BRAKE_S = 2.0


class QuickStop:
    """
    How the axis stops at a travel limit: what the driver's servo loop runs.

    :meth:`start` says whether the driver must command the stop (then :meth:`force` each period
    until it returns None, and the fault is latched) or whether the fault is latched at once
    (the carriage stands, or the device stops the axis on its own when the fault trips it).
    """

    #: the fault latched when the stop ends (None: no stop in progress)
    reason: Optional[str] = None
    #: periods the driver commanded in the last stop, and the speed it started from [m/s]
    braked_periods = 0
    start_velocity_m_s = 0.0

    @property
    def active(self) -> bool:
        """Tell whether a stop commanded by the driver is in progress."""
        return self.reason is not None

    def start(self, reason: str, velocity_m_s: float, force_n: float) -> bool:
        """Start a stop from ``velocity_m_s``; False: latch the fault now (nothing to command)."""
        raise NotImplementedError

    def force(self, velocity_m_s: float, force_n: float) -> Optional[float]:
        """Return the force for the next period (None: stopped, latch the fault)."""
        raise NotImplementedError

    def cancel(self) -> None:
        """End the stop (the output was disabled otherwise: estop, another fault)."""
        self.reason = None


class DeviceQuickStop(QuickStop):
    """
    The device stops the axis itself when the fault trips it (a CiA 402 drive's quick stop).

    The driver latches the fault at once; the device's own stop (its quick stop option code,
    on the motor it senses) does the rest.
    """

    def start(self, reason: str, velocity_m_s: float, force_n: float) -> bool:
        """Record the speed; False: the fault is latched now and the device stops."""
        self.start_velocity_m_s = velocity_m_s
        self.braked_periods = 0
        return False

    def force(self, velocity_m_s: float, force_n: float) -> Optional[float]:
        """Return None: the driver commands nothing (never called: :meth:`start` is False)."""
        return None


class BrakingStop(QuickStop):
    """
    One braking stop at a time: the force per period until the carriage stands.

    :param mass_kg: the moving mass M_eq (what a braking force decelerates) [kg].
    :param period_s: the servo period [s].
    """

    def __init__(self, mass_kg: float, period_s: float) -> None:
        self.mass_kg = mass_kg
        self.period_s = period_s
        self.reason: Optional[str] = None
        self._direction = 0.0
        self._periods_left = 0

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

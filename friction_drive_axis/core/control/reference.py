"""
Reference generator: how the controller's reference approaches a new target.

With no limits the reference steps straight to the target (what the paper's step tests do).
With a velocity and/or acceleration limit it approaches the target on a trapezoidal profile
whose braking follows ``v = sqrt(2 a |e|)``: the axis slows down as it nears the target, the
paper's closing suggestion for precise positioning at speed.
"""

import math
from typing import Tuple

from friction_drive_axis.core.config.controller import ProfileConfig
from friction_drive_axis.timebase import NS_PER_S


def profile_duration_s(distance_m: float, max_velocity_m_s: float,
                       max_acceleration_m_s2: float) -> float:
    """
    Return how long a trapezoidal profile takes over ``distance_m`` (0 limits: none) [s].

    ``d / v + v / a`` when the cruise speed is reached (``d >= v^2 / a``), ``2 sqrt(d / a)``
    otherwise; 0 for a step (no limit).
    """
    d = abs(distance_m)
    v = max_velocity_m_s or math.inf
    a = max_acceleration_m_s2 or math.inf
    if v == math.inf and a == math.inf:
        return 0.0
    if a == math.inf:
        return d / v
    if v == math.inf or d < v * v / a:
        return 2.0 * math.sqrt(d / a)
    return d / v + v / a


def move_profile_ns(distance_m: float, limits: Tuple[float, float], period_ns: int) -> int:
    """
    Return how long a profiled move's profile runs, rounded up to a tick [ns] (0: a step).

    :param limits: (velocity, acceleration) limits; (0, 0) is a step.
    """
    if limits[0] == 0.0 and limits[1] == 0.0:
        return 0
    seconds = profile_duration_s(distance_m, limits[0], limits[1])
    return math.ceil(seconds * NS_PER_S / period_ns) * period_ns


class ReferenceProfile:
    """
    Discrete velocity/acceleration-limited reference toward a target.

    :param config: limits; 0 means no limit.
    :param dt: sample period [s].
    """

    __slots__ = ('v_max', 'a_max', 'dt', 'is_step', 'position_m', 'velocity_m_s',
                 'acceleration_m_s2')

    def __init__(self, config: ProfileConfig, dt: float) -> None:
        if not dt > 0.0:
            raise ValueError(f'dt must be > 0, got {dt!r}')
        self.v_max = config.max_velocity_m_s or math.inf
        self.a_max = config.max_acceleration_m_s2 or math.inf
        self.dt = dt
        #: no limit configured: the reference jumps to the target
        self.is_step = self.v_max == math.inf and self.a_max == math.inf
        self.reset(0.0)

    def reset(self, position_m: float) -> None:
        """Stand still at ``position_m``."""
        self.position_m = position_m
        self.velocity_m_s = 0.0
        self.acceleration_m_s2 = 0.0

    def update(self, target_m: float) -> Tuple[float, float, float]:
        """Advance one sample toward ``target_m``; return (position, velocity, acceleration)."""
        e = target_m - self.position_m
        v0 = self.velocity_m_s
        dt = self.dt
        if self.is_step or e == 0.0 and v0 == 0.0:
            self.position_m, self.velocity_m_s, self.acceleration_m_s2 = target_m, 0.0, 0.0
            return target_m, 0.0, 0.0
        a = self.a_max
        if a == math.inf:
            v_des = math.copysign(min(self.v_max, abs(e) / dt), e)
            v = v_des
        else:
            # largest speed from which the discrete braking still stops at the target
            half = 0.5 * a * dt
            v_stop = math.sqrt(2.0 * a * abs(e) + half * half) - half
            v_des = math.copysign(min(self.v_max, v_stop), e)
            dv = v_des - v0
            v = v0 + max(-a * dt, min(a * dt, dv))
        step = v * dt
        if abs(step) >= abs(e) and abs(v) <= a * dt + 1e-300:
            self.position_m, v = target_m, 0.0
        else:
            self.position_m += step
        self.acceleration_m_s2 = (v - v0) / dt
        self.velocity_m_s = v
        return self.position_m, v, self.acceleration_m_s2

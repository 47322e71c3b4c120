"""
Time-stamped set-points: a target takes effect at its stamp, on an exact servo tick.

The controller uses only set-points stamped at or before the tick it is computing; a set-point
that arrives after its own time is *late* (a fault in lockstep, counted in realtime). The
offline simulation and the controller node share this class, so both pick the same target on
the same tick.

A set-point may carry the limits of the move toward it (a velocity and an acceleration limit:
the reference approaches the target on that profile); ``(0, 0)`` is the controller's own
profile, a step by default.
"""

import bisect
from typing import List, Optional, Tuple


class SetpointSchedule:
    """Pending ``(time_ns, target_m, limits)`` set-points and the one in effect."""

    def __init__(self) -> None:
        self._pending: List[Tuple[int, int, float, float, float]] = []
        self._seq = 0
        self.current_m: Optional[float] = None
        #: (velocity limit [m/s], acceleration limit [m/s^2]) of the set-point in effect
        self.current_limits: Tuple[float, float] = (0.0, 0.0)
        self.now_ns: Optional[int] = None
        self.late = 0

    def push(self, time_ns: int, target_m: float, max_velocity_m_s: float = 0.0,
             max_acceleration_m_s2: float = 0.0) -> bool:
        """
        Queue a target effective at ``time_ns``, approached within the given limits (0: none).

        :returns: False when the set-point is late (stamped before the last tick computed); it
            still takes effect at the next tick.
        """
        late = self.now_ns is not None and time_ns <= self.now_ns
        if late:
            self.late += 1
        # ties keep arrival order
        bisect.insort(self._pending, (time_ns, self._seq, target_m, max_velocity_m_s,
                                      max_acceleration_m_s2))
        self._seq += 1
        return not late

    def advance(self, t_ns: int) -> Optional[float]:
        """Apply every set-point stamped <= ``t_ns``; return the target in effect (None: none)."""
        pending = self._pending
        while pending and pending[0][0] <= t_ns:
            _, _, self.current_m, v, a = pending.pop(0)
            self.current_limits = (v, a)
        self.now_ns = t_ns
        return self.current_m

    def clear(self) -> None:
        """Drop pending set-points and forget the current one (after a reset)."""
        self._pending.clear()
        self.current_m = None

    @property
    def pending(self) -> int:
        """Return the number of set-points not yet in effect."""
        return len(self._pending)

"""
The driver's diagnostics status, ROS-free: taken from the servo loop in two steps.

In realtime the servo thread runs the loop while the executor thread builds ``/diagnostics``,
so building them must not hold the loop's lock for long (a diagnostics message costs ~0.3 ms
here, which inside the cycle stretched one cycle per second). :meth:`DriverDiagnostics.take`
runs under the lock and only swaps the window histograms and copies counters (O(1));
:meth:`DriverDiagnostics.values` turns that into key/values outside it (the percentiles). The
``total.*`` percentiles are read from the running histograms there: at most a sample off.
"""

from dataclasses import dataclass
import math
from typing import List, Optional, Tuple

from friction_drive_axis.hardware.backend import AxisBackend, Feedback
from friction_drive_axis.nodes.driver.loop_timing import Histogram
from friction_drive_axis.nodes.driver.servo_loop import ServoLoop

#: loop counters always present in the diagnostics
LOOP_COUNTERS = ('commands', 'late_commands', 'stale_commands', 'too_late_commands',
                 'ignored_commands', 'foreign_commands', 'bad_commands', 'republished',
                 'backend_errors')
#: command playout counters (realtime), as ``playout.<name>``
PLAYOUT_COUNTERS = ('on_time', 'missing', 'paid_back', 'never_arrived', 'unknown')


@dataclass
class TakenStatus:
    """What :meth:`DriverDiagnostics.take` copied under the lock."""

    now_s: float
    rate_hz: float
    periods: Histogram
    late: int
    latencies: Histogram
    head: List[Tuple[str, str]]
    tail: List[Tuple[str, str]]
    level: str
    message: str


class DriverDiagnostics:
    """
    Build the driver's diagnostics status, one window per call.

    :param loop: the servo loop.
    :param backend: its backend.
    :param clock_mode: the shared clock mode.
    :param rate_hz: the servo rate.
    :param start_s: monotonic time the first window starts.
    """

    def __init__(self, loop: ServoLoop, backend: AxisBackend, clock_mode: str,
                 rate_hz: float, start_s: float) -> None:
        self.loop = loop
        self.backend = backend
        self.clock_mode = clock_mode
        self.rate_hz = rate_hz
        self._since_s = start_s
        self._since_tick = 0

    def take(self, now_s: float) -> TakenStatus:
        """Copy what the status needs and start new windows (call with the loop's lock held)."""
        loop, backend = self.loop, self.backend
        elapsed = now_s - self._since_s
        rate = (loop.tick - self._since_tick) / elapsed if elapsed > 0.0 else math.nan
        self._since_s, self._since_tick = now_s, loop.tick
        periods, late = loop.timing.swap_window()
        latencies = loop.latency.swap_window()
        head = [('clock_mode', self.clock_mode), ('rate_hz', repr(self.rate_hz)),
                ('started', str(loop.started)), ('waiting', str(loop.waiting)),
                ('ticks', str(loop.tick)), ('loop_rate_hz', repr(rate))]
        tail = [('fault', backend.fault or ''), ('fault_monotonic_s', repr(loop.fault_at_s)),
                ('force_limit_n', repr(backend.force_limit_n)),
                ('watchdog_trips', str(backend.counters['watchdog_trips'])),
                ('watchdog_timeout_s', repr(backend.watchdog_timeout_s)),
                ('watchdog_overrun_s', repr(loop.watchdog_overrun_s)),
                ('watchdog_overrun_max_s', repr(loop.watchdog_overrun_max_s))]
        tail += [(k, str(loop.counters[k])) for k in LOOP_COUNTERS]
        tail.append(('unmatched_commands', str(loop.latency.unmatched)))
        tail.append(('last_backend_error', loop.last_backend_error))
        if loop.playout is not None:
            tail.append(('command_delay_samples', str(loop.playout.delay_samples)))
            tail += [(f'playout.{k}', str(loop.playout.counters[k])) for k in PLAYOUT_COUNTERS]
        fb: Optional[Feedback] = loop.last_feedback
        if fb is not None:
            tail += [('position_m', repr(fb.position_m)),
                     ('applied_force_n', repr(fb.applied_force_n))]
        tail += [('backend.' + k, v) for k, v in backend.diagnostics().items()]
        if backend.fault:
            level, message = 'error', f'fault latched: {backend.fault}'
        elif not loop.started:
            level, message = 'warn', 'waiting for the loop partners (lockstep tick 0)'
        elif backend.enabled:
            level, message = 'ok', 'enabled'
        else:
            level, message = 'ok', 'disabled'
        return TakenStatus(now_s, rate, periods, late, latencies, head, tail, level, message)

    def values(self, taken: TakenStatus) -> List[Tuple[str, str]]:
        """Return the key/values of what :meth:`take` copied (no lock needed)."""
        loop = self.loop
        values = list(taken.head)
        window = loop.timing.summary(taken.periods, taken.late)
        values += [(k, repr(v)) for k, v in window.items()]
        values += [('total.' + k, repr(v)) for k, v in loop.timing.summary().items()]
        values += [(k, repr(v)) for k, v in loop.latency.summary(taken.latencies).items()]
        values += [('total.' + k, repr(v)) for k, v in loop.latency.summary().items()]
        return values + taken.tail

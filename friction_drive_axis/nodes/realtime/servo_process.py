"""
A process's servo loop: its servo thread and the real-time options it runs under (ROS-free).

The node that owns the process's servo loop (the driver or the controller in a process of its
own, or the ``axis_container`` for both) builds one :class:`ServoProcess` from its
``realtime.*`` section, calls :meth:`ServoProcess.start` at the end of its start-up and
:meth:`ServoProcess.stop` before it is destroyed; it runs :meth:`ServoProcess.collect_garbage`
on its executor every ``realtime.gc_period_s`` and publishes
:meth:`ServoProcess.diagnostic_values` with its ``/diagnostics``. Logging is handed in.
"""

from typing import Callable, List, Optional, Sequence, Tuple

from friction_drive_axis.core.config.realtime import RealtimeConfig
from friction_drive_axis.nodes.realtime.deadlines import Deadlines
from friction_drive_axis.nodes.realtime.scheduling import OsCalls, RealtimeScheduling
from friction_drive_axis.nodes.realtime.servo_thread import Part, ServoThread

Log = Callable[[str], None]


class ServoProcess:
    """
    The servo thread of this process, started under the ``realtime.*`` options.

    :param config: the ``realtime`` section that applies to this process.
    :param wait: the thread's wait for the next cycle (e.g. ``Deadlines(period_ns).wait``).
    :param parts: ``(name, fn(now_s))`` run each cycle, in order.
    :param info: logs a line.
    :param warn: logs a warning.
    :param on_error: called (from the servo thread) with the exception that ended the loop.
    :param wake: makes a blocked ``wait`` return (to stop).
    :param deadlines: the periodic source, when ``wait`` is its (for the missed deadlines).
    :param os_calls: the OS calls of the scheduling (tests: refusing ones).
    """

    def __init__(self, config: RealtimeConfig, wait: Callable[[], Optional[int]],
                 parts: Sequence[Part], info: Log, warn: Log,
                 on_error: Callable[[BaseException], None],
                 wake: Callable[[], None] = lambda: None,
                 deadlines: Optional[Deadlines] = None,
                 os_calls: Optional[OsCalls] = None) -> None:
        self.config = config
        self.scheduling = RealtimeScheduling(config, os_calls)
        self.deadlines = deadlines
        self._info, self._warn = info, warn
        self.thread = ServoThread(wait, parts,
                                  prepare=lambda: self.scheduling.name_this_thread('servo'),
                                  wake=wake, on_error=on_error)
        self.started = False

    def start(self) -> None:
        """Apply the options (process, servo thread, gc), say what applies, start the loop."""
        sched = self.scheduling
        sched.apply_process()
        self.thread.start()
        sched.apply_servo_thread(self.thread.native_id)
        sched.settle_gc()
        self._info(sched.summary())
        warning = sched.warning()
        if warning:
            self._warn(warning)
        self.started = True
        self.thread.go()

    def stop(self) -> None:
        """Stop the servo thread (after its cycle in progress)."""
        if self.started:
            self.thread.stop()
            self.scheduling.stop_tracking()

    def collect_garbage(self) -> None:
        """Collect garbage outside the cycle (the periodic timer of ``realtime.gc: freeze``)."""
        if self.config.gc == 'freeze':
            self.scheduling.collect()

    def diagnostic_values(self) -> List[Tuple[str, str]]:
        """Return ``rt.*`` (what applies) and ``servo.*`` (cycles, missed deadlines, CPU)."""
        sched, thread = self.scheduling, self.thread
        values = sorted(sched.report.items())
        values += [('rt.refused', '; '.join(sched.refusals())),
                   ('gc.automatic_collections', str(sched.automatic_collections)),
                   ('gc.collections_outside_cycle', str(sched.collections)),
                   ('servo.cycles', str(thread.cycles)),
                   ('servo.parts', ' '.join(name for name, _ in thread.parts))]
        if self.deadlines is not None:
            values.append(('servo.missed_deadlines', str(self.deadlines.missed)))
        values += [(f'servo.cpu_us_per_cycle.{name}', f'{us:.1f}')
                   for name, us in thread.cpu_us_per_cycle().items()]
        return values

    @property
    def failed(self) -> bool:
        """Tell whether the servo loop ended with an error."""
        return self.thread.error is not None

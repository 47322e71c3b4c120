"""
Real-time scheduling of a process that runs the servo loop, and the axis_container's section.

``realtime.*`` is a section of every node that runs per sample (the driver and the controller)
and of the ``axis_container``. Scheduling belongs to a process, so in separate processes each
node applies its own; in the container only the container's apply. They are applied at start
in ``clock_mode: realtime`` only: a lockstep loop runs as fast as it can and must not hold a
real-time priority.
"""

from dataclasses import dataclass

from friction_drive_axis.core.config.schema import param, Section, section

#: the highest SCHED_FIFO priority the servo thread may take (99 is left to the kernel's own)
MAX_PRIORITY = 98


@dataclass(frozen=True)
class RealtimeConfig(Section):
    """Scheduling, memory locking and garbage collection of a servo process."""

    priority: int = param(80, 'SCHED_FIFO priority of the servo thread; every other thread of '
                          'the process one below (executor, middleware); 0 = normal scheduling',
                          low=0, high=MAX_PRIORITY)
    cpu: int = param(-1, 'CPU the servo thread is pinned to (-1 = any)', low=-1, high=1023)
    lock_memory: bool = param(False, 'mlockall(MCL_CURRENT + MCL_FUTURE) at start: no page '
                              'fault in the loop, at the price of every thread stack and '
                              'middleware segment resident (~0.4 GB per process here)')
    gc: str = param('freeze', 'freeze: after start-up collect once, freeze what lives and '
                    'turn automatic collection off; collect every gc_period_s on the executor '
                    "thread, never in the cycle; default: Python's automatic collector",
                    choices=('freeze', 'default'))
    gc_period_s: float = param(1.0, 'gc freeze: period of the collection outside the cycle',
                               unit='s', low=0.05, high=3600.0)


@dataclass(frozen=True)
class ContainerConfig(Section):
    """The ``axis_container``: driver, controller (and sequencer) in one process."""

    sequencer: bool = param(True, 'Also run the step_sequencer in this process (its own '
                            'threads)')
    realtime: RealtimeConfig = section(RealtimeConfig)

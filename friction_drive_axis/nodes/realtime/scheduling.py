"""
Real-time scheduling of a servo process from its ``realtime.*`` parameters (ROS-free).

What is applied, and where (every step is reported in :attr:`RealtimeScheduling.report`, the
node puts it in its log and on ``/diagnostics`` as ``rt.*``):

* :meth:`~RealtimeScheduling.apply_process`, once, after the nodes are built: CPython's GIL
  switch interval down to :data:`SWITCH_INTERVAL_S` (another Python thread of the process holds
  the interpreter at most that long when the servo thread wakes), ``mlockall`` with
  ``realtime.lock_memory``, and with ``realtime.priority`` > 0 every thread of the process
  (executor, middleware receive and event threads) to SCHED_FIFO one below the servo thread;
  threads started later inherit it. The whole process, not the servo thread alone: a FIFO
  servo thread waiting for the GIL that a preempted normal thread holds, or for a sample that a
  normal middleware thread has not delivered yet, is no better than a normal one.
* :meth:`~RealtimeScheduling.apply_servo_thread`, for the servo thread: SCHED_FIFO
  ``realtime.priority``, the CPU of ``realtime.cpu``; (the thread itself sets a 1 us timer slack
  and its name, :func:`name_this_thread`).
* :meth:`~RealtimeScheduling.settle_gc` at the end of start-up with ``realtime.gc: freeze``:
  one full collection, ``gc.freeze()`` (everything alive is never scanned again) and automatic
  collection off; :meth:`~RealtimeScheduling.collect` then runs every ``gc_period_s`` on the
  executor thread, never inside the cycle, and costs microseconds.

When the OS refuses an option (no CAP_SYS_NICE and no rtprio limit, no CAP_IPC_LOCK, a CPU
outside the allowed set) the node runs on without it and :meth:`~RealtimeScheduling.refusals`
names what was refused and why, for one warning.
"""

import ctypes
import gc
import os
import sys
from typing import Dict, List, Optional, Sequence, Set

from friction_drive_axis.core.config.realtime import RealtimeConfig

#: sys.setswitchinterval of a process with a servo thread (CPython's default: 5 ms) [s]
SWITCH_INTERVAL_S = 2e-4
#: timer slack of the servo thread: how late the kernel may fire its sleep [ns] (default 50 us)
TIMER_SLACK_NS = 1000
_PR_SET_NAME = 15
_PR_SET_TIMERSLACK = 29
_MCL_CURRENT, _MCL_FUTURE = 1, 2


def _libc():
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:  # pragma: no cover - not a glibc/musl system
        return None


class OsCalls:
    """The operating-system calls the scheduling makes (tests substitute refusing ones)."""

    def __init__(self) -> None:
        self._libc = _libc()

    def thread_ids(self) -> List[int]:
        """Return the ids of every thread of this process."""
        return [int(t) for t in os.listdir('/proc/self/task')]

    def set_fifo(self, tid: int, priority: int) -> None:
        """SCHED_FIFO ``priority`` for thread ``tid``; raises OSError when refused."""
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))

    def set_cpu(self, tid: int, cpu: int) -> None:
        """Pin thread ``tid`` to ``cpu``; raises OSError when refused."""
        os.sched_setaffinity(tid, {cpu})

    def lock_memory(self) -> None:
        """mlockall(MCL_CURRENT | MCL_FUTURE); raises OSError when refused."""
        if self._libc is None or self._libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
            errno = ctypes.get_errno() if self._libc is not None else 38
            raise OSError(errno, os.strerror(errno))

    def name_thread(self, name: str, slack_ns: int) -> None:
        """Name the calling thread (``/proc``, ``top -H``) and set its timer slack."""
        if self._libc is not None:
            self._libc.prctl(_PR_SET_NAME, ctypes.c_char_p(name.encode()[:15]), 0, 0, 0)
            self._libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0)


def _reason(err: OSError) -> str:
    return err.strerror or str(err)


class RealtimeScheduling:
    """
    Apply ``realtime.*`` to this process and its servo thread; say what was applied.

    :param config: the process's ``realtime`` section.
    :param os_calls: the OS calls (default: the real ones).
    """

    def __init__(self, config: RealtimeConfig, os_calls: Optional[OsCalls] = None) -> None:
        self.config = config
        self.os = os_calls if os_calls is not None else OsCalls()
        #: what was applied, by ``rt.*`` key, in words
        self.report: Dict[str, str] = {}
        self._refused: List[str] = []
        self._refused_keys: Set[str] = set()
        self._manual = False
        #: collections the interpreter started on its own (in whatever thread allocated)
        self.automatic_collections = 0
        #: collections made by :meth:`collect`
        self.collections = 0

    # -- process -------------------------------------------------------------------------------
    def apply_process(self) -> None:
        """Switch interval, memory locking and the priority of every thread (see the module)."""
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        self.report['rt.switch_interval_s'] = repr(SWITCH_INTERVAL_S)
        cfg = self.config
        if cfg.lock_memory:
            try:
                self.os.lock_memory()
                self.report['rt.lock_memory'] = 'locked (mlockall current + future)'
            except OSError as err:
                self._refuse('lock_memory', 'realtime.lock_memory (mlockall)', err)
        else:
            self.report['rt.lock_memory'] = 'off'
        if cfg.priority > 0:
            others = self.other_priority
            tids = self.os.thread_ids()
            try:
                for tid in tids:
                    self.os.set_fifo(tid, others)
                self.report['rt.process_priority'] = (f'SCHED_FIFO {others} ({len(tids)} threads '
                                                      'at start, later ones inherit it)')
            except OSError as err:
                self._refuse('process_priority', f'realtime.priority {cfg.priority} '
                             '(SCHED_FIFO)', err)
        else:
            self.report['rt.process_priority'] = 'normal (SCHED_OTHER)'

    @property
    def other_priority(self) -> int:
        """SCHED_FIFO priority of the process's other threads: one below the servo thread."""
        return max(1, self.config.priority - 1)

    # -- servo thread --------------------------------------------------------------------------
    def apply_servo_thread(self, tid: int) -> None:
        """SCHED_FIFO priority and CPU affinity of the servo thread ``tid``."""
        cfg = self.config
        if cfg.priority > 0:
            if 'process_priority' in self._refused_keys:
                self.report['rt.priority'] = self.report['rt.process_priority']
            else:
                try:
                    self.os.set_fifo(tid, cfg.priority)
                    self.report['rt.priority'] = f'SCHED_FIFO {cfg.priority} (servo thread)'
                except OSError as err:
                    self._refuse('priority', f'realtime.priority {cfg.priority} (SCHED_FIFO)',
                                 err)
        else:
            self.report['rt.priority'] = 'normal (SCHED_OTHER)'
        if cfg.cpu >= 0:
            try:
                self.os.set_cpu(tid, cfg.cpu)
                self.report['rt.cpu'] = str(cfg.cpu)
            except OSError as err:
                self._refuse('cpu', f'realtime.cpu {cfg.cpu}', err)
        else:
            self.report['rt.cpu'] = 'any'

    def name_this_thread(self, name: str) -> None:
        """Name the calling (servo) thread and give it the short timer slack."""
        self.os.name_thread(name, TIMER_SLACK_NS)

    # -- garbage collection --------------------------------------------------------------------
    def settle_gc(self) -> None:
        """At the end of start-up (``gc: freeze``): collect, freeze, automatic collection off."""
        if self.config.gc != 'freeze':
            self.report['rt.gc'] = "Python's automatic collector"
            self._gc_tracking()
            return
        gc.collect()
        gc.freeze()
        gc.disable()
        self._gc_tracking()  # from here on, an automatic collection would be counted
        self.report['rt.gc'] = (f'frozen ({gc.get_freeze_count()} objects), automatic '
                                f'collection off, collected every {self.config.gc_period_s:g} s '
                                'outside the cycle')

    def collect(self) -> None:
        """Collect what was allocated since the last time (the periodic, off-cycle collection)."""
        self._manual = True
        try:
            gc.collect()
            self.collections += 1
        finally:
            self._manual = False

    def _gc_tracking(self) -> None:
        if self._on_gc not in gc.callbacks:
            gc.callbacks.append(self._on_gc)

    def _on_gc(self, phase: str, info: dict) -> None:
        if phase == 'start' and not self._manual:
            self.automatic_collections += 1

    def stop_tracking(self) -> None:
        """Remove the collection counter (when the process's servo loop ends)."""
        if self._on_gc in gc.callbacks:
            gc.callbacks.remove(self._on_gc)

    # -- reporting -----------------------------------------------------------------------------
    def _refuse(self, key: str, what: str, err: OSError) -> None:
        self._refused.append(f'{what}: {_reason(err)}')
        self._refused_keys.add(key)
        self.report[f'rt.{key}'] = f'refused by the OS ({_reason(err)})'

    def refusals(self) -> Sequence[str]:
        """Return what the OS refused, one phrase each (empty: everything applied)."""
        return tuple(self._refused)

    def warning(self) -> str:
        """Return the one warning for every refusal ('' when nothing was refused)."""
        if not self._refused:
            return ''
        return ('real-time options refused by the OS, running on without them: '
                + '; '.join(self._refused) + ' (SCHED_FIFO needs CAP_SYS_NICE or an rtprio '
                'limit such as "ulimit -r 99"; mlockall needs CAP_IPC_LOCK or a memlock limit)')

    def summary(self) -> str:
        """Return one line stating what applies (for the log)."""
        keys = ('rt.priority', 'rt.process_priority', 'rt.cpu', 'rt.lock_memory', 'rt.gc',
                'rt.switch_interval_s')
        return 'real time: ' + ', '.join(f'{k[3:]} {self.report[k]}' for k in keys
                                         if k in self.report)

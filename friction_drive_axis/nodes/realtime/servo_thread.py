"""
The servo thread: one thread that waits for the next cycle and runs the servo parts in order.

ROS-free. What it waits for is handed in: :class:`~.deadlines.Deadlines` (the driver's periodic
source) or a wait for the next sample (a controller in its own process). Each cycle runs the
parts in order with the wake-up time, e.g. in the axis_container the driver's cycle (take the
commands, read, publish the state, write) and then the controller's (take that state, compute,
publish the command). The thread's CPU time is sampled every :data:`CPU_SAMPLE_EVERY` cycles
per part and for the wait (the wake-up costs CPU too): cheap enough for every cycle, and what
the benchmark reports per node when two nodes share the thread.

A part that raises ends the loop: ``on_error`` is called with the exception (the node logs it
and stops the process; a servo loop must not die silently).
"""

import threading
import time
from typing import Callable, Dict, Optional, Sequence, Tuple

#: the CPU time of the parts is read every this many cycles (a thread-clock read costs ~1 us)
CPU_SAMPLE_EVERY = 8

Part = Tuple[str, Callable[[float], None]]


class ServoThread(threading.Thread):
    """
    Run ``parts`` once per cycle; a cycle starts when ``wait()`` returns.

    :param wait: blocks until the next cycle; returns the wake-up time [ns of the monotonic
        clock], or None for no cycle (a timeout, a stop).
    :param parts: ``(name, fn(now_s))`` run in order each cycle.
    :param prepare: called first in the thread (name it, set its timer slack).
    :param wake: makes a blocked ``wait()`` return (for :meth:`stop`).
    :param on_error: called with the exception that ended the loop.
    """

    def __init__(self, wait: Callable[[], Optional[int]], parts: Sequence[Part],
                 prepare: Callable[[], None] = lambda: None,
                 wake: Callable[[], None] = lambda: None,
                 on_error: Callable[[BaseException], None] = lambda err: None) -> None:
        super().__init__(name='servo', daemon=True)
        self._wait = wait
        self.parts = list(parts)
        self._prepare = prepare
        self._wake = wake
        self._on_error = on_error
        self._go = threading.Event()
        self._running = True
        #: cycles run
        self.cycles = 0
        #: sampled thread CPU time per part and for 'wait' [ns], over :attr:`cpu_samples` cycles
        self.cpu_ns: Dict[str, int] = {name: 0 for name, _ in self.parts}
        self.cpu_ns['wait'] = 0
        self.cpu_samples = 0
        self.error: Optional[BaseException] = None

    def go(self) -> None:
        """Let the loop start (the thread waits for this after :meth:`start`)."""
        self._go.set()

    def run(self) -> None:
        """Wait, run the parts, repeat until :meth:`stop`."""
        self._prepare()
        self._go.wait()
        wait, parts, cpu = self._wait, self.parts, self.cpu_ns
        clock = time.thread_time_ns
        try:
            while self._running:
                sample = self.cycles % CPU_SAMPLE_EVERY == 0
                if sample:
                    c0 = clock()
                now_ns = wait()
                if now_ns is None or not self._running:
                    continue
                now_s = now_ns * 1e-9
                if sample:
                    c1 = clock()
                    cpu['wait'] += c1 - c0
                    for name, fn in parts:
                        fn(now_s)
                        c2 = clock()
                        cpu[name] += c2 - c1
                        c1 = c2
                    self.cpu_samples += 1
                else:
                    for _, fn in parts:
                        fn(now_s)
                self.cycles += 1
        except BaseException as err:  # noqa: B902 - whatever ends the loop must be reported
            self.error = err
            self._on_error(err)

    def cpu_us_per_cycle(self) -> Dict[str, float]:
        """Return the mean thread CPU per cycle [us] of each part and of the wait."""
        n = self.cpu_samples
        return {name: (ns / n * 1e-3 if n else float('nan')) for name, ns in self.cpu_ns.items()}

    def stop(self, timeout_s: float = 1.0) -> None:
        """End the loop after the cycle in progress and wait for the thread."""
        self._running = False
        self._go.set()
        self._wake()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout_s)

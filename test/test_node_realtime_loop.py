"""
The realtime servo loop's parts without ROS: deadlines, the servo thread, the scheduling.

Time is simulated (a fake clock and sleep), the OS calls are substituted where a test needs the
OS to refuse: the node-level tests of the same options live in ``test_node_realtime.py``.
"""

import gc
import threading

from friction_drive_axis.core.config.realtime import RealtimeConfig
from friction_drive_axis.nodes.realtime.deadlines import Deadlines
from friction_drive_axis.nodes.realtime.scheduling import OsCalls, RealtimeScheduling
from friction_drive_axis.nodes.realtime.servo_process import ServoProcess
from friction_drive_axis.nodes.realtime.servo_thread import ServoThread
import pytest

PERIOD_NS = 500_000


class FakeClock:
    """A monotonic clock [ns] that sleeping advances, plus an extra delay per sleep."""

    def __init__(self) -> None:
        self.now = 1_000_000_000
        self.oversleep = []  # ns added to the next sleeps (a late wake-up), in order

    def now_ns(self) -> int:
        return self.now

    def sleep_s(self, seconds: float) -> None:
        self.now += round(seconds * 1e9) + (self.oversleep.pop(0) if self.oversleep else 0)


def test_deadlines_stay_on_the_grid_whatever_the_wake_up_lateness():
    clock = FakeClock()
    start = clock.now
    d = Deadlines(PERIOD_NS, clock.now_ns, clock.sleep_s)
    clock.oversleep = [100_000, 0, 300_000, 0, 0]  # late by 0.2 T and 0.6 T: no drift
    wakes = [d.wait() for _ in range(6)]
    assert wakes[0] == start + PERIOD_NS + 100_000
    assert wakes[1:] == [start + k * PERIOD_NS + extra for k, extra in
                         ((2, 0), (3, 300_000), (4, 0), (5, 0), (6, 0))]
    assert d.missed == 0 and d.next_ns == start + 7 * PERIOD_NS


def test_a_stall_skips_and_counts_the_missed_deadlines_without_a_burst():
    clock = FakeClock()
    start = clock.now
    d = Deadlines(PERIOD_NS, clock.now_ns, clock.sleep_s)
    d.wait()                                     # deadline 1
    clock.now = start + 4 * PERIOD_NS + 200_000  # the loop stalled 3.4 periods
    assert d.wait() == clock.now                 # runs once, now (deadlines 2, 3 skipped)
    assert d.missed == 2 and d.next_ns == start + 5 * PERIOD_NS
    assert d.wait() == start + 5 * PERIOD_NS     # then on the grid again: no catch-up burst
    with pytest.raises(ValueError):
        Deadlines(0)


def test_the_servo_thread_runs_its_parts_in_order_and_reports_an_error():
    calls = []
    ticks = iter(range(1, 1000))
    done, release = threading.Event(), threading.Event()

    def wait():
        k = next(ticks)
        if k > 40:  # blocks like a wait for the next sample, until stop() wakes it
            done.set()
            release.wait()
            return None
        return k * PERIOD_NS

    def driver(now_s):
        calls.append(('driver', now_s))

    def controller(now_s):
        calls.append(('controller', now_s))
    thread = ServoThread(wait, [('driver', driver), ('controller', controller)],
                         wake=release.set)
    thread.start()
    thread.go()
    assert done.wait(5.0)
    thread.stop()
    assert not thread.is_alive() and thread.cycles == 40
    assert [c[0] for c in calls[:4]] == ['driver', 'controller', 'driver', 'controller']
    assert calls[0][1] == calls[1][1] == PERIOD_NS * 1e-9
    assert set(thread.cpu_us_per_cycle()) == {'driver', 'controller', 'wait'}
    errors = []

    def broken(now_s):
        raise RuntimeError('boom')
    thread = ServoThread(lambda: 1, [('driver', broken)], on_error=errors.append)
    thread.start()
    thread.go()
    thread.join(5.0)
    assert not thread.is_alive() and isinstance(errors[0], RuntimeError)
    assert thread.error is errors[0]


class RefusingOs(OsCalls):
    """What a machine without CAP_SYS_NICE / CAP_IPC_LOCK answers, recorded."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = []

    def thread_ids(self):
        return [101, 102, 103]

    def set_fifo(self, tid, priority):
        self.calls.append(('fifo', tid, priority))
        raise PermissionError(1, 'Operation not permitted')

    def set_cpu(self, tid, cpu):
        self.calls.append(('cpu', tid, cpu))

    def lock_memory(self):
        self.calls.append(('mlockall',))
        raise PermissionError(1, 'Operation not permitted')

    def name_thread(self, name, slack_ns):
        self.calls.append(('name', name, slack_ns))


def test_a_refusal_is_one_warning_and_the_rest_still_applies():
    os_calls = RefusingOs()
    sched = RealtimeScheduling(RealtimeConfig(priority=80, cpu=1, lock_memory=True), os_calls)
    sched.apply_process()
    sched.apply_servo_thread(104)
    assert ('mlockall',) in os_calls.calls and ('fifo', 101, 79) in os_calls.calls
    assert ('fifo', 104, 80) not in os_calls.calls  # refused for the process already
    assert os_calls.calls[-1] == ('cpu', 104, 1)     # the affinity still applies
    assert sched.report['rt.cpu'] == '1'
    for key in ('rt.priority', 'rt.process_priority', 'rt.lock_memory'):
        assert 'Operation not permitted' in sched.report[key]
    warning = sched.warning()
    assert warning.count('Operation not permitted') == 2  # one warning naming both
    assert 'realtime.priority 80' in warning and 'realtime.lock_memory' in warning
    ok = RealtimeScheduling(RealtimeConfig(priority=0), RefusingOs())
    ok.apply_process()
    ok.apply_servo_thread(1)
    assert ok.warning() == '' and ok.report['rt.priority'] == 'normal (SCHED_OTHER)'


def test_the_servo_process_logs_once_and_runs_on_when_refused():
    infos, warnings = [], []
    cycles = []
    clock = FakeClock()
    deadlines = Deadlines(PERIOD_NS, clock.now_ns, clock.sleep_s)
    gc_was_enabled = gc.isenabled()
    servo = ServoProcess(RealtimeConfig(priority=50, gc='freeze'), deadlines.wait,
                         [('driver', cycles.append)], infos.append, warnings.append,
                         on_error=lambda err: None, deadlines=deadlines,
                         os_calls=RefusingOs())
    try:
        servo.start()
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        servo.collect_garbage()
        for _ in range(200):
            if len(cycles) > 20:
                break
            threading.Event().wait(0.01)
        values = dict(servo.diagnostic_values())
    finally:
        servo.stop()
        gc.unfreeze()
        if gc_was_enabled:
            gc.enable()
    assert len(cycles) > 20                       # it runs on at normal priority
    assert len(warnings) == 1 and 'SCHED_FIFO' in warnings[0]
    assert len(infos) == 1 and infos[0].startswith('real time: ')
    assert values['rt.priority'].startswith('refused by the OS')
    assert values['gc.collections_outside_cycle'] == '1'
    assert values['gc.automatic_collections'] == '0'
    assert int(values['servo.cycles']) >= 20 and values['servo.missed_deadlines'] == '0'

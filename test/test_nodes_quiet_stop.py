"""
A node stopped by Ctrl-C (SIGINT) or SIGTERM at any moment of its start-up ends quietly, exit 0.

A node module imports rclpy, numpy and scipy before its ``main`` runs (seconds on a loaded
machine); without the entry points' early handler a Ctrl-C in that time printed a
KeyboardInterrupt traceback from every node. The test signals each node at a moment it can see
in /proc: as soon as rclpy's extension is mapped (the node module is still importing), or once
the node's own handler is in place (SIGTERM among the caught signals, /proc/PID/status SigCgt)
and some time after (constructing, spinning). The output must hold no traceback and the exit
code must be 0 every time.
"""

import signal
import time

from friction_drive_axis.cli import processes
import pytest

pytestmark = pytest.mark.ros

NODES = ('driver', 'controller', 'step_sequencer', 'recorder')


def importing_rclpy(pid: int) -> bool:
    """Tell whether process ``pid`` has loaded rclpy's extension (its imports are under way)."""
    with open(f'/proc/{pid}/maps', 'rb') as maps:
        return b'_rclpy_pybind11' in maps.read()


def catches_sigterm(pid: int) -> bool:
    """Tell whether process ``pid`` has a handler for SIGTERM (the interpreter has none)."""
    with open(f'/proc/{pid}/status', encoding='ascii') as status:
        for line in status:
            if line.startswith('SigCgt:'):
                return bool(int(line.split()[1], 16) & (1 << (signal.SIGTERM - 1)))
    return False


@pytest.mark.parametrize('ready, delay_s, sig', [
    (importing_rclpy, 0.0, signal.SIGINT),   # in the middle of the node module's imports
    (importing_rclpy, 0.0, signal.SIGTERM),
    (catches_sigterm, 0.5, signal.SIGINT),
    (catches_sigterm, 3.0, signal.SIGINT),   # spinning
], ids=['importing-SIGINT', 'importing-SIGTERM', 'starting-SIGINT', 'spinning-SIGINT'])
def test_a_stop_during_start_up_is_quiet(ros_graph, tmp_path, ready, delay_s, sig):
    params = {'output_dir': str(tmp_path / 'runs')}
    procs = [ros_graph.spawn(processes.find_executable(name), params, '/axis_quiet')
             for name in NODES]
    deadline = time.monotonic() + 30.0
    waiting = list(procs)
    while waiting:  # each one is signalled the moment it is ready (or all, after the delay)
        assert time.monotonic() < deadline and all(p.poll() is None for p in waiting)
        for proc in [p for p in waiting if ready(p.pid)]:
            waiting.remove(proc)
            if not delay_s:
                proc.send_signal(sig)
        time.sleep(0.001)
    if delay_s:
        time.sleep(delay_s)
        for proc in procs:
            proc.send_signal(sig)
    for name, proc in zip(NODES, procs):
        code = proc.wait(timeout=30)
        text = ros_graph.output(proc)
        assert code == 0, f'{name}: exit {code}\n{text[-2000:]}'
        assert 'Traceback' not in text and 'KeyboardInterrupt' not in text, f'{name}:\n{text}'


# (rclpy's Executor.__del__ trips over the executor whose construction failed: its noise only)
@pytest.mark.filterwarnings('ignore::pytest.PytestUnraisableExceptionWarning')
def test_an_error_raised_because_a_stop_shut_the_context_down_is_a_quiet_stop():
    # the sequencer keeps rclpy's own SIGINT handler, which shuts the context down at once: a
    # Ctrl-C while its node or executors are being built made the next rclpy call raise
    # "the given context is not valid", a traceback and exit 1 (seen in test_bringup)
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from friction_drive_axis.nodes.spin import run_node

    def built_during_a_stop():
        rclpy.shutdown()                 # what rclpy's SIGINT handler does
        return MultiThreadedExecutor()   # raises: the context is not valid

    rclpy.init(domain_id=0)
    run_node(built_during_a_stop, lambda node: None)  # returns quietly
    assert not rclpy.ok()

    def broken():
        raise ValueError('a real bug')

    rclpy.init(domain_id=0)
    with pytest.raises(ValueError, match='a real bug'):  # with the context up: not hidden
        run_node(broken, lambda node: None)
    assert not rclpy.ok()  # and the context is shut down all the same

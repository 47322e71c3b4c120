"""
Running a node: spinning it on the EventsExecutor without its traps, and cleaning up.

``rclpy.experimental.EventsExecutor`` costs ~5x less CPU per callback than the
SingleThreadedExecutor and has far smaller timer maxima, which the 2 kHz loop needs. Its traps
with the rclpy Jazzy wheels: ``spin()`` without a timeout can busy-loop and ignore SIGTERM, and
the process segfaults at exit with the SHM transport unless ``executor.shutdown()`` runs first.
:func:`spin_events` avoids both: it spins in slices of at most ``slice_s`` from a loop that
checks ``rclpy.ok()``, and always shuts the executor down before :func:`run_node` destroys the
node.
"""

import signal
from typing import Callable, Optional

from friction_drive_axis.nodes import stop_flag
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

try:  # Jazzy ships it as experimental; fall back if a build lacks it
    from rclpy.experimental import EventsExecutor
except ImportError:  # pragma: no cover - depends on the rclpy build
    EventsExecutor = None

#: longest time one spin call blocks before the loop re-checks rclpy.ok() [s]
SLICE_S = 0.2


def make_executor():
    """Return an EventsExecutor (or a SingleThreadedExecutor where it is missing)."""
    return EventsExecutor() if EventsExecutor is not None else SingleThreadedExecutor()


def spin_executor(executor, slice_s: float = SLICE_S) -> None:
    """
    Spin until :func:`request_stop` (SIGINT/SIGTERM) or until the context shuts down.

    All events are processed inside the executor (``spin_until_future_complete`` on a future
    that :func:`request_stop` completes), so no Python loop runs per callback; the slice only
    bounds how long a stop request can go unnoticed.
    """
    while rclpy.ok() and not stop_flag.STOP:
        # a fresh future per slice: done-callbacks never pile up on one future
        _CURRENT[0] = Future()
        executor.spin_until_future_complete(_CURRENT[0], timeout_sec=slice_s)


_CURRENT = [Future()]


def request_stop(*_args) -> None:
    """Make :func:`spin_executor` return (a signal handler: ``(signum, frame)`` ignored)."""
    stop_flag.request()
    if not _CURRENT[0].done():
        _CURRENT[0].set_result(True)


def spin_events(node: Node) -> None:
    """Spin ``node`` with :func:`spin_executor` on a new executor; shut the executor down after."""
    executor = make_executor()
    try:
        executor.add_node(node)
        spin_executor(executor)
    finally:
        executor.shutdown()


def run_node(factory: Callable[[], Node], spin: Callable[[Node], None]) -> int:
    """
    Build a node after ``rclpy.init``, spin it, and always destroy it and shut the context down.

    A KeyboardInterrupt or an external shutdown ends the spinning quietly, and so does an error
    raised because the context was shut down (a SIGINT while the node was being built).

    :param factory: builds the node.
    :param spin: spins it until it should stop, shutting its executors down before it returns.
    :returns: 1 when the node says it ``failed`` (e.g. its servo loop ended with an error),
        else 0.
    """
    node = None
    try:
        node = factory()
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: B902 - re-raised unless it is a stop that came half-way
        if rclpy.ok():
            raise
        # rclpy's own signal handler (the sequencer keeps it) shut the context down while the
        # node or its executors were being built ("the given context is not valid"): a stop
        # asked for during start-up, not a failure
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 1 if getattr(node, 'failed', False) else 0


def spin_node(factory: Callable[[], Node], args: Optional[list] = None) -> int:
    """
    Run one node the Jazzy way: init, build, spin, and always clean up.

    SIGINT and SIGTERM stop the spinning first; only then are the executor, the node and the
    context shut down, in that order. (With rclpy's own signal handler the context shuts down
    while a callback may still publish, which raises "publisher's context is invalid".)

    :param factory: builds the node (after ``rclpy.init``).
    :param args: command-line arguments (``sys.argv`` when None).
    :returns: process exit code (0; 1 when the node failed, see :func:`run_node`).
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        if stop_flag.STOP:  # asked to stop during start-up
            rclpy.try_shutdown()
            return 0
        return run_node(factory, spin_events)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)

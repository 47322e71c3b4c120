"""
The nodes' console-script entry points: quiet on Ctrl-C from their first line.

A node module imports rclpy, numpy and scipy before its ``main`` can install a signal handler
(seconds on a loaded machine); a Ctrl-C in that time would print a KeyboardInterrupt traceback
from every node, or break an extension's initialisation half-way. These functions install a
handler that only records the stop (:mod:`.stop_flag`), then import the node: a stop during
start-up ends the process quietly with exit code 0 as soon as the imports are done, as it would
once running.
"""

import importlib
import signal

from friction_drive_axis.nodes import stop_flag


def _run(module: str) -> int:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, stop_flag.request)
    main = importlib.import_module(module).main
    return 0 if stop_flag.STOP else main()


def driver() -> int:
    """Run the ``axis_driver`` node."""
    return _run('friction_drive_axis.nodes.driver.node')


def controller() -> int:
    """Run the ``axis_controller`` node."""
    return _run('friction_drive_axis.nodes.controller.node')


def step_sequencer() -> int:
    """Run the ``step_sequencer`` node."""
    return _run('friction_drive_axis.nodes.sequencer.node')


def recorder() -> int:
    """Run the ``mcap_recorder`` node."""
    return _run('friction_drive_axis.nodes.recorder.node')


def axis_container() -> int:
    """Run driver, controller and step sequencer in one process (``axis_container``)."""
    return _run('friction_drive_axis.nodes.container')

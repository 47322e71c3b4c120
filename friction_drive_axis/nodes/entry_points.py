"""
The nodes' console-script entry points: quiet on Ctrl-C from their first line.

A node module imports rclpy, numpy and scipy before its ``main`` can install a signal handler
(seconds on a loaded machine); a Ctrl-C in that time would print a KeyboardInterrupt traceback
from every node. These functions install a handler first, then import the node: SIGINT or
SIGTERM during start-up ends the process quietly with exit code 0, as it would once running.
"""

import importlib
import signal
from typing import NoReturn


def _quiet_exit(signum: int, frame: object) -> NoReturn:
    """End the process quietly (SystemExit prints nothing)."""
    raise SystemExit(0)


def _run(module: str) -> int:
    # until the node's main installs its own handlers (after rclpy.init), a stop is quiet
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _quiet_exit)
    return importlib.import_module(module).main()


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

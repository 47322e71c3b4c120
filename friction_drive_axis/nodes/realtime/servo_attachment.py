"""
What a node that runs per sample (driver, controller) holds of its servo loop.

In a process of its own the node starts a :class:`ServoProcess` and owns it; in the
``axis_container`` the container owns the one servo loop and attaches it to both nodes. Either
way the node reports the loop on ``/diagnostics`` and stops the process when the loop fails.
"""

import threading
from typing import Optional

from friction_drive_axis.nodes import stop_flag
from friction_drive_axis.nodes.realtime.servo_process import ServoProcess


class ServoAttachment:
    """A mixin of the node classes: the servo loop, its lock, and its failure."""

    def _init_servo_attachment(self, composed: bool) -> None:
        """
        Set up before anything else of the node.

        :param composed: in the ``axis_container`` (the container runs the servo loop).
        """
        #: serialises the servo path and every executor callback that touches the loop
        self._lock = threading.Lock()
        self.composed = composed
        #: the servo loop that runs this node's servo part (its own, or the container's)
        self.servo: Optional[ServoProcess] = None
        self._own_servo = False
        self.failed = False

    def attach_servo(self, servo: ServoProcess, own: bool = False) -> None:
        """Report ``servo`` (the container's, or this node's own) with the diagnostics."""
        self.servo = servo
        self._own_servo = own

    def servo_failed(self, err: BaseException) -> None:
        """Stop the process: the servo loop ended with ``err`` (called from the servo thread)."""
        self.failed = True
        self.get_logger().fatal(f'the servo loop failed, stopping: {err!r}')
        stop_flag.request()

    def _stop_own_servo(self) -> None:
        """Stop the servo loop if this node started it (the container stops its own)."""
        if self._own_servo and self.servo is not None:
            self.servo.stop()

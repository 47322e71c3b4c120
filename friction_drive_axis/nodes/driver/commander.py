"""
One commander per enable period, ROS-free: the enable token and the check of a command's.

rclpy hands a subscriber no identity of the publisher of a message, so the loop makes it
explicit: at each enable the driver draws a new random token and sends it with every state
(joint_states, entry ``LOOP_STATUS``); the controller echoes the token of the state it answers
(joint_command, same entry). The driver takes only commands that carry the current token: a
second publisher on joint_command that copies the stamps - or the controller of an earlier
enable period, or of a driver that restarted - can neither move the axis nor feed the
watchdog. The node also reports a second publisher on joint_command as an ERROR.
"""

import math
import secrets
from typing import Callable, Optional, Tuple

from friction_drive_axis.cdr import JointStateData
from friction_drive_axis.errors import AxisError

#: the largest token: every integer up to 2**52 is exact in a float64
TOKEN_MAX = 2 ** 52


def new_token() -> int:
    """Return a fresh enable token, 1 .. :data:`TOKEN_MAX` (0 means: disabled)."""
    return 1 + secrets.randbelow(TOKEN_MAX)


def carries(token: int, echoed: float) -> bool:
    """Tell whether a command's echoed token (a float64 on the wire) is ``token``."""
    return token != 0 and math.isfinite(echoed) and echoed == float(token)


def read_command(decode: Callable[[bytes], JointStateData], data: bytes
                 ) -> Optional[Tuple[int, float, float]]:
    """
    Return ``(stamp_ns, force_n, echoed token)`` of a serialised joint_command (None: bad).

    A command without the ``LOOP_STATUS`` entry echoes no token (0).
    """
    try:
        msg = decode(data)
    except AxisError:
        return None
    if not msg.effort:
        return None
    return msg.stamp_ns, msg.effort[0], msg.effort[1] if len(msg.effort) > 1 else 0.0

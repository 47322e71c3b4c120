"""
Conversions between the axis messages and plain numbers (SI units, integer nanoseconds).

Stamps are integer nanoseconds everywhere in the package: lockstep tick k is stamped exactly
``k * period_ns``, and these helpers never round through a float. The builders return message
objects that the nodes reuse from tick to tick (rclpy serialises on ``publish``), which keeps
the per-tick cost low.
"""

import math
from typing import Optional, Sequence, Tuple

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from friction_drive_axis.errors import CommandRejectedError
from friction_drive_axis.interface import CONTROLLER_STATE_FIELDS
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp: Time) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def set_stamp(stamp: Time, t_ns: int) -> Time:
    """Write integer nanoseconds ``t_ns`` into ``stamp`` (in place) and return it."""
    sec, nanosec = divmod(t_ns, NS_PER_S)
    stamp.sec = sec
    stamp.nanosec = nanosec
    return stamp


def ns_to_stamp(t_ns: int) -> Time:
    """Return a new ``builtin_interfaces/Time`` for integer nanoseconds."""
    return set_stamp(Time(), t_ns)


# -- joint_states ---------------------------------------------------------------------------------
def joint_state(joint_name: str) -> JointState:
    """Return a JointState for one joint, to be filled by :func:`fill_joint_state`."""
    msg = JointState()
    msg.name = [joint_name]
    return msg


def fill_joint_state(msg: JointState, t_ns: int, position_m: float, velocity_m_s: float,
                     effort_n: float) -> JointState:
    """Set stamp, position [m], velocity [m/s] and effort (applied force) [N] of one joint."""
    set_stamp(msg.header.stamp, t_ns)
    msg.position = [position_m]
    msg.velocity = [velocity_m_s]
    msg.effort = [effort_n]
    return msg


def read_joint_state(msg: JointState) -> Tuple[int, float]:
    """
    Return ``(stamp_ns, position_m)`` of a joint_states sample.

    :raises CommandRejectedError: when the message carries no position.
    """
    if not msg.position:
        raise CommandRejectedError('joint_states sample without a position')
    return stamp_to_ns(msg.header.stamp), msg.position[0]


# -- joint_command --------------------------------------------------------------------------------
def joint_command(joint_name: str) -> JointState:
    """Return a JointState for a force command, to be filled by :func:`fill_command`."""
    return joint_state(joint_name)


def fill_command(msg: JointState, t_ns: int, force_n: float) -> JointState:
    """Set the stamp (of the sample answered) and the force command [N] (effort)."""
    set_stamp(msg.header.stamp, t_ns)
    msg.effort = [force_n]
    return msg


def read_command(msg: JointState) -> Tuple[int, float]:
    """
    Return ``(stamp_ns, force_n)`` of a joint_command.

    :raises CommandRejectedError: when the message carries no effort.
    """
    if not msg.effort:
        raise CommandRejectedError('joint_command without an effort')
    return stamp_to_ns(msg.header.stamp), msg.effort[0]


# -- setpoint -------------------------------------------------------------------------------------
def setpoint(t_ns: int, target_m: float, joint_name: str = '') -> JointState:
    """
    Return a set-point message: ``target_m`` takes effect at ``t_ns``.

    :param t_ns: effective time [ns] (lockstep: sim time from t = 0; realtime: the node clock).
    :param target_m: absolute target position [m].
    :param joint_name: joint the target is for (informative; the controller has one joint).
    """
    msg = JointState()
    set_stamp(msg.header.stamp, t_ns)
    msg.name = [joint_name] if joint_name else []
    msg.position = [float(target_m)]
    return msg


def read_setpoint(msg: JointState) -> Tuple[int, float]:
    """
    Return ``(effective_ns, target_m)`` of a set-point.

    :raises CommandRejectedError: no position or a non-finite target.
    """
    if not msg.position:
        raise CommandRejectedError('setpoint without a position')
    target = msg.position[0]
    if not math.isfinite(target):
        raise CommandRejectedError(f'setpoint target must be finite, got {target!r}')
    return stamp_to_ns(msg.header.stamp), target


# -- controller_state -----------------------------------------------------------------------------
def controller_state() -> JointState:
    """Return a controller_state record (names = CONTROLLER_STATE_FIELDS)."""
    msg = JointState()
    msg.name = list(CONTROLLER_STATE_FIELDS)
    return msg


def fill_controller_state(msg: JointState, t_ns: int, values: Sequence[float]) -> JointState:
    """Set the stamp and the values (in CONTROLLER_STATE_FIELDS order) of a record."""
    set_stamp(msg.header.stamp, t_ns)
    msg.position = list(values)
    return msg


# -- /clock ---------------------------------------------------------------------------------------
def clock(t_ns: int, msg: Optional[Clock] = None) -> Clock:
    """Return (or fill) a ``rosgraph_msgs/Clock`` at ``t_ns``."""
    msg = Clock() if msg is None else msg
    set_stamp(msg.clock, t_ns)
    return msg


# -- /diagnostics ---------------------------------------------------------------------------------
LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
          'error': DiagnosticStatus.ERROR, 'stale': DiagnosticStatus.STALE}


def diagnostic_array(t_ns: int, name: str, hardware_id: str, level: str, message: str,
                     values: Sequence[Tuple[str, str]]) -> DiagnosticArray:
    """
    Return a DiagnosticArray holding one status.

    :param level: ``'ok'``, ``'warn'``, ``'error'`` or ``'stale'``.
    :param values: ``(key, value)`` pairs; values are strings (floats written with ``repr``).
    """
    status = DiagnosticStatus(level=LEVELS[level], name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values])
    array = DiagnosticArray(status=[status])
    set_stamp(array.header.stamp, t_ns)
    return array


def diagnostic_values(status: DiagnosticStatus) -> dict:
    """Return the key/values of a DiagnosticStatus as a dict of strings."""
    return {kv.key: kv.value for kv in status.values}

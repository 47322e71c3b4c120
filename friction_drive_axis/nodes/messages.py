"""
The messages the nodes build with rclpy's classes: set-points, diagnostics, stamps.

Stamps are integer nanoseconds everywhere in the package: lockstep tick k is stamped exactly
``k * period_ns``, and these helpers never round through a float. The per-tick topics do not go
through here: they are serialized by :mod:`friction_drive_axis.cdr`.
"""

import math
from typing import Sequence, Tuple

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from friction_drive_axis.errors import CommandRejectedError
from friction_drive_axis.timebase import NS_PER_S
from sensor_msgs.msg import JointState


def stamp_to_ns(stamp: Time) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def set_stamp(stamp: Time, t_ns: int) -> Time:
    """Write integer nanoseconds ``t_ns`` into ``stamp`` (in place) and return it."""
    sec, nanosec = divmod(t_ns, NS_PER_S)
    stamp.sec = sec
    stamp.nanosec = nanosec
    return stamp


# -- setpoint -------------------------------------------------------------------------------------
def setpoint(t_ns: int, target_m: float, joint_name: str = '', max_velocity_m_s: float = 0.0,
             max_acceleration_m_s2: float = 0.0) -> JointState:
    """
    Return a set-point message: ``target_m`` takes effect at ``t_ns``.

    :param t_ns: effective time [ns] (lockstep: sim time from t = 0; realtime: the node clock).
    :param target_m: absolute target position [m].
    :param joint_name: joint the target is for (informative; the controller has one joint).
    :param max_velocity_m_s: with ``max_acceleration_m_s2``, the profile of the move toward the
        target (``velocity[0]`` and ``effort[0]`` of the message; JointState has no acceleration
        field); both 0: a step (the fields are left empty).
    """
    msg = JointState()
    set_stamp(msg.header.stamp, t_ns)
    msg.name = [joint_name] if joint_name else []
    msg.position = [float(target_m)]
    if max_velocity_m_s or max_acceleration_m_s2:
        msg.velocity = [float(max_velocity_m_s)]
        msg.effort = [float(max_acceleration_m_s2)]
    return msg


def read_setpoint(msg: JointState) -> Tuple[int, float, float, float]:
    """
    Return ``(effective_ns, target_m, max_velocity_m_s, max_acceleration_m_s2)`` of a set-point.

    :raises CommandRejectedError: no position, a non-finite target, or move limits that are
        not finite and >= 0.
    """
    if not msg.position:
        raise CommandRejectedError('setpoint without a position')
    target = msg.position[0]
    if not math.isfinite(target):
        raise CommandRejectedError(f'setpoint target must be finite, got {target!r}')
    v = msg.velocity[0] if len(msg.velocity) else 0.0
    a = msg.effort[0] if len(msg.effort) else 0.0
    for name, value in (('velocity', v), ('acceleration (effort)', a)):
        if not (math.isfinite(value) and value >= 0.0):
            raise CommandRejectedError(f'setpoint {name} limit must be finite and >= 0, got '
                                       f'{value!r}')
    return stamp_to_ns(msg.header.stamp), target, float(v), float(a)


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

"""
Subscriptions that no executor waits on: the servo thread takes their samples itself.

A subscription made with ``node.create_subscription`` belongs to the node's executor, which
wakes (and runs a callback) for every sample. The servo path does without: the driver takes
every command that arrived at each deadline, non-blocking, and a controller in its own process
blocks in a wait set on joint_states alone. Both use rclpy's own entities the way rclpy builds
them (``Node.create_subscription`` and ``rclpy.wait_for_message`` do exactly this): the rcl
subscription handle, ``take_message`` with ``raw=True``, and a wait set with a guard condition to
stop. This module is the only place that touches rclpy's implementation module.
"""

from typing import Any, Optional, Tuple

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type

#: how long one wait in :meth:`SampleWait.wait` blocks at most [ns]
WAIT_SLICE_NS = 200_000_000


class TakeOnlySubscription:
    """
    A raw subscription that the servo thread takes from (no executor, no callback).

    :param node: the node it belongs to (its name resolution and graph).
    :param msg_type: the message type (samples are taken serialised).
    :param topic: topic name, relative names resolve in the node's namespace.
    :param qos: the QoS profile.
    """

    def __init__(self, node: Node, msg_type: Any, topic: str, qos: QoSProfile) -> None:
        check_is_valid_msg_type(msg_type)
        self.msg_type = msg_type
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, msg_type, topic,
                                              qos.get_c_qos_profile())

    def take(self) -> Optional[Tuple[bytes, dict]]:
        """Return the oldest sample not taken yet, ``(serialised, info)``, or None."""
        return self.handle.take_message(self.msg_type, True)

    def get_publisher_count(self) -> int:
        """Return the number of matched publishers."""
        return self.handle.get_publisher_count()

    def destroy(self) -> None:
        """Destroy the subscription (before its node)."""
        self.handle.destroy_when_not_in_use()


class SampleWait:
    """
    Block until a :class:`TakeOnlySubscription` has a sample, or :meth:`wake` is called.

    :param node: the node (its context).
    :param subscription: the subscription to wait on.
    """

    def __init__(self, node: Node, subscription: TakeOnlySubscription) -> None:
        context = node.context.handle
        self._subscription = subscription.handle
        self._guard = _rclpy.GuardCondition(context)
        self._wait_set = _rclpy.WaitSet(1, 1, 0, 0, 0, 0, context)

    def wait(self, timeout_ns: int = WAIT_SLICE_NS) -> None:
        """Wait for a sample (or a wake-up, or the timeout)."""
        ws = self._wait_set
        ws.clear_entities()
        ws.add_subscription(self._subscription)
        ws.add_guard_condition(self._guard)
        ws.wait(timeout_ns)

    def wake(self) -> None:
        """Make a blocked :meth:`wait` return."""
        self._guard.trigger_guard_condition()

    def destroy(self) -> None:
        """Destroy the guard condition and the wait set."""
        self._guard.destroy_when_not_in_use()
        self._wait_set.destroy_when_not_in_use()

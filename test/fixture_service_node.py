"""
Minimal node process used only to prove the test harness (test_ros_harness.py).

Node ``fixture``: a ``std_srvs/Trigger`` service ``~/report`` that answers with the ``answer``
parameter, and a ``std_msgs/String`` topic ``~/chatter`` that publishes it every ``period_s``.
``--ignore-sigint`` (before ``--ros-args``) makes it ignore SIGINT, to exercise the SIGKILL path.
"""

import signal
import sys

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from std_msgs.msg import String
from std_srvs.srv import Trigger


class FixtureNode(Node):
    """Answer ``report`` with the ``answer`` parameter and publish it on ``chatter``."""

    def __init__(self) -> None:
        super().__init__('fixture')
        self.declare_parameter('answer', 'unset', ParameterDescriptor(
            description='Text returned by the report service and published on chatter.'))
        self.declare_parameter('gain', 1.0, ParameterDescriptor(
            description='A float parameter, to see SetParameters reject other types.',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=10.0)]))
        self.declare_parameter('period_s', 0.05, ParameterDescriptor(
            description='Publishing period of chatter [s].', read_only=True,
            floating_point_range=[FloatingPointRange(from_value=0.001, to_value=10.0)]))
        self._publisher = self.create_publisher(String, '~/chatter', 10)
        self.create_service(Trigger, '~/report', self._on_report)
        self.create_timer(self.get_parameter('period_s').value, self._on_timer)

    def _answer(self) -> str:
        return self.get_parameter('answer').value

    def _on_report(self, request: Trigger.Request, response: Trigger.Response):
        response.success = True
        response.message = self._answer()
        return response

    def _on_timer(self) -> None:
        self._publisher.publish(String(data=self._answer()))


def main(args=None) -> int:
    """Run the fixture node until SIGINT (or until killed, with ``--ignore-sigint``)."""
    args = sys.argv if args is None else args
    ignore_sigint = '--ignore-sigint' in remove_ros_args(args)
    options = SignalHandlerOptions.NO if ignore_sigint else SignalHandlerOptions.ALL
    rclpy.init(args=args, signal_handler_options=options)
    if ignore_sigint:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    node = FixtureNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())

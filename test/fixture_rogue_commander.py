"""
A rogue commander: answers every joint_states sample with a constant force, stamp copied.

For test_node_commander.py (issue 13 finding 4). It sends no enable token, as any second
publisher on joint_command that copies the stamps would. A process of its own that waits for
each sample the way the controller's servo path does (no executor callback), so it answers at
once even when the test process is slow on a loaded host.

Usage: ``python fixture_rogue_commander.py FORCE_N --ros-args -r __ns:=/axis``; runs until
SIGINT/SIGTERM.
"""

import signal
import sys

from friction_drive_axis import cdr
from friction_drive_axis.nodes.qos import LOOP_QOS
from friction_drive_axis.nodes.realtime.take_only import SampleWait, TakeOnlySubscription
import rclpy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState


def main() -> int:
    """Answer joint_states with ``argv[1]`` newtons until SIGINT/SIGTERM."""
    force_n = float(remove_ros_args(sys.argv)[1])
    rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('rogue_commander')
    states = TakeOnlySubscription(node, JointState, 'joint_states', LOOP_QOS)
    waiter = SampleWait(node, states)
    pub = node.create_publisher(JointState, 'joint_command', LOOP_QOS)
    codec = cdr.JointStateEncoder(['axis'])
    running = [True]

    def stop(*_args) -> None:
        running[0] = False
        waiter.wake()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    while running[0]:
        waiter.wait()
        got = states.take()
        while got is not None:
            stamp_ns, _ = cdr.decode_first(got[0], 0)
            pub.publish(codec.encode(stamp_ns, (), (), (force_n,)))
            got = states.take()
    waiter.destroy()
    states.destroy()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())

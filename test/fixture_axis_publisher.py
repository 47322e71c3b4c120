"""
A stand-in for the axis nodes: exact tick stamps at a paced rate.

It publishes joint_states (and optionally the other per-tick topics) stamped ``k * period``,
for the recorder's tests and bench.

Usage: ``python fixture_axis_publisher.py --rate 2000 --count 4000 [--all-topics]
[--wait-subscribers 1] [--ros-args ...]``. It waits until joint_states has the given number
of subscribers, publishes ``count`` ticks (0 = until SIGINT), prints ``published N`` and stays
alive until SIGINT (so the subscribers' counts can be compared with N).
"""

import argparse
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState

LOOP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def main() -> int:
    """Publish the ticks; return 0."""
    parser = argparse.ArgumentParser()
    parser.add_argument('--rate', type=float, default=2000.0)
    parser.add_argument('--count', type=int, default=0)
    parser.add_argument('--all-topics', action='store_true')
    parser.add_argument('--wait-subscribers', type=int, default=1)
    args = parser.parse_args(remove_ros_args(sys.argv)[1:])
    rclpy.init()
    node = rclpy.create_node('axis_driver')
    try:
        states = node.create_publisher(JointState, 'joint_states', LOOP_QOS)
        extra = []
        if args.all_topics:
            extra = [node.create_publisher(JointState, 'joint_command', LOOP_QOS),
                     node.create_publisher(JointState, 'controller_state', LOOP_QOS)]
        diag = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        while states.get_subscription_count() < args.wait_subscribers and rclpy.ok():
            time.sleep(0.01)
        time.sleep(0.2)  # let the subscriber's matching settle on its side too
        period_ns = round(1e9 / args.rate)
        msg = JointState(name=['axis'])
        command = JointState(name=['axis'])
        record = JointState(name=['target_m', 'position_m', 'imc_estimate_n'])
        print(f'publishing at {args.rate:g} Hz', flush=True)
        start = time.monotonic()
        k = 0
        while rclpy.ok() and (args.count == 0 or k < args.count):
            due = start + k / args.rate
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            sec, nanosec = divmod(k * period_ns, 1_000_000_000)
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
            msg.position = [1e-9 * math.sin(k * 1e-3)]
            msg.velocity = [0.0]
            msg.effort = [0.1]
            states.publish(msg)
            if extra:
                command.header.stamp = msg.header.stamp
                command.effort = [0.2]
                extra[0].publish(command)
                record.header.stamp = msg.header.stamp
                record.position = [0.0, msg.position[0], 0.05]
                extra[1].publish(record)
            if k % round(args.rate) == 0:
                status = DiagnosticStatus(name='fixture', values=[KeyValue(key='k',
                                                                           value=str(k))])
                array = DiagnosticArray(status=[status])
                array.header.stamp = msg.header.stamp
                diag.publish(array)
            k += 1
        print(f'published {k} in {time.monotonic() - start:.3f} s', flush=True)
        while rclpy.ok():
            time.sleep(0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())

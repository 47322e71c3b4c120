"""
The ``axis_container``: driver, controller and step sequencer as separate nodes in one process.

The ROS 2 component-container pattern for rclpy: the same node classes, names, topics,
services and parameters as in separate processes (``--ros-args --params-file FILE -r
__ns:=/axis`` apply to every node in the process), built in one process by one small node of
its own, ``axis_container`` (its parameters: ``sequencer``, ``realtime.*``). The nodes still
talk through the middleware only - joint_states, joint_command, setpoint, enabled - never by a
direct call, so a recorder in another process sees every topic as before; what goes is the
wake-up of another process in the servo path.

* **lockstep**: driver and controller on one EventsExecutor thread (this one): each state is
  answered within the process; the run equals the separate processes and ``simulate`` bit for
  bit, several times faster.
* **realtime**: one servo thread at absolute deadlines runs, per cycle, the driver's cycle
  (take the command, read, publish the state, write) and then the controller's poll (take that
  state, compute, publish the command), so every command acts exactly one period after its
  state (``command_delay_samples: -1`` resolves to 1 here; the container sets it on both nodes).
  The container's ``realtime.*`` are the process's scheduling; the nodes' own are not applied.
  Services, parameters, timers and diagnostics of both nodes stay on the executor thread.

The step sequencer keeps its own threads (its joint_states feed on a second EventsExecutor,
its services on a MultiThreadedExecutor), as in its own process.
"""

import signal
import sys
import time
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from friction_drive_axis.core.config.realtime import ContainerConfig
from friction_drive_axis.errors import BackendError
from friction_drive_axis.interface import CONTAINER_NODE, DIAGNOSTICS
from friction_drive_axis.nodes import messages, stop_flag
from friction_drive_axis.nodes.controller.node import AxisControllerNode
from friction_drive_axis.nodes.driver.node import AxisDriverNode
from friction_drive_axis.nodes.parameters import NodeConfig, refuse_shared_changes
from friction_drive_axis.nodes.qos import DIAGNOSTICS_QOS
from friction_drive_axis.nodes.realtime.deadlines import Deadlines
from friction_drive_axis.nodes.realtime.servo_process import ServoProcess
from friction_drive_axis.nodes.sequencer.node import spin_services, StepSequencerNode
from friction_drive_axis.nodes.spin import make_executor, request_stop, spin_executor
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

#: the command delay of the composed loop: the controller answers within the driver's cycle
COMPOSED_COMMAND_DELAY = 1
#: period of the container's /diagnostics [s]
DIAGNOSTICS_PERIOD_S = 1.0


class AxisContainerNode(Node):
    """The container's own node: its parameters and a /diagnostics status of the process."""

    def __init__(self, **kwargs) -> None:
        super().__init__(CONTAINER_NODE, **kwargs)
        self.params = NodeConfig(self, ContainerConfig)
        self.add_on_set_parameters_callback(refuse_shared_changes)
        self.add_on_set_parameters_callback(self._refuse_all)
        self.shared = self.params.shared
        self.config: ContainerConfig = self.params.section
        self.hosted: List[str] = []
        self.servo: Optional[ServoProcess] = None
        self.failed = False
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=self._steady)

    @staticmethod
    def _refuse_all(params: List[Parameter]) -> SetParametersResult:
        own = [p.name for p in params if p.name == 'sequencer' or p.name.startswith('realtime.')]
        if own:
            return SetParametersResult(successful=False, reason=f'{", ".join(own)}: fixed at '
                                       'start-up; restart the container to change it')
        return SetParametersResult(successful=True)

    def node_overrides(self) -> List[Parameter]:
        """Return the parameter overrides the hosted driver and controller get."""
        if self.shared.command_delay_samples > 0:
            return []
        return [Parameter('command_delay_samples', Parameter.Type.INTEGER,
                          COMPOSED_COMMAND_DELAY)]

    def start_servo(self, driver: AxisDriverNode, controller: AxisControllerNode) -> None:
        """Run the driver's cycle and then the controller's poll on one servo thread."""
        deadlines = Deadlines(self.shared.period_ns)
        log = self.get_logger()
        parts = [('driver', driver.servo_cycle), ('controller', controller.servo_poll)]
        servo = ServoProcess(self.config.realtime, deadlines.wait, parts, log.info, log.warning,
                             self._servo_failed, deadlines=deadlines)
        if self.config.realtime.gc == 'freeze':
            self.create_timer(self.config.realtime.gc_period_s, servo.collect_garbage,
                              clock=self._steady)
        self.servo = servo
        driver.attach_servo(servo)
        controller.attach_servo(servo)
        servo.start()

    def _servo_failed(self, err: BaseException) -> None:
        self.failed = True
        self.get_logger().fatal(f'the servo loop failed, stopping: {err!r}')
        stop_flag.request()

    def _publish_diagnostics(self) -> None:
        values = [('nodes', ' '.join(self.hosted)), ('clock_mode', self.shared.clock_mode)]
        if self.servo is not None:
            values += self.servo.diagnostic_values()
        failed = self.servo is not None and self.servo.failed
        self._diag_pub.publish(messages.diagnostic_array(
            time.time_ns(), self.get_fully_qualified_name(), 'axis_container',
            'error' if failed else 'ok', 'servo loop failed' if failed else 'running', values))


def run_container() -> int:
    """Build the nodes, spin until a stop, and always clean up; return the exit code."""
    container = driver = controller = sequencer = None
    executor = make_executor()
    services = None
    service_thread = None
    failed: List[bool] = []
    try:
        container = AxisContainerNode()
        overrides = container.node_overrides()
        controller = AxisControllerNode(composed=True, parameter_overrides=overrides)
        driver = AxisDriverNode(composed=True, parameter_overrides=overrides)
        nodes: List[Node] = [container, controller, driver]
        if container.config.sequencer:
            sequencer = StepSequencerNode()
            services, service_thread = spin_services(sequencer, failed)
            nodes.append(sequencer.feed)
        for node in nodes:
            executor.add_node(node)
        container.hosted = [n.get_name() for n in (driver, controller, sequencer) if n]
        container.get_logger().info(
            f'{", ".join(container.hosted)} in one process, {container.shared.clock_mode}'
            + ('' if container.shared.clock_mode == 'lockstep' else
               f', every command played out {driver.shared.command_delay} period after its state'))
        if container.shared.clock_mode != 'lockstep':
            container.start_servo(driver, controller)
        spin_executor(executor)
    except KeyboardInterrupt:
        pass
    finally:
        if container is not None and container.servo is not None:
            container.servo.stop()
        executor.shutdown()
        if services is not None:
            services.shutdown(timeout_sec=2.0)
            service_thread.join(timeout=2.0)
        for node in (sequencer, driver, controller, container):
            if node is not None:
                node.destroy_node()
        rclpy.try_shutdown()
    bad = failed or any(getattr(n, 'failed', False) for n in (container, driver, controller) if n)
    return 1 if bad else 0


def main(args=None) -> int:
    """Run the container until SIGINT/SIGTERM (1: a backend or the servo loop failed)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        if stop_flag.STOP:
            rclpy.try_shutdown()
            return 0
        return run_container()
    except BackendError as err:
        print(f'{CONTAINER_NODE}: the backend of the driver did not start: {err}',
              file=sys.stderr)
        return 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == '__main__':
    sys.exit(main())

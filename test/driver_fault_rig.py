"""
A running lockstep driver + controller holding position, into which faults are injected.

Shared by the node-level fault tests of the CANopen and the DBC (CAN) backends: the faults go
into the running driver through its ``sim.fault`` parameter, as ``ros2 param set
/axis/axis_driver sim.fault '...'`` would; :meth:`FaultRig.expect_fault` checks the safe ending
(the fault latched with its reason on ``/diagnostics``, ``enabled`` false, every later state's
effort exactly zero) and :meth:`FaultRig.recover` the way back (``~/reset_fault`` +
``~/enable``).
"""

import time

from friction_drive_axis import cdr
from friction_drive_axis.core.config.axis import AxisConfig
import node_helpers as nh
from sensor_msgs.msg import JointState

DRIVER = f'{nh.NS}/axis_driver'


class FaultRig:
    """
    A lockstep driver + controller holding position, watched by a client.

    :param graph: the test's ROS graph.
    :param config: the whole configuration (lockstep, started enabled).
    :param params_name: the parameters file written into the graph's work folder.
    """

    def __init__(self, graph, config: AxisConfig, params_name: str) -> None:
        params = nh.write_config(config, graph.work_dir / params_name)
        self.period_ns = config.shared.period_ns
        self.graph = graph
        self.client = graph.client()
        self.diagnostics = nh.Diagnostics(self.client)
        self.enabled = nh.subscribe_enabled(self.client)
        self.states = nh.Recorder(self.client, JointState, f'{nh.NS}/joint_states')
        self.controller = graph.spawn('controller', params, namespace=nh.NS)
        self.driver = graph.spawn('driver', params, namespace=nh.NS)
        self.wait_running()

    def log(self) -> str:
        return self.graph.output(self.driver)[-3000:]

    def wait_running(self) -> None:
        """Wait until enabled and 200 more states came (in lockstep each one was answered)."""
        assert self.client.spin_until(lambda: self.enabled and self.enabled[-1], 60.0), \
            self.log()
        start = len(self.states)
        assert self.client.spin_until(lambda: len(self.states) > start + 200, 30.0), self.log()

    def efforts(self, start: int, from_ns: int = 0):
        """Return the effort of the states received from index ``start``, stamped >= from_ns."""
        out = []
        for _, data in self.states.raw[start:]:
            stamp_ns, effort = cdr.decode_first(data, 2)
            if stamp_ns >= from_ns:
                out.append(effort)
        return out

    def set_fault(self, fault: str):
        """Set ``sim.fault``; return the SetParametersResult."""
        return self.client.set_parameters(DRIVER, {'sim.fault': fault})[0]

    def inject(self, fault: str) -> None:
        result = self.set_fault(fault)
        assert result.successful, result.reason

    def expect_fault(self, fault: str, prefix: str):
        """Inject ``fault``; wait for the latched fault; check the output stays zero."""
        since = time.monotonic()
        self.inject(fault)
        status = self.diagnostics.wait(DRIVER, lambda v: v['fault'].startswith(prefix), 15.0,
                                       since)
        assert status['_message'].startswith('fault latched: ' + prefix)
        assert self.client.spin_until(lambda: self.enabled[-1] is False, 5.0), self.log()
        self.inject('')   # heal the simulated device; the axis fault stays latched
        # the states of ticks after the one the fault was reported at (stamps: k T)
        from_ns = int(status['ticks']) * self.period_ns
        start = len(self.states)
        assert self.client.spin_until(lambda: len(self.efforts(start, from_ns)) > 50, 20.0), \
            self.log()
        assert all(e == 0.0 for e in self.efforts(start, from_ns)), \
            f'output not zero after {fault}'
        return status

    def recover(self) -> None:
        reply = nh.trigger(self.client, f'{DRIVER}/reset_fault')
        assert reply.success, reply.message
        reply = nh.set_bool(self.client, f'{DRIVER}/enable', True)
        assert reply.success, reply.message
        self.wait_running()

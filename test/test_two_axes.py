"""
Two axes side by side under different namespaces (realtime): no crosstalk.

Each axis has its own seed and target. Crosstalk would show as commands a driver never asked
for (their stamps match none of its states: ``unmatched_commands``), a second publisher on a
loop topic, or an axis settling at the other one's target (they are 5 um apart).

Isolation is under test here, not control quality: realtime control needs the host to answer
each state within a period, and four loop processes at 2 kHz share this 2-core VM with other
suites, where commands often act 2-4 samples late. So the PID runs alone (its margin survives a
few samples of delay, the IMC's does not: README, defaults per mode) and the tolerance is
sub-micrometre.
"""

import time

import node_helpers as nh
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

AXES = {'/axis_a': (2, 3e-6), '/axis_b': (3, -2e-6)}  # namespace: (seed, target)


def test_two_namespaced_axes_run_side_by_side_without_crosstalk(ros_graph):
    client = ros_graph.client()
    diagnostics = nh.Diagnostics(client)
    for ns, (seed, _) in AXES.items():
        config = nh.axis_config({'shared.clock_mode': 'realtime', 'driver.start_enabled': True,
                                 # a process on a loaded CI host can stall for 0.3-0.8 s;
                                 # the watchdog is not what is tested here
                                 'driver.watchdog_timeout_s': 2.0,
                                 # PID alone (CONTROLLER_MODES['pid'])
                                 'controller.imc.enabled': False,
                                 'controller.friction.feedforward': False,
                                 'controller.friction.integral_gain_n_per_m_s': 0.0,
                                 'controller.dac_noise_shaping': False,
                                 'driver.plant.seed': seed})
        params = nh.write_config(config, ros_graph.work_dir / f'{ns[1:]}.yaml')
        ros_graph.spawn('controller', params, namespace=ns)
        ros_graph.spawn('driver', params, namespace=ns)
    for ns in AXES:
        diagnostics.wait(f'{ns}/axis_driver', lambda v: int(v['commands']) > 500, 40.0)
    publishers = []
    now_ns = client.node.get_clock().now().nanoseconds
    for ns, (_, target) in AXES.items():
        publishers.append(nh.publish_setpoints(client, f'{ns}/setpoint',
                                               [(now_ns + 2_000_000_000, target)]))
    for ns, (_, target) in AXES.items():
        diagnostics.wait(f'{ns}/axis_controller', lambda v: float(v['target_m']) == target,
                         20.0)
    nh.spin_for(client, 1.0)  # settle

    # one publisher per loop topic and namespace: the graph is what it should be
    for ns in AXES:
        for topic in ('joint_states', 'joint_command', 'controller_state', 'enabled'):
            assert client.node.count_publishers(f'{ns}/{topic}') == 1, (ns, topic)
    # each axis at its own target: the driver's last sample in three consecutive diagnostics
    # windows (from /diagnostics: no 2 kHz stream into this process, which would load the host
    # the four loop processes share;
    # windows; the median within 0.5 um: the targets are 5 um apart)
    for ns, (_, target) in AXES.items():
        errors = []
        for _ in range(3):
            values = diagnostics.wait(f'{ns}/axis_driver', lambda v: True, 5.0,
                                      since=time.monotonic())
            errors.append(float(values['position_m']) - target)
            # every command a driver got answered one of its own states
            assert values['fault'] == '' and values['unmatched_commands'] == '0', values
        assert abs(sorted(errors)[1]) < 0.5e-6, (ns, errors)
        assert int(values['commands']) > 1000

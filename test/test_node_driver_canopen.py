"""
The driver over the CANopen backend, at ROS level: bit for bit, and each drive fault injected.

The driver runs with ``backend: canopen`` from ``config/axis_canopen_sim.yaml``: the simulated
CiA 402 drive (started in-process by the driver) answers on python-can's ``virtual`` bus, every
command goes out as RPDO1 + SYNC and every sample comes back as TPDO1. The lockstep run must
equal the offline simulation (and so the ``sim`` backend run) to the last bit. The faults are
injected into the running driver through its ``sim.fault`` parameter, as
``ros2 param set /axis/axis_driver sim.fault 'emcy 0x2310'`` would: each one latches a fault
with its reason on ``/diagnostics`` (the drive's error code with it), the output goes off and
stays zero, and the driver recovers with ``~/reset_fault`` + ``~/enable``.
"""

import time

from driver_fault_rig import DRIVER, FaultRig
from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
from friction_drive_axis.nodes import messages
from friction_drive_axis.share import config_path
import node_helpers as nh
import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def canopen_config(overrides):
    """Return config/axis_canopen_sim.yaml with wall-clock guards for a loaded machine."""
    values = {'shared.clock_mode': 'lockstep', 'driver.start_enabled': True,
              'driver.watchdog_timeout_s': 2.0, 'controller.stale_timeout_s': 2.0}
    values.update(overrides)
    return with_overrides(load_params_file(config_path('axis_canopen_sim.yaml')), values)


def test_canopen_backend_lockstep_run_equals_simulation_bit_for_bit(ros_graph):
    config = canopen_config({'driver.start_subscribers': 2, 'driver.plant.seed': 11,
                             'shared.encoder.preset': '16nm'})
    assert config.driver.backend == 'canopen' and config.driver.canopen.simulated_drive
    plan = make_plan(step_sizes('reverse', 25e-9, 2), 0.25, start_s=0.05)
    run = nh.start_lockstep_run(ros_graph, config, plan, 'canopen_exact.yaml')
    sim, client = run.sim, run.client
    states, commands = run.recorders.values()
    stamps = {'states': set(), 'commands': set()}
    decoded = {'states': 0, 'commands': 0}

    def complete() -> bool:
        for key, rec in (('states', states), ('commands', commands)):
            new = rec.messages(decoded[key])
            decoded[key] += len(new)
            stamps[key].update(messages.stamp_to_ns(m.header.stamp) for m in new)
        return min(len(v) for v in stamps.values()) >= sim.ticks
    assert client.spin_until(complete, 90.0), (
        f'{len(stamps["states"])}/{len(stamps["commands"])} of {sim.ticks} samples\n'
        + ros_graph.output(run.driver)[-2000:] + ros_graph.output(run.controller)[-2000:])
    y, applied, command = run.tick_arrays()
    assert np.array_equal(y, sim.y_m), (f'position differs first at tick '
                                        f'{nh.first_difference(y, sim.y_m)}\n'
                                        + ros_graph.output(run.driver)[-3000:])
    assert np.array_equal(command, sim.command_n), (
        f'command differs first at tick {nh.first_difference(command, sim.command_n)}')
    assert applied[0] == 0.0 and np.array_equal(applied[1:], sim.applied_n[:-1])
    assert abs(np.mean(y[-200:]) - plan.steps[-1].target_m) < 5e-9   # the steps happened
    status = run.diagnostics.wait(
        DRIVER, lambda v: int(v.get('backend.canopen_drive_syncs', '0')) >= sim.ticks, 15.0)
    assert status['backend.backend'] == 'canopen'
    assert status['backend.canopen_drive'] == 'simulated'
    assert status['backend.canopen_state'] == 'operation enabled'
    assert status['backend.fault'] == '' and status['backend.canopen_error_code'] == '0x0000'
    assert status.get('backend.canopen_feedback_timeouts', '0') == '0'


def fault_rig(graph) -> FaultRig:
    """Return a lockstep driver (canopen) + controller holding position, fast heartbeat."""
    return FaultRig(graph, canopen_config({'driver.diagnostics_period_s': 0.1,
                                           'driver.canopen.heartbeat_ms': 50,
                                           'driver.canopen.heartbeat_timeout_s': 0.5,
                                           'driver.canopen.state_timeout_s': 0.2}),
                    'canopen_faults.yaml')


def test_drive_faults_injected_into_the_running_driver(ros_graph):
    rig = fault_rig(ros_graph)
    result = rig.set_fault('bogus 1')
    assert not result.successful and 'emcy CODE' in result.reason   # the drive's menu
    result = rig.set_fault('emcy 12')
    assert not result.successful and 'an integer in [0x1000, 0xffff]' in result.reason

    status = rig.expect_fault('emcy 0x2310', 'drive EMCY 0x2310')
    assert status['backend.canopen_error_code'] == '0x2310'
    assert '0x2310' in status['backend.canopen_last_emcy']
    rig.recover()

    status = rig.expect_fault('fault_bit 0x8611', 'drive fault 0x8611 (statusword 0x0218)')
    assert status['backend.canopen_error_code'] == '0x8611'
    rig.recover()

    status = rig.expect_fault('lost_sync 20', 'drive not answering SYNC')
    assert int(status['backend.canopen_feedback_timeouts']) >= 3
    rig.recover()

    status = rig.expect_fault('heartbeat_loss', 'drive heartbeat lost')
    assert status['backend.canopen_heartbeat_timeouts'] == '1'
    rig.recover()

    rig.inject('refuse_enable')
    assert nh.trigger(rig.client, f'{DRIVER}/estop').success
    assert rig.client.spin_until(lambda: rig.enabled[-1] is False, 5.0)
    assert nh.trigger(rig.client, f'{DRIVER}/reset_fault').success
    reply = nh.set_bool(rig.client, f'{DRIVER}/enable', True)
    assert not reply.success
    assert reply.message == ('refused: drive did not reach operation enabled: statusword '
                             '0x0233 (switched on)')
    status = rig.diagnostics.wait(DRIVER, lambda v: v['fault'].startswith(
        'enable refused: drive did not reach operation enabled'))
    assert status['backend.canopen_state'] != 'operation enabled'
    rig.inject('')
    rig.recover()
    assert rig.driver.poll() is None and 'Traceback' not in rig.graph.output(rig.driver)


def test_an_sdo_abort_at_start_up_stops_the_driver_with_one_sentence(ros_graph):
    config = canopen_config({'driver.sim.fault': 'sdo_abort 0x1A00:3 0x06040041'})
    params = nh.write_config(config, ros_graph.work_dir / 'canopen_abort.yaml')
    driver = ros_graph.spawn('driver', params, namespace=nh.NS)
    deadline = time.monotonic() + 60.0
    while driver.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    out = ros_graph.output(driver)
    assert driver.returncode == 1, out[-2000:]
    assert ('axis_driver: the backend did not start: drive refused PDO mapping: SDO abort '
            'Code 0x06040041') in out
    assert 'Traceback' not in out

"""
The driver over the CAN backend, at ROS level: the lockstep run equals ``simulate`` bit for bit.

The driver runs with ``backend: can`` from ``config/axis_can_sim.yaml``: the simulated I/O module
(started in-process by the driver) answers on python-can's ``virtual`` bus, every command and
sample goes through the DBC frames (cantools), and the run must equal the offline simulation,
and so the ``sim`` backend run of ``test_lockstep_exact.py``, to the last bit. Friction and
encoder noise on, fixed seed, set-points published the sequencer's way before the driver starts.
"""

from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
from friction_drive_axis.nodes import messages
from friction_drive_axis.share import config_path
import node_helpers as nh
import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_can_backend_lockstep_run_equals_simulation_bit_for_bit(ros_graph):
    config = with_overrides(load_params_file(config_path('axis_can_sim.yaml')), {
        'shared.clock_mode': 'lockstep', 'driver.start_enabled': True,
        'driver.start_subscribers': 2,  # the controller and this test see t = 0
        'driver.plant.seed': 11, 'shared.encoder.preset': '16nm',
        # wall-clock guards with room for a loaded machine: a scheduler hiccup must not trip
        # the watchdog or freeze the controller mid-run (neither is what this test is about)
        'driver.watchdog_timeout_s': 2.0, 'controller.stale_timeout_s': 2.0})
    assert config.driver.backend == 'can' and config.driver.can.simulated_device
    assert config.driver.plant.friction.model == 'dahl'
    plan = make_plan(step_sizes('reverse', 25e-9, 2), 0.25, start_s=0.05)
    run = nh.start_lockstep_run(ros_graph, config, plan, 'can_exact.yaml')
    sim, client, controller, driver = run.sim, run.client, run.controller, run.driver
    diagnostics = run.diagnostics
    states, commands = run.recorders.values()
    ticks = sim.ticks

    stamps = {'states': set(), 'commands': set()}
    decoded = {'states': 0, 'commands': 0}

    def complete() -> bool:
        # distinct stamps: a lockstep state waiting too long is published again (same stamp)
        for key, rec in (('states', states), ('commands', commands)):
            new = rec.messages(decoded[key])
            decoded[key] += len(new)
            stamps[key].update(messages.stamp_to_ns(m.header.stamp) for m in new)
        return min(len(v) for v in stamps.values()) >= ticks
    assert client.spin_until(complete, 60.0), (
        f'{len(stamps["states"])}/{len(stamps["commands"])} of {ticks} samples\n'
        + ros_graph.output(driver)[-2000:] + ros_graph.output(controller)[-2000:])

    y, applied, command = run.tick_arrays()
    assert np.array_equal(y, sim.y_m), (f'position differs first at tick {_first(y, sim.y_m)}\n'
                                        + ros_graph.output(driver)[-3000:])
    assert np.array_equal(command, sim.command_n), (
        f'command differs first at tick {_first(command, sim.command_n)}')
    assert applied[0] == 0.0
    assert np.array_equal(applied[1:], sim.applied_n[:-1]), (
        f'applied force differs first at tick {_first(applied[1:], sim.applied_n[:-1]) + 1}')
    assert abs(np.mean(y[-200:]) - plan.steps[-1].target_m) < 5e-9   # the steps happened

    # /diagnostics: the CAN backend with its counters, every sample a fresh frame, no fault
    status = diagnostics.wait(
        f'{nh.NS}/axis_driver',
        lambda v: int(v.get('backend.can_samples', '0')) >= ticks, 15.0)
    assert status['backend.backend'] == 'can'
    assert status['backend.can_module'] == 'simulated'
    assert status['backend.can_interface'] == 'virtual'
    assert status['backend.fault'] == ''
    for bad in ('can_bad_dlc', 'can_counter_jumps', 'can_feedback_timeouts', 'can_bus_errors'):
        assert status.get('backend.' + bad, '0') == '0', bad


def _first(a: np.ndarray, b: np.ndarray) -> int:
    diff = np.nonzero(a != b)[0]
    return int(diff[0]) if len(diff) else -1

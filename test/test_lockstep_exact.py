"""
THE bit-for-bit test: a lockstep ROS run of driver + controller equals ``simulate``.

Friction (Dahl) and encoder noise on, a fixed seed, a plan with absolute step times whose
set-points the test publishes as the sequencer does (reliable, keep-all, transient-local, each
stamped with its effective time) to a running controller before the driver starts. Every
joint_states, joint_command, controller_state and ``~/sim/true_state`` sample of the plan's
duration is compared with the offline simulation with ``np.array_equal``: any difference in the
last bit fails. The same plan runs twice: driver and controller as separate processes, then as
the same nodes in one ``axis_container`` (with the sequencer) - the two runs and ``simulate`` are
equal bit for bit, and this test's recorders, in another process, see every sample of the
composed loop.
"""

from friction_drive_axis.core.steps.plans import make_plan, step_sizes
from friction_drive_axis.interface import CONTROLLER_STATE_FIELDS, SIM_TRUE_STATE_IN_NAMESPACE
import node_helpers as nh
import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_lockstep_runs_separate_and_composed_equal_simulation_bit_for_bit(ros_graph):
    separate = _run_and_check(ros_graph, composed=False)
    separate_ticks = separate.tick_arrays()
    for proc in (separate.controller, separate.driver):
        ros_graph.stop(proc)
    for recorder in separate.recorders.values():  # no stale reader on the composed run
        separate.client.node.destroy_subscription(recorder.sub)
    composed = _run_and_check(ros_graph, composed=True)
    for a, b in zip(separate_ticks, composed.tick_arrays()):
        assert np.array_equal(a, b)


def _run_and_check(ros_graph, composed: bool) -> nh.LockstepRun:
    config = nh.axis_config({
        'shared.clock_mode': 'lockstep', 'driver.start_enabled': True,
        # the controller, this test (and the container's sequencer) see t = 0
        'driver.start_subscribers': 3 if composed else 2,
        # the wall-clock watchdog is not under test here: a loaded CI machine can stall a
        # process for more than the default 0.1 s, which would (correctly) fault the axis
        'driver.watchdog_timeout_s': 5.0,
        'driver.plant.seed': 7, 'driver.plant.friction.model': 'dahl',
        'shared.encoder.preset': '16nm'})
    assert config.shared.encoder.effective[0] > 0.0  # noise on
    plan = make_plan(step_sizes('reverse', 25e-9, 3), 0.3, start_s=0.1)
    run = nh.start_lockstep_run(ros_graph, config, plan, 'exact.yaml',
                                ('joint_states', 'joint_command', 'controller_state',
                                 SIM_TRUE_STATE_IN_NAMESPACE), composed=composed)
    sim, client, controller, driver = run.sim, run.client, run.controller, run.driver
    states, commands, records, truth = run.recorders.values()
    ticks = sim.ticks
    period_ns = config.shared.period_ns

    last_ns = (ticks - 1) * period_ns

    def complete() -> bool:  # reliable, in order: the last tick in means all are in
        return all((rec.last_stamp_ns() or -1) >= last_ns
                   for rec in (states, commands, records, truth))
    assert client.spin_until(complete, 60.0), (
        f'{len(states)}/{len(commands)}/{len(records)} of {ticks} samples\n'
        + ros_graph.output(driver)[-2000:] + ros_graph.output(controller)[-2000:])

    y, applied, command = run.tick_arrays()
    assert np.array_equal(y, sim.y_m), f'position differs first at tick {_first(y, sim.y_m)}'
    assert np.array_equal(command, sim.command_n), (
        f'command differs first at tick {_first(command, sim.command_n)}')
    # joint_states effort at tick k = force applied over the period that ended at tick k
    assert applied[0] == 0.0
    assert np.array_equal(applied[1:], sim.applied_n[:-1]), (
        f'applied force differs first at tick {_first(applied[1:], sim.applied_n[:-1]) + 1}')
    # the controller's internal signals too (controller_state = the core's state vector)
    by_stamp = nh.by_stamp(records.messages())
    table = np.array([by_stamp[k * period_ns].position for k in range(ticks)])
    for name in ('target_m', 'reference_m', 'imc_a_pred_m_s2', 'imc_a_meas_m_s2',
                 'imc_compensation_n', 'applied_n'):
        column = table[:, CONTROLLER_STATE_FIELDS.index(name)]
        expected = getattr(sim, name)
        assert np.array_equal(column, expected), (
            f'controller_state {name} differs first at tick {_first(column, expected)}')
    # the sim backend's true state (~/sim/true_state, on by default) is simulate's, bit for bit
    true_by_stamp = nh.by_stamp(truth.messages())
    true_x = np.array([true_by_stamp[k * period_ns].position[0] for k in range(ticks)])
    true_v = np.array([true_by_stamp[k * period_ns].velocity[0] for k in range(ticks)])
    assert np.array_equal(true_x, sim.x_true_m) and np.array_equal(true_v, sim.v_true_m_s)
    assert 0.0 < np.max(np.abs(true_x - y)) < 20e-9  # the encoder's noise, not a copy
    # the steps really happened: the run is not a trivial hold
    assert np.ptp(sim.target_m) == pytest.approx(25e-9)
    assert abs(np.mean(y[-200:]) - plan.steps[-1].target_m) < 5e-9
    return run


def _first(a: np.ndarray, b: np.ndarray) -> int:
    diff = np.nonzero(a != b)[0]
    return int(diff[0]) if len(diff) else -1

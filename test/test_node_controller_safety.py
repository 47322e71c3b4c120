"""
The controller's safety rules, ROS-free (issue 13 finding 2).

Live gains within the descriptor ranges used to be applied unchecked: kd x10 gave a +-1.4 um
oscillation, extreme kp / ki +-22 um and +-49 mm, and nothing tripped on the following error.
Now a live change is checked on the rigid mass and on the pre-rolling spring with the IMC as
configured (several gains of one call together), applied bumplessly, and a following error
beyond ``following_error_max_m`` faults the controller: output exactly zero.
"""

from friction_drive_axis.core.config.controller import CONTROLLER_MODES
from friction_drive_axis.core.control.loop_check import (
    check_loop, MODULUS_MARGIN_MIN, PHASE_MARGIN_MIN_DEG)
from friction_drive_axis.errors import ConfigurationError
from friction_drive_axis.nodes.controller.live_gains import LiveGainCheck
import node_helpers as nh
import pytest
from test_node_controller import Harness

KP, KI, KD = 2.36e5, 4.45e6, 2720.0
#: the loop these checks were measured on: PID + IMC
PID_IMC = {f'controller.{k}': v for k, v in CONTROLLER_MODES['pid+imc'].items()}


def candidate(**pid):
    """Return PID + IMC with these PID fields changed: (shared, controller)."""
    config = nh.axis_config({**PID_IMC, **{f'controller.pid.{k}': v for k, v in pid.items()}})
    return config.shared, config.controller


def live_check() -> LiveGainCheck:
    check = LiveGainCheck()
    check.current = nh.axis_config(PID_IMC).controller
    return check


def test_the_defaults_are_stable_with_margins():
    for mode in ('lockstep', 'realtime'):
        config = nh.axis_config({'shared.clock_mode': mode})
        for verdict in check_loop(config.shared, config.controller):
            assert verdict.stable, verdict
        if mode == 'lockstep':
            assert all(v.reason is None for v in check_loop(config.shared, config.controller))


def test_the_readme_example_is_accepted():
    check = live_check()
    check(*candidate(kp_n_per_m=2.0e5))  # ros2 param set ... pid.kp_n_per_m 2.0e+5


@pytest.mark.parametrize('pid, words', [({'kd_n_s_per_m': 10 * KD}, 'unstable'),
                                        ({'kp_n_per_m': 1e9}, 'unstable'),
                                        ({'ki_n_per_m_s': 1e12}, 'unstable')])
def test_unstable_gains_are_refused(pid, words):
    check = live_check()
    with pytest.raises(ConfigurationError, match=words) as err:
        check(*candidate(**pid))
    assert next(iter(pid)) in str(err.value)


def test_several_gains_of_one_call_are_checked_together():
    check = live_check()
    check(*candidate(kp_n_per_m=5 * KP))                     # each alone: accepted
    check(*candidate(kd_n_s_per_m=2.2 * KD))
    with pytest.raises(ConfigurationError, match='phase margin') as err:
        check(*candidate(kp_n_per_m=5 * KP, kd_n_s_per_m=2.2 * KD))
    assert 'pid.kp_n_per_m, pid.kd_n_s_per_m' in str(err.value)
    assert PHASE_MARGIN_MIN_DEG > 0 and MODULUS_MARGIN_MIN > 0


def test_pid_alone_with_a_tenfold_kd_has_no_margin():
    config = nh.axis_config({'controller.imc.enabled': False,
                             'controller.pid.kd_n_s_per_m': 10 * KD})
    check = LiveGainCheck()
    check.current = nh.axis_config({'controller.imc.enabled': False}).controller
    with pytest.raises(ConfigurationError, match='margin'):
        check(config.shared, config.controller)


def test_the_default_modes_stiffness_integrator_is_in_the_checked_loop():
    # pid+friction (the default): its stiffness integrator is a second integral term on the
    # pre-rolling spring (at rest); it used to be outside the check, so any gain was accepted
    config = nh.axis_config({})
    k2 = config.controller.friction.integral_gain_n_per_m_s
    assert k2 > 0.0 and not config.controller.imc.enabled
    check = LiveGainCheck()
    check.current = config.controller

    def friction_gain(factor):
        c = nh.axis_config({'controller.friction.integral_gain_n_per_m_s': factor * k2})
        return c.shared, c.controller

    check(*friction_gain(0.5))                              # less: accepted
    with pytest.raises(ConfigurationError, match='phase margin .* pre-rolling spring') as err:
        check(*friction_gain(2.0))
    assert 'friction.integral_gain_n_per_m_s' in str(err.value)
    with pytest.raises(ConfigurationError, match='unstable on the rigid mass on the pre-rolling'):
        check(*friction_gain(4.0))
    # sliding (the rigid mass) the integrator's scale is 0: that verdict is the PID's alone
    pid = nh.axis_config({f'controller.{k}': v for k, v in CONTROLLER_MODES['pid'].items()})
    assert check_loop(config.shared, config.controller)[0] == check_loop(pid.shared,
                                                                         pid.controller)[0]
    assert check_loop(config.shared, config.controller)[1] != check_loop(pid.shared,
                                                                         pid.controller)[1]


def test_with_the_imc_and_the_stiffness_integrator_the_imc_warm_up_is_checked_too():
    config = nh.axis_config({**PID_IMC, 'controller.friction.integral_gain_n_per_m_s': 2.5e8})
    verdicts = check_loop(config.shared, config.controller)
    assert [v.plant for v in verdicts][2].endswith('(IMC disengaged)')
    assert verdicts[1] == check_loop(*candidate())[1]        # engaged: the integrator is off


def test_a_following_error_faults_with_output_exactly_zero_and_recovers_bumplessly():
    h = Harness(**{'controller.following_error_max_m': 5e-6})
    h.loop.on_enabled(True)
    for _ in range(200):
        h.tick()
    h.loop.on_setpoint(h.k * PERIOD_NS, 10e-6)               # a 10 um step, no profile
    forces = [h.tick() for _ in range(400)]
    assert h.loop.fault is not None and 'following error' in h.loop.fault
    assert forces[0] == 0.0 and all(f == 0.0 for f in forces)   # tripped on the first sample
    assert h.loop.counters['following_error_faults'] == 1
    y = h.plant.output()
    h.loop.request_reset()                                    # ~/reset clears it
    forces = [h.tick() for _ in range(400)]
    assert h.loop.fault is None and max(abs(f) for f in forces) < 2.0
    assert h.loop.ctrl.target_m == pytest.approx(y, abs=20e-9)  # held where it stood


def test_a_live_kp_change_is_bumpless():
    h = Harness(**{'controller.imc.enabled': False})
    h.loop.on_enabled(True)
    h.loop.on_setpoint(0, 0.0)
    for _ in range(40):
        h.tick()
    h.loop.on_setpoint(h.k * PERIOD_NS, 200e-9)               # mid-step: a large error
    for _ in range(3):
        h.tick()
    before = h.answers[-1][1]
    h.loop.reconfigure(h.loop.config.replace(pid=h.loop.config.pid.replace(kp_n_per_m=4 * KP)))
    after = h.tick()
    # a plain switch steps the output by 3 KP (b (r - r0) - (y - r0)), ~0.1 N here
    jump = 3 * KP * 0.7 * 200e-9
    assert abs(after - before) < 0.2 * jump, (after - before, jump)


PERIOD_NS = 500_000

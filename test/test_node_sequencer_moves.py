"""The step sequencer's single moves and replies on the simulated axis (no ROS)."""

from friction_drive_axis.core.config.controller import CONTROLLER_MODES
from sequencer_axis import Axis, config, PERIOD_NS

#: PID + IMC, whose 1 um step overshoots ~70 nm (the default pid+friction: ~6 nm either way)
IMC = {f'controller.{k}': v for k, v in CONTROLLER_MODES['pid+imc'].items()}


def test_move_to_goes_to_the_absolute_target():
    axis = Axis(config())
    axis.run(0.05)
    axis.start('start_move', 200e-9)
    done = axis.until_finished()
    [report] = done.reports
    assert report.kind == 'move' and report.target_m == 200e-9
    assert done.success and abs(axis.mean_y(0.02) - 200e-9) < 0.1 * 200e-9  # settling band
    axis.run(0.3)
    assert abs(axis.mean_y(0.02) - 200e-9) < 5e-9


def test_a_far_move_to_approaches_on_the_profile_with_less_overshoot():
    """A 1 um ~/move_to: the set-point carries the move profile; a step overshoots more."""
    def move(**overrides):
        axis = Axis(config(**IMC, **overrides))
        axis.run(0.05)
        started = axis.start('start_move', 1e-6)
        done = axis.until_finished()
        [report] = done.reports
        k0 = round(report.command_stamp_ns / PERIOD_NS)
        peak = max(axis.x_true[k0:]) - 1e-6
        return started, done, axis.setpoints[-1], peak
    started, done, sp, peak = move()
    c = config().sequencer
    assert (sp.max_velocity_m_s, sp.max_acceleration_m_s2) == (
        c.move_max_velocity_m_s, c.move_max_acceleration_m_s2)
    assert 'on the move profile' in started.message
    assert done.success and 'in position' in done.message and 'resolved' in done.message
    step_started, step_done, step_sp, step_peak = move(**{'sequencer.move_profile_min_m': 0.0})
    assert (step_sp.max_velocity_m_s, step_sp.max_acceleration_m_s2) == (0.0, 0.0)
    assert 'profile' not in step_started.message
    assert peak < 0.3 * step_peak and step_peak > 30e-9  # true overshoot: ~8 nm against ~70
    # below the threshold a move stays a step
    axis = Axis(config())
    axis.run(0.05)
    axis.start('start_move', 200e-9)
    assert axis.setpoints[-1].max_velocity_m_s == 0.0


def test_a_step_inside_the_noise_band_prints_no_timing():
    """2 nm with the 16 nm encoder: no t90 and no settling time as numbers, never 'settled 0.0'."""
    axis = Axis(config(**{'sequencer.step_size_m': 2e-9}))
    axis.run(0.3)
    axis.start('start_step', +1)
    done = axis.until_finished()
    assert 't90 n/m' in done.message or 't90 n.s.' in done.message, done.message
    assert 'settling not measurable (band +-2.42 nm not narrower than half the step)' in \
        done.message
    assert 'settled 0.0' not in done.message and 'window +-2.42 nm not narrower' in done.message

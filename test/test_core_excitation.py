"""The excitation: waveforms, bumpless fades, refusals and the controller node's ~/excite logic."""

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.excitation import ExcitationConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.control.controller import AxisController
from friction_drive_axis.core.control.excitation import (excitation_lines_hz,
                                                         excitation_waveform, ExcitationPlayer)
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.steps.plans import make_plan, step_sizes, StepPlan
from friction_drive_axis.errors import CommandRejectedError, ConfigurationError
from friction_drive_axis.nodes.controller.control_loop import ControlLoop
import numpy as np
import pytest
from scipy.signal import welch


@pytest.mark.parametrize('signal', ['multisine', 'chirp', 'stepped_sine'])
def test_waveforms_have_their_peak_band_and_fades(signal):
    config = ExcitationConfig(signal=signal, duration_s=2.0, period_s=0.1, lines=10)
    wave = np.array(excitation_waveform(config, 2000.0, 0.5))
    assert len(wave) == 4000 and np.max(np.abs(wave)) <= 0.5 + 1e-12
    assert wave[0] == 0.0 and abs(wave[-1]) < 1e-3  # faded in and out
    rise = 0.5 * (0.5 - 0.5 * np.cos(np.pi * np.arange(100) / 100))  # the raised cosine
    assert np.all(np.abs(wave[:100]) <= rise + 1e-12)  # no jump on switching on
    f, pxx = welch(wave, fs=2000.0, nperseg=200)
    inside = (f >= config.f_min_hz - 10.0) & (f <= config.f_max_hz + 10.0)  # one bin of leakage
    assert pxx[inside].sum() > 0.95 * pxx.sum()


def test_multisine_lines_are_log_spaced_on_the_period_grid():
    lines = excitation_lines_hz(ExcitationConfig(period_s=0.5, lines=20))
    assert lines[0] == 10.0 and lines[-1] == 500.0 and len(lines) <= 20
    assert np.allclose(lines * 0.5, np.round(lines * 0.5))


def test_a_stop_fades_out_and_a_cancel_ends_at_once():
    player = ExcitationPlayer()
    player.start([1.0] * 1000, False, 10)
    assert [player.sample() for _ in range(3)] == [1.0, 1.0, 1.0]
    player.stop('test')
    fade = [player.sample() for _ in range(12)]
    assert fade[0] == 1.0 and fade[10] == 0.0 and fade[11] == 0.0 and not player.active
    assert all(a >= b for a, b in zip(fade, fade[1:])) and player.reason == 'test'
    player.start([1.0] * 10, True, 5)
    player.cancel('off')
    assert player.sample() == 0.0 and player.reason == 'off'


def test_bad_settings_are_refused_with_the_reason():
    with pytest.raises(ConfigurationError, match=r'f_max_hz.*rate_hz / 2 = 1000.0'):
        with_overrides(AxisConfig(), {'controller.excitation.f_max_hz': 1200.0})
    with pytest.raises(ConfigurationError, match=r'force_amplitude_n.*force limit.*30.0 N'):
        with_overrides(AxisConfig(), {'controller.excitation.force_amplitude_n': 40.0})
    with pytest.raises(ConfigurationError, match='f_min_hz'):
        with_overrides(AxisConfig(), {'controller.excitation.f_min_hz': 600.0})


def test_the_excitation_runs_in_the_loop_and_off_it_changes_nothing():
    config = AxisConfig()
    plan = make_plan(step_sizes('reverse', 25e-9, 2), 0.3, start_s=0.1)
    plain = simulate(config, plan)
    assert not np.any(plain.excitation_n) and not np.any(plain.excitation_m)
    hold = StepPlan(0.0, 1_500_000_000, ())
    excited = simulate(config, hold, [(300_000_000, True), (800_000_000, False)])
    active = np.flatnonzero(excited.excitation_n)  # the fade-in starts at 0 on tick 600
    assert active[0] == 601 and 0.8 * 2000 < active[-1] < 0.8 * 2000 + 200
    # the applied force carries it (inside the clamp), the position answers
    assert np.ptp(excited.applied_n[active]) > 0.1 and np.std(excited.y_m[active]) > 3e-9
    with pytest.raises(CommandRejectedError, match='reference is moving'):
        simulate(config, plan, [(110_000_000, True)])  # 10 ms after the first step


def test_controller_refuses_while_the_target_moves():
    config = AxisConfig()
    ctrl = AxisController(config.shared, config.controller)
    for _ in range(500):
        ctrl.update(0.0, 0.0)
    assert ctrl.excitation_refusal() == ''
    ctrl.update(0.0, 25e-9)
    assert 'a step is running' in ctrl.excitation_refusal()


def test_control_loop_refuses_excite_while_a_step_runs_or_the_output_is_off():
    config = AxisConfig()
    answers = []
    loop = ControlLoop(config.shared, config.controller, lambda *a: answers.append(a))
    assert 'output is off' in loop.request_excitation(True)
    loop.on_enabled(False)
    assert 'driver is disabled' in loop.request_excitation(True)
    loop.on_enabled(True)
    period = config.shared.period_ns
    for k in range(500):
        loop.on_sample(k * period, 0.0, 0.0)
    loop.on_setpoint(600 * period, 25e-9)  # a step of a plan, published ahead
    assert 'set-point(s) pending' in loop.request_excitation(True)
    for k in range(500, 700):
        loop.on_sample(k * period, 0.0, 0.0)
    assert 'a step is running' in loop.request_excitation(True)
    for k in range(700, 1200):
        loop.on_sample(k * period, 25e-9, 0.0)
    assert loop.request_excitation(True) == ''
    loop.on_sample(1200 * period, 25e-9, 0.0)
    assert loop.ctrl.excitation.active and loop.counters['excitations'] == 1
    assert answers[-1][2][-2] != 0.0 or answers[-1][2][-1] == 0.0  # recorded in the state
    assert loop.request_excitation(False) == ''


def test_a_disabled_output_records_zero_output_and_the_excitation_fields():
    config = AxisConfig()
    answers = []
    loop = ControlLoop(config.shared, config.controller, lambda *a: answers.append(a))
    loop.on_enabled(False)
    loop.on_sample(0, 1e-9, 0.0)
    fields = answers[-1][2]
    assert len(fields) == 17 and fields[13:] == (0.0, 0.0, 0.0, 0.0)
    assert fields[2] == 1e-9  # position_m is kept

"""
The paper's headline on the simulated axis, with the shipped defaults (16 nm encoder, 2 kHz).

PID alone shows the pre-rolling delay Delta-t on 25 and 50 nm steps; PID + IMC removes most of
it and resolves every step inside the encoder's noise band, at a price: the carriage's true
jitter at rest doubles. A 2 nm step lies inside the 16 nm encoder's smoothed noise band: its
crossings, Delta-t and settling are not measurable and must not be reported as numbers. PID's
incomplete moves are not accurate; zero-size steps at rest are not significant (at most 2 %).
"""

import math
from pathlib import Path

from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.simulation.study import compare, delay_removed_fraction, run_case
from friction_drive_axis.core.steps.metrics import (analyze_steps, in_position_measurable, timed,
                                                    windows_from_steps)
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
from friction_drive_axis.core.steps.settling import BAND_TOO_WIDE
import numpy as np
import pytest

CONFIG = load_params_file(Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml')
CASES = [(p, s) for p in ('staircase', 'reverse') for s in (25e-9, 50e-9)]


def plan(pattern, size, steps=6):
    return make_plan(step_sizes(pattern, size, steps), CONFIG.sequencer.dwell_s, start_s=0.2)


@pytest.fixture(scope='module')
def studies():
    return {case: {c: run_case(CONFIG, plan(*case), c) for c in ('pid', 'pid+imc', 'pid+friction')}
            for case in CASES}


@pytest.mark.parametrize('case', CASES, ids=[f'{p}-{s * 1e9:.0f}nm' for p, s in CASES])
def test_pid_shows_the_delay_and_imc_removes_it(studies, case):
    pid, imc = studies[case]['pid'], studies[case]['pid+imc']
    assert pid.summary['median_delay_s'] >= 0.100
    assert delay_removed_fraction(pid, imc) >= 0.90
    c = compare(pid, imc)
    assert c['flags'] == [] and c['pid_steps'] == c['imc_steps'] == 6
    # the price: the carriage itself jitters more at rest (1.9 against 0.8 nm RMS)
    assert c['imc_true_jitter_rms_m'] > 1.5 * c['pid_true_jitter_rms_m']
    assert c['true_delay_removed_fraction'] >= 0.90  # the true position agrees


@pytest.mark.parametrize('case', CASES, ids=[f'{p}-{s * 1e9:.0f}nm' for p, s in CASES])
def test_the_shipped_default_removes_the_delay_without_the_imcs_jitter(studies, case):
    # issue 18: >= 95 % of PID's delta-t removed, true jitter at rest <= 1.2 x PID's
    pid, quiet = studies[case]['pid'], studies[case]['pid+friction']
    c = compare(pid, quiet)
    assert c['flags'] == [] and c['delay_removed_fraction'] >= 0.95
    assert c['true_delay_removed_fraction'] >= 0.95
    assert c['imc_true_jitter_rms_m'] <= 1.2 * c['pid_true_jitter_rms_m']
    assert all(m.resolved for m in quiet.metrics)


@pytest.mark.parametrize('case', CASES, ids=[f'{p}-{s * 1e9:.0f}nm' for p, s in CASES])
def test_imc_resolves_every_step_with_sub_nm_mean_error(studies, case):
    imc = studies[case]['pid+imc']
    assert all(m.resolved for m in imc.metrics)
    assert all(abs(m.steady_state_error_mean_m) < 1e-9 for m in imc.metrics)
    sizes = step_sizes(case[0], case[1], 6)
    assert [m.direction for m in imc.metrics] == [1 if s > 0 else -1 for s in sizes]


def test_two_nanometre_steps_with_the_16nm_encoder_are_not_timed():
    """Inside the 2.4 nm smoothed noise band: no delta-t, no settling time, never 0.0."""
    case = run_case(CONFIG, plan('reverse', 2e-9, 4), 'pid+imc', with_nominal=True)
    for m in case.metrics:
        assert math.isnan(m.settling_time_s) and m.settling_note == BAND_TOO_WIDE
        assert not timed(m) and not in_position_measurable(m)
    assert math.isnan(case.summary['median_delay_s']) and case.summary['n_delay_s'] == 0
    assert case.summary['settling_not_measurable'] == 4


@pytest.mark.parametrize('encoder, pid_nm, imc_nm', [('16nm', 0.82, 1.93), ('1nm', 0.09, 0.16)])
def test_true_jitter_at_rest(encoder, pid_nm, imc_nm):
    cfg = with_overrides(CONFIG, {'shared.encoder.preset': encoder})
    jitter = {c: run_case(cfg, plan('reverse', 25e-9, 4), c, with_nominal=False).summary[
        'median_true_jitter_rms_m'] for c in ('pid', 'pid+imc')}
    assert jitter['pid'] == pytest.approx(pid_nm * 1e-9, rel=0.25)
    assert jitter['pid+imc'] == pytest.approx(imc_nm * 1e-9, rel=0.25)


def test_an_incomplete_pid_step_is_not_accurate():
    """1 nm steps of PID alone, 1 nm encoder: the first from rest stops ~20 % short."""
    cfg = with_overrides(CONFIG, {'shared.encoder.preset': '1nm'})
    first = run_case(cfg, plan('staircase', 1e-9, 2), 'pid', with_nominal=False).metrics[0]
    assert first.significant and not first.accurate and not first.resolved
    assert 0.5 < first.shift_m / first.size_m < 0.9


@pytest.mark.parametrize('encoder, steps', [('16nm', 100), ('1nm', 200)])
def test_zero_size_steps_at_rest_are_not_significant(encoder, steps):
    """
    Zero-size steps of PID + IMC at rest: at most 2 % pass for moves (alpha 0.01).

    With the 1 nm encoder the carriage wanders over tens of ms: an AR(1) correction let 13 %
    pass here, batch means of at least 30 ms ~1 %.
    """
    cfg = with_overrides(CONFIG, {'shared.encoder.preset': encoder})
    dwell = 0.5
    run = simulate(cfg, make_plan([25e-9], 0.5 + dwell * (steps + 1), start_s=0.2))
    windows = windows_from_steps([(0.7 + dwell * k, 0.0, 25e-9) for k in range(steps + 1)],
                                 0.7 + dwell * (steps + 1))
    metrics = analyze_steps(run.t_s, run.y_m, windows, cfg.sequencer.metrics,
                            cfg.shared.encoder.effective[0])[1:]
    assert len(metrics) == steps
    assert sum(m.significant for m in metrics) <= 0.02 * steps


def test_same_seed_is_bit_identical_and_another_seed_differs():
    p = plan('reverse', 25e-9, 2)
    a, b = simulate(CONFIG, p), simulate(CONFIG, p)
    for name in ('y_m', 'command_n', 'applied_n', 'x_true_m', 'imc_estimate_n'):
        assert np.array_equal(a.signals[name], b.signals[name]), name
    c = simulate(with_overrides(CONFIG, {'driver.plant.seed': 2}), p)
    assert not np.array_equal(a.y_m, c.y_m)

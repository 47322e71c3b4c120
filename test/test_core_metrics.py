"""Step metrics: python-control's step_info as the independent reference, and the rules."""

import math

from friction_drive_axis.core.config.sequencer import MetricsConfig
from friction_drive_axis.core.steps.metrics import (analyze_steps, centred_average, StepWindow,
                                                    timed, windows_from_steps)
from friction_drive_axis.core.steps.resolution import resolution_floor_m
from friction_drive_axis.core.steps.rest import jitter_at_rest_m, rest_window
from friction_drive_axis.core.steps.settling import BAND_TOO_WIDE, first_entry_held, NOT_SETTLED
from friction_drive_axis.core.steps.summary import compare_controllers, summarize
import numpy as np
import pytest
from scipy.signal import lfilter

DT = 5e-4
RAW = MetricsConfig(transient_smoothing_s=0.0, in_position_dwell_s=0.05)
SIGMA = 2.67e-9  # the 16 nm encoder


def second_order(zeta, wn, t):
    control = pytest.importorskip('control')  # a test dependency, not a runtime one
    sys = control.tf([wn ** 2], [1.0, 2.0 * zeta * wn, wn ** 2])
    _, y = control.step_response(sys, t)
    return sys, y


@pytest.mark.parametrize('zeta, wn', [(0.15, 200.0), (0.3, 200.0), (0.6, 300.0), (1.0, 150.0)])
def test_against_python_control_step_info(zeta, wn):
    t = np.arange(0.0, 1.0, DT)
    sys, y = second_order(zeta, wn, t)
    size, t0, pre = 25e-9, 0.1, 0.05
    tt = np.concatenate([np.arange(0.0, t0, DT), t0 + t])
    yy = np.concatenate([np.zeros(len(np.arange(0.0, t0, DT))), size * y])
    m = analyze_steps(tt, yy, [StepWindow(t0, size, size, t0 + 1.0)], RAW, 0.0)[0]
    ref = pytest.importorskip('control').step_info(sys, T=t, SettlingTimeThreshold=0.1,
                                                   RiseTimeLimits=(0.1, 0.9))
    # first-sample crossings are quantised to dt; python-control uses the same first-sample rule
    assert m.rise_time_s == pytest.approx(ref['RiseTime'], abs=2 * DT)
    # settling: the last exit from the 10 % band, the same sample as step_info's
    assert m.settling_band_m == pytest.approx(0.1 * size)
    assert m.settling_time_s == pytest.approx(ref['SettlingTime'], abs=DT / 2)
    assert m.settling_note == ''
    assert m.overshoot_pct == pytest.approx(ref['Overshoot'], abs=0.5)
    assert m.initial_m == 0.0 and pre < t0
    assert m.steady_state_error_mean_m == pytest.approx(0.0, abs=1e-12)
    # t50 of the continuous response, found by bisection, within one sample
    lo, hi = 0.0, 0.1
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.interp(mid, t, y) < 0.5:
            lo = mid
        else:
            hi = mid
    assert m.t50_s == pytest.approx(hi, abs=DT)
    # a ringing response enters the band, leaves it and comes back: the first entry held for
    # a short dwell is earlier than the last exit, which is what settling means
    first = first_entry_held(t, size * (y - 1.0), 0.1 * size, 0.002)
    if ref['Overshoot'] > 10.0:
        assert first < ref['SettlingTime'] - 5 * DT
    else:
        assert first == pytest.approx(ref['SettlingTime'], abs=DT / 2)


def test_settling_is_nan_with_its_reason_never_zero():
    t = np.arange(0.0, 0.6, DT)
    # a step of 2 nm inside a 2.4 nm band: not measurable, even noise-free
    y = np.where(t >= 0.1, 2e-9, 0.0)
    [m] = analyze_steps(t, y, [StepWindow(0.1, 2e-9, 2e-9, 0.6)], MetricsConfig(), SIGMA)
    assert math.isnan(m.settling_time_s) and m.settling_note == BAND_TOO_WIDE
    assert m.settling_band_m == pytest.approx(3 * SIGMA / math.sqrt(11))
    assert not timed(m)
    # a step still outside its band at the end of the window: not settled
    y = np.where(t >= 0.1, 25e-9 * (1.0 - np.exp(-(t - 0.1) / 1.0)), 0.0)
    [m] = analyze_steps(t, y, [StepWindow(0.1, 25e-9, 25e-9, 0.6)], RAW, 0.0)
    assert math.isnan(m.settling_time_s) and m.settling_note == NOT_SETTLED
    assert math.isnan(m.in_position_s)


def noisy_staircase(sizes, sigma, dwell=0.5, seed=0, tau=0.01, complete=1.0, ar=(0.0, 0.0),
                    counts=1e-9):
    """
    Measured staircase: first-order moves of ``complete`` x size, white noise, encoder counts.

    :param ar: ``(phi, std)`` of an added AR(1) wander of the carriage (0: none).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 0.2 + dwell * len(sizes), DT)
    x = np.zeros_like(t)
    steps, target, start = [], 0.0, 0.2
    for k, s in enumerate(sizes):
        t0 = start + k * dwell
        target += s
        x += complete * s * np.where(t >= t0, 1.0 - np.exp(-(t - t0) / tau), 0.0)
        steps.append((t0, s, target))
    phi, std = ar
    if std:
        e = rng.normal(0.0, std * math.sqrt(1.0 - phi * phi), len(t))
        e[0] = rng.normal(0.0, std)  # start in the stationary distribution
        x = x + lfilter([1.0], [1.0, -phi], e)
    y = x + rng.normal(0.0, sigma, len(t))
    return t, np.round(y / counts) * counts, windows_from_steps(steps, t[-1] + DT)


def test_resolved_criterion_can_fail():
    t, y, w = noisy_staircase([25e-9, -25e-9, 25e-9], SIGMA)
    ms = analyze_steps(t, y, w, MetricsConfig(), SIGMA)
    assert all(m.resolved and m.significant and m.accurate for m in ms)
    # far below the floor: not significant, so not resolved, and no crossing is reported
    t, y, w = noisy_staircase([0.1e-9, 0.1e-9, -0.1e-9], SIGMA)
    ms = analyze_steps(t, y, w, MetricsConfig(), SIGMA)
    assert not any(m.significant or m.resolved for m in ms)
    assert not any(timed(m) for m in ms)


def test_a_step_that_completes_72_percent_of_its_move_is_not_accurate():
    t, y, w = noisy_staircase([1e-9, 1e-9, 1e-9], 0.167e-9, dwell=1.0, complete=0.72,
                              counts=0.1e-9)  # the 1 nm encoder
    ms = analyze_steps(t, y, w, MetricsConfig(), 0.167e-9)
    assert all(m.significant for m in ms)  # it moved
    assert not any(m.accurate or m.resolved for m in ms)  # but not where it was sent
    assert all(m.shift_m == pytest.approx(0.72e-9, abs=0.1e-9) for m in ms)
    # the complete move is accurate
    t, y, w = noisy_staircase([1e-9, 1e-9, 1e-9], 0.167e-9, dwell=1.0, counts=0.1e-9)
    assert all(m.accurate and m.resolved for m in analyze_steps(t, y, w, MetricsConfig(),
                                                                0.167e-9))


@pytest.mark.parametrize('dwell', [0.5, 1.0])
def test_false_positive_rate_of_zero_size_steps_over_200_seeds(dwell):
    """At alpha = 0.01 at most 2 % of zero-size steps pass for moves (16 nm encoder noise)."""
    config = MetricsConfig()
    hits = tests = 0
    for seed in range(200):
        t, y, w = noisy_staircase([0.0, 0.0], SIGMA, dwell=dwell, seed=seed)
        ms = analyze_steps(t, y, w, config, SIGMA)
        hits += sum(m.significant for m in ms)
        tests += len(ms)
    assert tests == 400 and hits / tests <= 0.02, hits


def test_a_correlated_wander_needs_the_batch_means():
    """A carriage that wanders (AR(1), 5 ms): counting every sample as independent fails."""
    naive = MetricsConfig(significance_batches=400, significance_batch_min_s=0.0)  # n samples
    config = MetricsConfig()
    hits = {'naive': 0, 'batches': 0}
    for seed in range(100):
        t, y, w = noisy_staircase([0.0, 0.0], SIGMA, dwell=1.0, seed=seed, ar=(0.9, 1.9e-9))
        hits['naive'] += analyze_steps(t, y, w, naive, SIGMA)[1].significant
        hits['batches'] += analyze_steps(t, y, w, config, SIGMA)[1].significant
    assert hits['naive'] >= 10  # ~15 % pass for moves at alpha = 0.01
    assert hits['batches'] <= 5  # ~2.5 % (see core.steps.resolution for the limit)


def test_a_step_of_twice_the_floor_is_detected_95_percent_of_the_time():
    config = MetricsConfig()
    dwell = 1.0
    n = round(config.steady_state_fraction * dwell / DT)
    floor = resolution_floor_m(SIGMA, n, n, config.significance_alpha,
                               config.significance_batches, config.min_batch_samples(DT))
    assert 0.4e-9 < floor < 0.7e-9  # 2.67 nm x sqrt(2 / 400) x t_0.99 (8 dof)
    detected = tests = 0
    for seed in range(200):
        t, y, w = noisy_staircase([2.0 * floor, 2.0 * floor], SIGMA, dwell=dwell, seed=seed,
                                  tau=0.002)
        ms = analyze_steps(t, y, w, config, SIGMA)[1:]  # between two steady states
        detected += sum(m.significant for m in ms)
        tests += len(ms)
    assert detected / tests >= 0.95
    # and at half the floor it mostly is not
    missed = 0
    for seed in range(50):
        t, y, w = noisy_staircase([0.5 * floor, 0.5 * floor], SIGMA, dwell=dwell, seed=seed,
                                  tau=0.002)
        missed += not analyze_steps(t, y, w, config, SIGMA)[1].significant
    assert missed >= 35


def test_jitter_at_rest_takes_out_a_quadratic_creep():
    t = np.arange(0.0, 1.0, DT)
    rng = np.random.default_rng(5)
    jitter = rng.normal(0.0, 0.5e-9, len(t))
    creep = 3e-9 * (1.0 - (t - 1.0) ** 2)  # a slow approach, quadratic in the rest window
    assert rest_window(0.2, 1.0) == pytest.approx((0.6, 1.0))
    value = jitter_at_rest_m(t, 25e-9 + creep + jitter, 0.2, 1.0)
    assert value == pytest.approx(0.5e-9, rel=0.1)
    assert jitter_at_rest_m(t, 25e-9 + creep, 0.2, 1.0) < 1e-15
    assert math.isnan(jitter_at_rest_m(t[:3], t[:3], 0.0, 1e-3))


def test_true_position_metrics_next_to_the_measured_ones():
    t, y, w = noisy_staircase([25e-9, -25e-9], SIGMA, dwell=0.5, seed=2)
    x = np.zeros_like(t)
    for (t0, s, _) in [(v.time_s, v.size_m, v.target_m) for v in w]:
        x += s * np.where(t >= t0, 1.0 - np.exp(-(t - t0) / 0.01), 0.0)
    nominal = analyze_steps(t, y, w, MetricsConfig(), SIGMA, x_true=x)
    ms = analyze_steps(t, y, w, MetricsConfig(), SIGMA, nominal, x)
    for m in ms:
        assert m.true_t50_s == pytest.approx(0.01 * math.log(2.0), abs=DT)
        assert m.true_delay_s == 0.0 and m.true_overshoot_m == 0.0
        assert m.true_jitter_rms_m < 1e-13  # a noise-free exponential is a smooth trend
        assert m.true_settling_time_s == pytest.approx(0.01 * math.log(10.0), abs=DT)
        assert m.true_steady_state_error_mean_m == pytest.approx(0.0, abs=1e-12)
    assert all(math.isnan(m.true_t50_s) for m in analyze_steps(t, y, w, MetricsConfig(), SIGMA))


def test_direction_reversal_flags_and_summary():
    t, y, w = noisy_staircase([25e-9, 25e-9, -25e-9], 1e-9)
    ms = analyze_steps(t, y, w, MetricsConfig(), 1e-9)
    assert [m.direction for m in ms] == [1, 1, -1]
    assert [m.first_after_reversal for m in ms] == [False, False, True]
    assert [m.index for m in ms] == [0, 1, 2]
    s = summarize(ms)
    assert s['resolved_fraction'] == 1.0 and s['steps'] == 3.0
    assert math.isnan(s['median_delay_s']) and s['n_delay_s'] == 0.0
    # a step cut short is counted, and left out of the medians and of the resolved ones
    cut = summarize(ms, aborted=[False, True, False], faulted=[False, False, True])
    assert (cut['aborted'], cut['faulted'], cut['complete'], cut['resolved']) == (1, 1, 1, 1)
    assert cut['n_t50_s'] == 1.0 and cut['resolved_fraction'] == pytest.approx(1 / 3)


def test_removal_figure_is_flagged_when_few_steps_are_behind_it():
    t, y, w = noisy_staircase([25e-9, -25e-9, 25e-9], 1e-9, tau=0.05)
    tn, yn, wn = noisy_staircase([25e-9, -25e-9, 25e-9], 1e-9, tau=0.005)
    nominal = analyze_steps(tn, yn, wn, MetricsConfig(), 1e-9)
    slow = summarize(analyze_steps(t, y, w, MetricsConfig(), 1e-9, nominal))
    fast = summarize(analyze_steps(tn, yn, wn, MetricsConfig(), 1e-9, nominal))
    c = compare_controllers(slow, fast)
    assert c['delay_removed_fraction'] == pytest.approx(1.0) and c['flags'] == []
    few = compare_controllers(summarize(analyze_steps(t, y, w[:1], MetricsConfig(), 1e-9,
                                                      nominal)), fast, ['a gain changed'])
    assert few['flags'][0] == 'a gain changed' and 'fewer than 3' in few['flags'][1]


def test_smoothing_removes_the_noise_bias_of_t50_on_a_slow_response():
    """On a slow creep, the raw first crossing fires early on noise; the 5 ms average doesn't."""
    sigma, tau = SIGMA, 0.3
    t, y, w = noisy_staircase([25e-9], sigma, dwell=1.5, tau=tau, seed=4)
    true_t50 = tau * math.log(2.0)
    smooth = analyze_steps(t, y, w, MetricsConfig(), sigma)[0].t50_s
    raw = analyze_steps(t, y, w, MetricsConfig(transient_smoothing_s=0.0), sigma)[0].t50_s
    assert raw < true_t50 - 0.08  # the raw rule fires ~100 ms early on noise
    assert abs(smooth - true_t50) < 0.6 * abs(raw - true_t50)


def test_delay_against_a_nominal_run_and_centred_average():
    t, y, w = noisy_staircase([25e-9, -25e-9], 0.5e-9, tau=0.05)
    tn, yn, wn = noisy_staircase([25e-9, -25e-9], 0.5e-9, tau=0.005)
    nominal = analyze_steps(tn, yn, wn, MetricsConfig(), 0.5e-9)
    ms = analyze_steps(t, y, w, MetricsConfig(), 0.5e-9, nominal)
    for m, n in zip(ms, nominal):
        assert m.delay_s == m.t50_s - n.t50_s
        assert m.delay_s == pytest.approx((0.05 - 0.005) * math.log(2.0), abs=0.005)
    np.testing.assert_allclose(centred_average(np.arange(7.0), 3), [1 / 3, 1, 2, 3, 4, 5, 17 / 3])

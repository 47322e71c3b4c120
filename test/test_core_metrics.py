"""Step metrics: python-control's step_info as the independent reference, and the rules."""

import math

from friction_drive_axis.core.config.sequencer import MetricsConfig
from friction_drive_axis.core.steps.metrics import (analyze_steps, centred_average, StepWindow,
                                                    summarize, windows_from_steps)
import numpy as np
import pytest

DT = 5e-4
RAW = MetricsConfig(transient_smoothing_s=0.0, settle_dwell_s=0.5)


def second_order(zeta, wn, t):
    control = pytest.importorskip('control')  # a test dependency, not a runtime one
    sys = control.tf([wn ** 2], [1.0, 2.0 * zeta * wn, wn ** 2])
    _, y = control.step_response(sys, t)
    return sys, y


@pytest.mark.parametrize('zeta, wn', [(0.3, 200.0), (0.6, 300.0), (1.0, 150.0)])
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
    assert m.settling_time_s == pytest.approx(ref['SettlingTime'], abs=2 * DT)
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


def noisy_staircase(sizes, sigma, dwell=0.5, seed=0, tau=0.01):
    t = np.arange(0.0, 0.2 + dwell * len(sizes), DT)
    x = np.zeros_like(t)
    steps, target, start = [], 0.0, 0.2
    for k, s in enumerate(sizes):
        t0 = start + k * dwell
        target += s
        x += s * np.where(t >= t0, 1.0 - np.exp(-(t - t0) / tau), 0.0)
        steps.append((t0, s, target))
    y = x + np.random.default_rng(seed).normal(0.0, sigma, len(t))
    return t, np.round(y / 1e-9) * 1e-9, windows_from_steps(steps, t[-1] + DT)


def test_resolved_criterion_can_fail():
    sigma = 2.67e-9
    t, y, w = noisy_staircase([25e-9, -25e-9, 25e-9], sigma)
    assert all(m.resolved for m in analyze_steps(t, y, w, MetricsConfig(), sigma))
    t, y, w = noisy_staircase([2e-9, 2e-9, -2e-9], sigma)
    assert not any(m.resolved for m in analyze_steps(t, y, w, MetricsConfig(), sigma))


def test_direction_reversal_flags_and_summary():
    t, y, w = noisy_staircase([25e-9, 25e-9, -25e-9], 1e-9)
    ms = analyze_steps(t, y, w, MetricsConfig(), 1e-9)
    assert [m.direction for m in ms] == [1, 1, -1]
    assert [m.first_after_reversal for m in ms] == [False, False, True]
    assert [m.index for m in ms] == [0, 1, 2]
    s = summarize(ms)
    assert s['resolved_fraction'] == 1.0 and s['steps'] == 3.0
    assert math.isnan(s['median_delay_s'])


def test_smoothing_removes_the_noise_bias_of_t50_on_a_slow_response():
    """On a slow creep, the raw first crossing fires early on noise; the 5 ms average doesn't."""
    sigma, tau = 2.67e-9, 0.3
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

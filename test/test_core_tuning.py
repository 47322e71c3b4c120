"""Gain sets per rate: the margins they give, cross-checked with python-control."""

import math

from friction_drive_axis.core.config.controller import PidConfig
from friction_drive_axis.core.control.tuning import loop_margins, TUNED_PID, tuned_pid
import pytest


def python_control_margin(pid: PidConfig, rate, delay=0, mass=10.2, f_current=2000.0):
    control = pytest.importorskip('control')  # a test dependency, not a runtime one
    ts = 1.0 / rate
    tau = 1.0 / (2.0 * math.pi * f_current)
    plant = control.sample_system(control.tf([1.0], [tau, 1.0]) * control.tf([1.0],
                                  [mass, 0.0, 0.0]), ts, method='zoh')
    z = control.tf([1.0, 0.0], [1.0], ts)
    tf = pid.derivative_filter_s
    c = (pid.kp_n_per_m + pid.ki_n_per_m_s * ts / (z - 1)
         + pid.kd_n_s_per_m * (z - 1) / ((tf + ts) * z - tf))
    loop = c * plant * (z ** -delay if delay else 1)
    _, pm, _, wc = control.margin(loop)
    return pm, wc / (2.0 * math.pi)


@pytest.mark.filterwarnings('ignore::UserWarning')
@pytest.mark.parametrize('rate', sorted(TUNED_PID))
@pytest.mark.parametrize('delay', [0, 1])
def test_margins_match_python_control(rate, delay):
    pm, fc = loop_margins(tuned_pid(rate), rate, delay_samples=delay)
    ref_pm, ref_fc = python_control_margin(tuned_pid(rate), rate, delay)
    assert pm == pytest.approx(ref_pm, abs=0.1)
    assert fc == pytest.approx(ref_fc, rel=5e-3)


def test_the_documented_design_figures():
    assert loop_margins(tuned_pid(2000.0), 2000.0) == pytest.approx((53.6, 45.3), abs=0.1)
    assert loop_margins(tuned_pid(2000.0), 2000.0, delay_samples=1)[0] == pytest.approx(
        45.4, abs=0.1)
    # the 10 kHz gains used unchanged at 2 kHz keep 47.6 deg (39.5 with one sample of delay)
    assert loop_margins(tuned_pid(10000.0), 2000.0)[0] == pytest.approx(47.6, abs=0.1)
    assert loop_margins(tuned_pid(10000.0), 2000.0, delay_samples=1)[0] == pytest.approx(
        39.5, abs=0.1)
    assert PidConfig() == tuned_pid(2000.0)
    with pytest.raises(ValueError):
        tuned_pid(3000.0)

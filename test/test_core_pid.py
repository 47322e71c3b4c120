"""The PID: terms as specified, anti-windup strategies, bumpless reset, dt handed in."""

from friction_drive_axis.core.config.controller import PidConfig
from friction_drive_axis.core.control.pid import Pid
import pytest

DT = 5e-4


def pid(limit=30.0, **kw):
    return Pid(PidConfig(**kw), output_limit_n=limit)


def test_terms_of_the_first_samples():
    p = pid(limit=1e6, kp_n_per_m=100.0, ki_n_per_m_s=1000.0, kd_n_s_per_m=10.0,
            derivative_filter_s=1e-3, setpoint_weight=0.5)
    p.reset(0.0)
    u0 = p.update(1.0, 0.0, DT)
    assert p.p_term == pytest.approx(50.0)   # Kp (b r - y)
    assert p.d_term == 0.0                   # measurement did not move
    assert u0 == pytest.approx(50.0)         # the integrator acts from the next sample
    u1 = p.update(1.0, 0.1, DT)
    assert p.p_term == pytest.approx(100.0 * (0.5 - 0.1))
    assert p.d_term == pytest.approx(-10.0 * 0.1 / (1e-3 + DT))
    assert u1 == pytest.approx(p.p_term + 1000.0 * DT * 1.0 + p.d_term)


def test_derivative_on_measurement_gives_no_kick_on_setpoint_steps():
    p = pid(kp_n_per_m=0.0, ki_n_per_m_s=0.0, kd_n_s_per_m=1e3)
    p.reset(0.0)
    assert p.update(1.0, 0.0, DT) == 0.0


@pytest.mark.parametrize('strategy', ['clamping', 'back_calculation'])
def test_anti_windup_limits_the_integrator(strategy):
    p = pid(kp_n_per_m=1.0, ki_n_per_m_s=1e4, kd_n_s_per_m=0.0, anti_windup=strategy,
            tracking_time_s=1e-3)
    p.reset(0.0)
    for _ in range(2000):
        out = p.update(1.0, 0.0, DT)
    assert out == 30.0 and p.saturated
    if strategy == 'clamping':   # integration stops at the limit
        assert p.integral <= 30.0 - p.p_term + 1e4 * DT
    else:                        # tracking: u - limit settles at Ki e Tt
        assert p.p_term + p.integral - 30.0 == pytest.approx(1e4 * 1.0 * 1e-3, rel=1e-6)
    p_none = pid(kp_n_per_m=1.0, ki_n_per_m_s=1e4, kd_n_s_per_m=0.0, anti_windup='none')
    p_none.reset(0.0)
    for _ in range(2000):
        p_none.update(1.0, 0.0, DT)
    assert p_none.integral == pytest.approx(1e4 * DT * 2000)


def test_clamping_unwinds_when_the_error_reverses():
    p = pid(kp_n_per_m=0.0, ki_n_per_m_s=1e5, kd_n_s_per_m=0.0, anti_windup='clamping')
    p.reset(0.0)
    for _ in range(1000):
        p.update(1.0, 0.0, DT)
    held = p.integral
    p.update(-1.0, 0.0, DT)
    assert p.integral < held


def test_reset_is_bumpless_and_holds_a_force():
    p = pid()
    p.reset(5e-6, hold_n=0.7)
    assert p.update(5e-6, 5e-6, DT) == pytest.approx(0.7)


def test_offset_and_feedforward_are_inside_the_clamp():
    p = pid(kp_n_per_m=0.0, ki_n_per_m_s=0.0, kd_n_s_per_m=0.0)
    p.reset(0.0)
    assert p.update(0.0, 0.0, DT, feedforward_n=20.0, offset_n=20.0) == 30.0


def test_dt_must_be_positive_and_repr_shows_state():
    p = pid()
    with pytest.raises(ValueError):
        p.update(0.0, 0.0, 0.0)
    assert 'kp=236000' in repr(p) and 'I=' in repr(p)

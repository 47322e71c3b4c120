"""Step plans, the reference profile and time-stamped set-points."""

import math

from friction_drive_axis.core.config.controller import ProfileConfig
from friction_drive_axis.core.config.sequencer import SequencerConfig
from friction_drive_axis.core.control.reference import (move_profile_ns, profile_duration_s,
                                                        ReferenceProfile)
from friction_drive_axis.core.control.setpoints import SetpointSchedule
from friction_drive_axis.core.steps.plans import make_plan, plan_from_config, step_sizes
from friction_drive_axis.errors import CommandRejectedError
import pytest


def test_patterns():
    assert step_sizes('staircase', 1.0, 3) == (1.0, 1.0, 1.0)
    assert step_sizes('reverse', 1.0, 4) == (1.0, -1.0, 1.0, -1.0)
    assert step_sizes('updown', 1.0, 2) == (1.0, 1.0, -1.0, -1.0)
    assert step_sizes('custom', 1.0, 1, (2.0, -0.5)) == (2.0, -0.5)


@pytest.mark.parametrize('args', [('custom', 1.0, 1, (1.0, 0.0)), ('staircase', 0.0, 2, ()),
                                  ('staircase', math.inf, 2, ()), ('spiral', 1.0, 2, ()),
                                  ('custom', 1.0, 1, ())])
def test_bad_steps_are_rejected(args):
    with pytest.raises(CommandRejectedError):
        step_sizes(*args)


def test_plan_times_are_absolute_integer_ns_and_targets_cumulative():
    plan = make_plan(step_sizes('reverse', 25e-9, 3), dwell_s=0.5, start_m=1e-6, start_s=0.2)
    assert [s.time_ns for s in plan.steps] == [200_000_000, 700_000_000, 1_200_000_000]
    assert [s.target_m for s in plan.steps] == [1e-6 + 25e-9, 1e-6, 1e-6 + 25e-9]
    assert plan.end_ns == 1_700_000_000 and plan.duration_s == 1.7


def test_targets_outside_travel_are_rejected_before_anything_moves():
    with pytest.raises(CommandRejectedError, match='travel'):
        make_plan((0.06, 0.06), 1.0, limits=(-0.1, 0.1))
    with pytest.raises(CommandRejectedError, match='dwell'):
        make_plan((1e-9,), 0.0)
    cfg = SequencerConfig(pattern='updown', steps=2)
    assert len(plan_from_config(cfg).steps) == 4


def test_step_reference_without_limits():
    prof = ReferenceProfile(ProfileConfig(), 5e-4)
    assert prof.is_step
    assert prof.update(3e-6) == (3e-6, 0.0, 0.0)


def test_trapezoid_respects_limits_and_lands_on_target():
    v_max, a_max, dt = 1e-3, 0.05, 5e-4
    prof = ReferenceProfile(ProfileConfig(max_velocity_m_s=v_max, max_acceleration_m_s2=a_max),
                            dt)
    prof.reset(0.0)
    target = 1e-4
    pos, vel = [], []
    for _ in range(4000):
        p, v, a = prof.update(target)
        pos.append(p)
        vel.append(v)
        assert abs(v) <= v_max + 1e-15 and abs(a) <= a_max + 1e-9
    assert pos[-1] == target and vel[-1] == 0.0
    assert max(pos) <= target + 1e-15  # no overshoot
    assert any(abs(v - v_max) < 1e-12 for v in vel)  # cruise phase reached


@pytest.mark.parametrize('distance, v_max, a_max', [(1e-4, 1e-3, 0.05), (1e-6, 1e-4, 1e-5),
                                                    (-3e-5, 1e-5, 0.0)])
def test_profile_duration_is_the_time_the_reference_takes(distance, v_max, a_max):
    dt = 5e-4
    prof = ReferenceProfile(ProfileConfig(max_velocity_m_s=v_max, max_acceleration_m_s2=a_max),
                            dt)
    prof.reset(0.0)
    k = 0
    while prof.position_m != distance:
        prof.update(distance)
        k += 1
    expected = profile_duration_s(distance, v_max, a_max)
    assert k * dt == pytest.approx(expected, abs=3 * dt)  # the discrete braking rounds up
    ns = move_profile_ns(distance, (v_max, a_max), 500_000)
    assert ns % 500_000 == 0 and 0 <= ns - expected * 1e9 < 500_000
    assert move_profile_ns(distance, (0.0, 0.0), 500_000) == 0
    assert profile_duration_s(distance, 0.0, 0.0) == 0.0


def test_velocity_limited_ramp():
    prof = ReferenceProfile(ProfileConfig(max_velocity_m_s=1e-5), 1e-3)
    prof.reset(0.0)
    for _ in range(5):
        prof.update(1e-7)
    assert prof.position_m == pytest.approx(5e-8)


def test_setpoint_schedule_applies_on_exact_ticks_and_counts_late():
    s = SetpointSchedule()
    s.push(1000, 1.0)
    s.push(500, 0.5)
    assert s.advance(0) is None
    assert s.advance(500) == 0.5 and s.pending == 1
    assert s.advance(999) == 0.5
    assert s.advance(1000) == 1.0
    assert s.push(900, 2.0) is False and s.late == 1  # stamped in the past
    assert s.advance(1500) == 2.0
    s.clear()
    assert s.current_m is None and s.pending == 0

"""The step sequencer's logic on the simulated axis in the lockstep order, without ROS."""

import copy
from dataclasses import fields
import math

from friction_drive_axis.core.config.controller import CONTROLLER_MODES
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.steps.metrics import analyze_steps, StepMetrics, TRUE_FIELDS
from friction_drive_axis.core.steps.report import (format_length, format_step_reply,
                                                   parse_step_event, step_event_values,
                                                   STEP_RESULT_FIELDS, step_result_values,
                                                   windows_of)
from friction_drive_axis.errors import CommandRejectedError
from friction_drive_axis.interface import STEP_EVENT_KEYS, STEP_EVENT_WINDOW_KEYS
from friction_drive_axis.nodes.sequencer.jobs import JobFinished, SetpointCommand
from friction_drive_axis.nodes.sequencer.samples import SampleBuffer
from friction_drive_axis.nodes.sequencer.sequencer import StepSequencer
from friction_drive_axis.timebase import ns_to_s
import numpy as np
import pytest
from sequencer_axis import Axis, config, PERIOD_NS


def same_metrics(a: StepMetrics, b: StepMetrics) -> bool:
    return all(getattr(a, f.name) == getattr(b, f.name)
               or (isinstance(getattr(a, f.name), float) and math.isnan(getattr(a, f.name))
                   and math.isnan(getattr(b, f.name)))
               for f in fields(StepMetrics) if f.name != 'index')


def full_analysis(axis: Axis, reports):
    t = ns_to_s(np.asarray(axis.t_ns, dtype=np.int64))
    return analyze_steps(t, np.asarray(axis.y), windows_of(reports), axis.cfg.sequencer.metrics,
                         axis.cfg.shared.encoder.effective[0])


@pytest.fixture(scope='module')
def stepped_axis():
    """Axis after a forward then a reverse step (PID + IMC, friction, 16 nm encoder)."""
    axis = Axis(config(**{f'controller.{k}': v for k, v in CONTROLLER_MODES['pid+imc'].items()}))
    axis.run(0.1)
    start = axis.seq.current_setpoint_m()
    forward = axis.start('start_step', +1)
    done_forward = axis.until_finished()
    after_forward = axis.mean_y(0.02)
    reverse = axis.start('start_step', -1)
    done_reverse = axis.until_finished()
    return axis, start, (forward, done_forward, after_forward), (reverse, done_reverse)


def test_single_steps_settle_on_their_targets(stepped_axis):
    axis, start, (forward, done_f, after_f), (reverse, done_r) = stepped_axis
    # before any set-point the plan starts at the mean measured position of the last 10 ms
    assert abs(start - np.mean(axis.y[180:200])) < 1e-15
    assert forward.message.startswith('accepted: step of +25.0 nm to ')
    targets = [s.target_m for s in axis.setpoints]
    assert targets == pytest.approx([start + 25e-9, start], abs=1e-20)
    assert done_f.success and done_r.success
    assert abs(after_f - (start + 25e-9)) < 5e-9
    assert abs(axis.mean_y(0.02) - start) < 5e-9
    first, second = axis.reports
    assert (first.kind, first.size_m, first.direction) == ('step', 25e-9, 1)
    assert (second.size_m, second.direction) == (-25e-9, -1)
    assert first.metrics.resolved and second.metrics.resolved
    assert second.step_id == first.step_id + 1 and second.plan_id == first.plan_id + 1
    # the set-point takes effect one lead after the sample it was planned on, on a tick
    assert first.command_stamp_ns == 0.1e9 - PERIOD_NS + 0.05e9
    assert first.command_stamp_ns % PERIOD_NS == 0


def test_single_step_window_ends_after_the_settle_plus_a_steady_state_hold(stepped_axis):
    axis, _, _, _ = stepped_axis
    m = axis.seq.config.metrics
    for report in axis.reports:
        length = (report.window_end_ns - report.command_stamp_ns) * 1e-9
        confirmed = report.metrics.in_position_s + m.in_position_dwell_s
        assert length >= confirmed / (1.0 - m.steady_state_fraction) - 1e-12
        assert length >= m.baseline_s / m.steady_state_fraction - 1e-12
        assert length < max(confirmed / (1.0 - m.steady_state_fraction),
                            m.baseline_s / m.steady_state_fraction) + PERIOD_NS * 1e-9 + 1e-12
        assert (report.samples, report.missing_samples) == (round(length / 5e-4), 0)


def test_single_step_metrics_equal_the_analysis_of_the_whole_recording(stepped_axis):
    axis, _, _, _ = stepped_axis
    for report in axis.reports:  # each single step is a plan of its own
        [full] = full_analysis(axis, [report])
        assert same_metrics(report.metrics, full)


def test_reply_line_holds_the_metrics(stepped_axis):
    axis, _, (_, done_f, _), _ = stepped_axis
    m = axis.reports[0].metrics
    assert math.isfinite(m.settling_time_s) and m.resolved  # this fixture's step
    assert done_f.message == (
        f'+25.0 nm (target {format_length(axis.reports[0].target_m)}): '
        f'in position {m.in_position_s * 1e3:.1f} ms, t90 {m.t90_s * 1e3:.1f} ms, '
        f'settled {m.settling_time_s * 1e3:.1f} ms (last exit from '
        f'+-{format_length(m.settling_band_m)}), '
        f'ss error {format_length(m.steady_state_error_mean_m, True)}, '
        f'ss RMS {format_length(m.steady_state_error_rms_m)}, '
        f'resolved (moved {format_length(m.shift_m, True)} +- {format_length(m.shift_se_m)})')


@pytest.fixture(scope='module')
def run_axis():
    axis = Axis(config(**{'sequencer.pattern': 'reverse', 'sequencer.steps': 4}))
    axis.run(0.05)
    started = axis.start('start_run')
    done = axis.until_finished()
    return axis, started, done


def test_run_reports_every_step_with_the_plan_metrics(run_axis):
    axis, started, done = run_axis
    assert started.message.startswith('accepted: 4 steps (reverse, 25.0 nm, dwell 300 ms)')
    assert done.success and len(done.reports) == 4 and axis.reports == list(done.reports)
    assert [r.size_m for r in axis.reports] == [25e-9, -25e-9, 25e-9, -25e-9]
    assert len({r.plan_id for r in axis.reports}) == 1
    stamps = [r.command_stamp_ns for r in axis.reports]
    assert np.all(np.diff(stamps) == 600 * PERIOD_NS)
    assert [r.window_end_ns for r in axis.reports] == stamps[1:] + [stamps[-1] + 600 * PERIOD_NS]
    assert [s.time_ns for s in axis.setpoints] == stamps
    assert all(r.metrics.resolved and math.isfinite(r.metrics.settling_time_s)
               and r.in_position for r in axis.reports)
    assert [r.metrics.first_after_reversal for r in axis.reports] == [False, True, True, True]
    full = full_analysis(axis, axis.reports)
    for report, reference in zip(axis.reports, full):
        assert report.metrics.index == reference.index
        assert same_metrics(report.metrics, reference)


def test_set_points_are_handed_out_one_lead_ahead():
    axis = Axis(config(**{'sequencer.steps': 3, 'sequencer.dwell_s': 0.1,
                          'sequencer.lead_s': 0.0301}))
    axis.run(0.02)
    seen = []
    axis.start('start_run')
    seen.append((axis.k - 1, len(axis.setpoints)))
    while not axis.finished:
        before = len(axis.setpoints)
        axis.tick()
        if len(axis.setpoints) > before:
            seen.append((axis.k - 1, len(axis.setpoints)))
    lead = 61 * PERIOD_NS  # ceil(30.1 ms / 0.5 ms) ticks
    for (k, _), sp in zip(seen, axis.setpoints):
        assert sp.time_ns - k * PERIOD_NS == lead
    assert axis.seq.retimed == 0


def test_stalled_input_re_times_the_rest_of_the_plan():
    cfg = config(**{'sequencer.steps': 3, 'sequencer.dwell_s': 0.1})
    seq = StepSequencer(cfg.shared, cfg.sequencer)
    for k in range(50):
        seq.on_sample(k * PERIOD_NS, 0.0)
    _, [first] = seq.start_run()
    assert first.time_ns == 49 * PERIOD_NS + 100 * PERIOD_NS
    # the stream stalls and resumes just before step 2's effective time
    t2 = first.time_ns + 200 * PERIOD_NS
    actions = seq.on_sample(t2 - 10 * PERIOD_NS, 0.0)
    [sp] = [a for a in actions if isinstance(a, SetpointCommand)]
    assert sp.time_ns == t2 - 10 * PERIOD_NS + 100 * PERIOD_NS and seq.retimed == 1
    assert seq.samples.missing > 0


def test_rejections_hand_nothing_out():
    axis = Axis(config(**{'shared.position_max_m': 30e-9}))
    with pytest.raises(CommandRejectedError, match='no joint_states'):
        axis.seq.start_step(+1)
    axis.run(0.05)
    started = axis.start('start_step', +1)
    with pytest.raises(CommandRejectedError, match=f'busy: plan {started.plan_id}'):
        axis.seq.start_run()
    axis.until_finished()
    with pytest.raises(CommandRejectedError, match='outside the travel limits'):
        axis.seq.start_step(+1)  # 50 nm > 30 nm
    with pytest.raises(CommandRejectedError, match='outside the travel limits'):
        axis.seq.start_move(1e-6)
    with pytest.raises(CommandRejectedError, match='finite'):
        axis.seq.start_move(math.nan)
    with pytest.raises(CommandRejectedError, match='already at'):
        axis.seq.start_move(axis.seq.setpoint_m)
    with pytest.raises(CommandRejectedError, match='outside the travel limits'):
        axis.seq.start_run()  # staircase of 6 x 25 nm
    assert len(axis.setpoints) == 1 and not axis.seq.busy


def test_zero_and_non_finite_steps_are_rejected():
    cfg = config()
    for size in (0.0, math.nan, math.inf):
        seq = StepSequencer(cfg.shared, cfg.sequencer)
        seq.on_sample(0, 0.0)
        # bypass the configuration's validation, which refuses these values already
        seq.config = copy.copy(cfg.sequencer)
        object.__setattr__(seq.config, 'step_size_m', size)
        with pytest.raises(CommandRejectedError, match='finite and non-zero'):
            seq.start_step(+1)
        with pytest.raises(CommandRejectedError, match='finite and non-zero'):
            seq.start_run()
        assert not seq.busy and seq.setpoint_m is None


def test_a_step_that_cannot_settle_times_out():
    cfg = config(**{'sequencer.settle_timeout_s': 0.2})
    seq = StepSequencer(cfg.shared, cfg.sequencer)
    rng = np.random.default_rng(3)
    for k in range(100):
        seq.on_sample(k * PERIOD_NS, rng.normal(0.0, 2.67e-9))
    seq.start_step(+1)
    finished = []
    for k in range(100, 2000):
        finished += [a for a in seq.on_sample(k * PERIOD_NS, rng.normal(0.0, 2.67e-9))
                     if isinstance(a, JobFinished)]
        if finished:
            break
    [done] = finished
    [report] = done.reports
    ss_error = report.metrics.steady_state_error_mean_m
    assert not done.success and report.timed_out and not report.in_position
    assert report.window_end_ns - report.command_stamp_ns == 400 * PERIOD_NS
    assert f'not in position after 0.2 s (error {format_length(ss_error, True)}, window' \
        in done.message
    assert 'timed out after 0.2 s' in done.message
    assert 'NOT resolved' in done.message


def test_abort_cancels_the_pending_set_point_and_cuts_the_step_in_progress():
    axis = Axis(config(**{'sequencer.steps': 4, 'sequencer.dwell_s': 0.1,
                          'sequencer.lead_s': 0.05}))
    axis.run(0.05)
    axis.start('start_run')
    while len(axis.setpoints) < 2:
        axis.tick()  # step 1 in effect, step 2 handed out 50 ms ahead
    pending = axis.setpoints[1]
    axis.tick()
    actions = axis.seq.abort()
    axis.take(actions)
    cancel = axis.setpoints[-1]
    assert (cancel.time_ns, cancel.target_m, cancel.step_id) == (
        pending.time_ns, axis.setpoints[0].target_m, -1)
    assert axis.seq.setpoint_m == axis.setpoints[0].target_m and axis.seq.cancelled == 1
    [cut] = axis.reports
    assert cut.aborted and cut.window_end_ns == (axis.k - 1) * PERIOD_NS + PERIOD_NS
    assert not axis.finished[-1].success and 'aborted by request' in axis.finished[-1].message
    axis.run(0.1)  # the controller applied the cancellation after the step: no motion
    assert axis.schedule.current_m == axis.setpoints[0].target_m
    assert axis.seq.abort() == []


def test_time_base_restart_ends_the_job():
    cfg = config()
    seq = StepSequencer(cfg.shared, cfg.sequencer)
    for k in range(100):
        seq.on_sample(k * PERIOD_NS, 0.0)
    seq.start_step(+1)
    actions = seq.on_sample(0, 0.0)
    assert isinstance(actions[-1], JobFinished) and 'went backwards' in actions[-1].message
    assert not seq.busy and seq.setpoint_m is None and seq.restarts == 1
    assert seq.current_setpoint_m() == 0.0


def test_step_event_round_trip(stepped_axis):
    axis, _, _, _ = stepped_axis
    report = axis.reports[0]
    values = step_event_values(report)
    keys = [k for k, _ in values]
    assert keys[:len(STEP_EVENT_KEYS)] == list(STEP_EVENT_KEYS)
    assert set(STEP_EVENT_WINDOW_KEYS) <= set(keys) and len(keys) == len(set(keys))
    assert {f.name for f in fields(StepMetrics)} - set(TRUE_FIELDS) <= set(keys)
    assert not set(TRUE_FIELDS) & set(keys)  # the sequencer does not know the true position
    parsed = parse_step_event(dict(values))
    assert step_event_values(parsed) == values
    assert parsed.metrics.t90_s == report.metrics.t90_s  # repr() round-trips exactly
    assert dict(values)['in_position_stamp_ns'] == str(report.in_position_stamp_ns)
    with pytest.raises(ValueError, match='without'):
        parse_step_event({k: v for k, v in values if k != 'plan_id'})
    assert format_step_reply(parsed) == format_step_reply(report)


def test_step_results_are_the_numbers_of_the_step_event(stepped_axis):
    axis, _, _, _ = stepped_axis
    for report in axis.reports:
        event = dict(step_event_values(report))
        values = step_result_values(report)
        assert len(values) == len(STEP_RESULT_FIELDS) == len(set(STEP_RESULT_FIELDS))
        for name, value in zip(STEP_RESULT_FIELDS, values):
            text = event[name]  # every number of the record is a key of the event
            expected = {'True': 1.0, 'False': 0.0}.get(text)
            expected = float(text) if expected is None else expected
            assert value == expected or (math.isnan(value) and math.isnan(expected)), name
    # what a plot needs: the headline metrics by their SI names, no text and no stamps
    for name in ('t90_s', 'delay_s', 'settling_time_s', 'steady_state_error_rms_m', 'resolved',
                 'shift_m', 'size_m'):
        assert name in STEP_RESULT_FIELDS
    assert not [n for n in STEP_RESULT_FIELDS if n.endswith('_ns') or n.endswith('_note')]
    assert 'controller' not in STEP_RESULT_FIELDS and 'kind' not in STEP_RESULT_FIELDS


def test_sample_buffer_counts_gaps_and_duplicates_and_grows():
    buf = SampleBuffer(PERIOD_NS, capacity=4)
    for k in (0, 1, 2, 5, 5, 6):
        buf.append(k * PERIOD_NS, float(k))
    assert (buf.received, buf.missing, buf.duplicates, len(buf)) == (5, 2, 1, 5)
    assert buf.append(3 * PERIOD_NS, 0.0) is None
    assert buf.count(PERIOD_NS, 6 * PERIOD_NS) == 3
    buf.discard_before(5 * PERIOD_NS)
    t, y = buf.view()
    assert list(t) == [5 * PERIOD_NS, 6 * PERIOD_NS] and list(y) == [5.0, 6.0]
    assert buf.mean_since(6 * PERIOD_NS) == 6.0
    for k in range(7, 100):
        buf.append(k * PERIOD_NS, float(k))
    assert len(buf) == 95 and buf.last_ns == 99 * PERIOD_NS


def test_format_length_picks_a_readable_unit():
    assert format_length(25e-9, True) == '+25.0 nm'
    assert format_length(-2.5e-5, True) == '-25.000 um'
    assert format_length(0.05) == '50.0000 mm'


def test_new_settings_wait_for_the_running_job():
    axis = Axis(config(**{'sequencer.steps': 2, 'sequencer.dwell_s': 0.1}))
    axis.run(0.05)
    axis.start('start_run')
    changed = with_overrides(axis.cfg, {'sequencer.dwell_s': 0.2, 'sequencer.lead_s': 0.2})
    axis.seq.configure(changed.shared, changed.sequencer)
    assert axis.seq.config.dwell_s == 0.1  # the plan keeps its own timing
    done = axis.until_finished()
    assert [r.window_end_ns - r.command_stamp_ns for r in done.reports] == [200 * PERIOD_NS] * 2
    assert axis.seq.config.dwell_s == 0.2 and axis.seq.lead_ns == 400 * PERIOD_NS


def test_disabled_output_refuses_requests_and_ends_a_job():
    axis = Axis(config())
    axis.run(0.05)
    axis.seq.set_output_enabled(False)
    with pytest.raises(CommandRejectedError, match='output is disabled'):
        axis.seq.start_step(+1)
    axis.seq.set_output_enabled(True)
    axis.start('start_run')
    axis.run(0.1)
    actions = axis.seq.set_output_enabled(False)
    assert isinstance(actions[-1], JobFinished) and not axis.seq.busy
    assert 'the driver disabled its output' in actions[-1].message


def test_after_an_enable_change_the_next_job_starts_from_the_measured_position():
    axis = Axis(config())
    axis.run(0.05)
    axis.start('start_move', 5e-6)
    axis.until_finished()
    assert axis.seq.current_setpoint_m() == 5e-6  # the last target handed out
    # the output goes off and on; meanwhile the encoder was zeroed (the carriage reads ~0)
    axis.seq.set_output_enabled(True)
    axis.seq.set_output_enabled(False)
    for k in range(100):
        axis.seq.on_sample(axis.k * PERIOD_NS, 1e-9 * (k % 3))
        axis.k += 1
    axis.seq.set_output_enabled(True)
    assert abs(axis.seq.current_setpoint_m()) < 3e-9  # not 5 um: no micrometre jump
    started, actions = axis.seq.start_step(+1)
    targets = [a.target_m for a in actions if isinstance(a, SetpointCommand)]
    assert targets and abs(targets[0] - 25e-9) < 3e-9


def test_targets_are_checked_in_machine_coordinates_after_set_zero():
    # issue 13 finding 3: after ~/set_zero at 50 mm the sequencer checked targets in encoder
    # coordinates while the driver trips in machine coordinates (limits +-0.1 m)
    axis = Axis(config())
    axis.run(0.05)
    axis.seq.zero_offset_m = 0.05                    # the driver's offset, from joint_states
    with pytest.raises(CommandRejectedError, match='outside the travel limits'):
        axis.seq.start_move(0.06)                    # machine 0.11 m: beyond +0.1 m
    axis.start('start_move', -0.1)                   # machine -0.05 m: inside

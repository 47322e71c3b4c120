"""Steps of a recorded run: from events or set-points, metrics recomputed, Delta-t, time bases."""

from dataclasses import replace
import math
from pathlib import Path

from friction_drive_axis.analysis.recorded import load_run
from friction_drive_axis.analysis.steps import analyze_run, COMPARED_FIELDS
from friction_drive_axis.analysis.time_bases import segments
from friction_drive_axis.bag.bag_folder import Recording
from friction_drive_axis.bag.metadata_yaml import QosProfile
from friction_drive_axis.bag.reader import BagReader
from friction_drive_axis.core.config.params_file import load_params_file
from friction_drive_axis.core.config.recorder import RecorderConfig
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.simulation.study import run_case, with_controller
from friction_drive_axis.core.steps.plans import make_plan, PlannedStep, StepPlan
from friction_drive_axis.errors import BagError
from friction_drive_axis.nodes.sequencer.sequencer import StepSequencer
import numpy as np
import pytest
from simulated_bag import write_simulated_bag

CONFIG = load_params_file(Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml')
SIZES = (25e-9, 25e-9, -25e-9, 25e-9)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('bags')
    plan = make_plan(SIZES, 0.3, start_s=0.2)
    out = {}
    for controller in ('pid', 'pid+imc'):
        path = root / controller.replace('+', '_')
        write_simulated_bag(path, CONFIG, plan, controller)
        out[controller] = load_run(path)
    return plan, out


def same(a, b):
    return all((getattr(a, n) == getattr(b, n)) or (
        isinstance(getattr(a, n), float) and math.isnan(getattr(a, n))
        and math.isnan(getattr(b, n))) for n in COMPARED_FIELDS)


def test_recomputed_metrics_equal_the_live_ones(bags):
    _, runs = bags
    for controller, run in runs.items():
        analysis = analyze_run(run, nominal=False)
        assert analysis.source == 'step_events'
        assert [s.controller for s in analysis.steps] == [controller] * len(SIZES)
        assert all(s.live is not None and not s.mismatches() for s in analysis.steps)
        assert [s.metrics.index for s in analysis.steps] == [0, 1, 2, 3]
        assert analysis.steps[2].metrics.first_after_reversal


def test_steps_from_setpoints_give_the_same_windows_and_metrics(bags):
    _, runs = bags
    for controller, run in runs.items():
        live = analyze_run(run, nominal=False).steps
        found = analyze_run(run, ignore_events=True, nominal=False)
        assert found.source == 'setpoints'
        assert [(s.time_ns, s.window_end_ns, s.size_m, s.target_m, s.kind, s.controller)
                for s in found.steps] == [(s.time_ns, s.window_end_ns, s.size_m, s.target_m,
                                           'run', controller) for s in live]
        for a, b in zip(found.steps, live):
            assert same(a.metrics, b.live)


def test_delta_t_equals_simulate(bags):
    plan, runs = bags
    for controller, run in runs.items():
        expected = [m.delay_s for m in run_case(CONFIG, plan, controller).metrics]
        got = [s.metrics.delay_s for s in analyze_run(run).steps]
        # simulate, the sequencer and the analysis of a bag all time samples with ns_to_s
        np.testing.assert_array_equal(got, expected)  # bit for bit, nan where undefined
        assert sum(math.isfinite(d) for d in got) >= (4 if controller == 'pid+imc' else 2)
    pid = analyze_run(runs['pid']).summaries()['pid']['median_delay_s']
    imc = analyze_run(runs['pid+imc']).summaries()['pid+imc']['median_delay_s']
    assert imc < 0.2 * pid


def test_single_step_window_replays_the_sequencer(tmp_path):
    """A ~/step_forward from the held position: the core sequencer against the set-points."""
    cfg = with_controller(CONFIG, 'pid+imc')
    period = cfg.shared.period_ns
    seq = StepSequencer(cfg.shared, cfg.sequencer)
    start_ns = 200_000_000 - seq.lead_ns  # the request: the step lands at 0.2 s
    pre = simulate(cfg, make_plan([25e-9], 1.0, start_s=0.2))  # the held position before
    ticks = np.arange(pre.ticks) * period
    hold = np.mean(pre.y_m[(ticks > start_ns - 10_000_000) & (ticks <= start_ns)])
    step = PlannedStep(0, 200_000_000, 25e-9, hold + 25e-9)
    plan = StepPlan(hold, 1_000_000_000, (step,))
    run = simulate(cfg, plan)
    reports = []
    for k in range(run.ticks):
        t = k * period
        for action in seq.on_sample(t, float(run.y_m[k])):
            if type(action).__name__ == 'StepReport':
                reports.append(action)
        if t == start_ns:
            started, _ = seq.start_step(+1)
            assert started.first_stamp_ns == step.time_ns
    (report,) = reports
    assert report.target_m == step.target_m and report.size_m == 25e-9
    write_simulated_bag(tmp_path / 'single', cfg, plan, 'pid+imc', events=False)
    found = analyze_run(load_run(tmp_path / 'single'), nominal=False)
    (got,) = found.steps
    assert found.source == 'setpoints' and got.kind == 'step' and got.size_m == 25e-9
    assert got.window_end_ns == report.window_end_ns < step.time_ns + 1_000_000_000
    assert same(got.metrics, report.metrics)


def test_time_base_restart_splits_the_recording(tmp_path, bags):
    """Two runs of the driver in one bag (its stamps restart at 0): steps stay apart."""
    plan, _ = bags
    parts = []
    for controller in ('pid', 'pid+imc'):
        path = tmp_path / controller.replace('+', '_')
        write_simulated_bag(path, CONFIG, plan, controller)
        parts.append(path)
    rec = Recording(tmp_path / 'merged', RecorderConfig())
    offset = 0
    for path in parts:
        with BagReader(path) as reader:
            last = 0
            for topic, log, _, data in reader.messages():
                state = rec.topics.get(topic.name) or rec.add_topic(topic.name, topic.type_name,
                                                                    [QosProfile()])
                rec.write(state, data, log + offset)
                last = log
            for name, data in reader.metadata:
                if name != 'rosbag2' and offset == 0:
                    rec.add_metadata(name, data)
        offset += last + 10**9
    rec.close()
    run = load_run(tmp_path / 'merged')
    assert len(segments(run.joint_states.stamp_ns)) == 2
    analysis = analyze_run(run, nominal=False)
    assert [s.segment for s in analysis.steps] == [0] * 4 + [1] * 4
    assert [s.controller for s in analysis.steps] == ['pid'] * 4 + ['pid+imc'] * 4
    assert all(not s.mismatches() for s in analysis.steps)
    again = analyze_run(run, ignore_events=True, nominal=False)
    assert [s.controller for s in again.steps] == ['pid'] * 4 + ['pid+imc'] * 4
    assert all(same(a.metrics, b.live) for a, b in zip(again.steps, analysis.steps))


def test_runs_without_configuration_or_samples_are_refused(bags):
    _, runs = bags
    run = runs['pid']
    with pytest.raises(BagError, match='no usable configuration'):
        analyze_run(type(run)(**{**run.__dict__, 'config': None}))
    empty = run.joint_states.__class__.empty(('position', 'velocity', 'effort'))
    with pytest.raises(BagError, match='no joint_states'):
        analyze_run(type(run)(**{**run.__dict__, 'joint_states': empty}))


def test_live_parameter_changes_apply_from_the_next_plan_on(bags):
    from dataclasses import replace
    from friction_drive_axis.analysis.parameter_changes import ParameterChange
    from friction_drive_axis.core.config.params_file import with_overrides
    _, runs = bags
    run = runs['pid']
    first_log = int(run.joint_states.log_ns[0])
    last_log = int(run.joint_states.log_ns[-1])
    baseline = analyze_run(run).steps

    def equal(a, b):  # (nan != nan: compare field by field)
        return len(a) == len(b) and all(
            same(x.metrics, y.metrics) and np.array_equal(x.metrics.delay_s, y.metrics.delay_s,
                                                          equal_nan=True) for x, y in zip(a, b))
    softer = {'controller.pid.kp_n_per_m': 1.5e5}
    expected = analyze_run(replace(run, config=with_overrides(run.config, softer))).steps
    assert not equal(expected, baseline)

    def with_change(log_ns, node='/axis/axis_controller', name='pid.kp_n_per_m', value=1.5e5):
        return replace(run, parameter_changes=[ParameterChange(log_ns, node, name, value)])
    # set before the plan (ros2 param set, then ~/run): the re-simulation uses the new gain
    before = analyze_run(with_change(first_log - 1))
    assert equal(before.steps, expected)
    # after the run, on another axis, or the per-step IMC switch: nothing changes
    for change in (with_change(last_log + 1),
                   with_change(first_log - 1, node='/other/axis_controller'),
                   with_change(first_log - 1, name='imc.enabled', value=True)):
        assert equal(analyze_run(change).steps, baseline)
    # during the plan: measured with the values at its start, and said so
    during = analyze_run(with_change((first_log + last_log) // 2))
    assert equal(during.steps, baseline)
    assert any('pid.kp_n_per_m changed' in n for n in during.notes)
    # a value the schema refuses is skipped with a note
    bad = analyze_run(with_change(first_log - 1, value=-1.0))
    assert equal(bad.steps, baseline)
    assert any('skipped' in n and 'kp_n_per_m' in n for n in bad.notes)


def test_true_metrics_come_from_the_recorded_true_state(bags):
    """A bag of the sim backend holds ~/sim/true_state: the true metrics equal simulate's."""
    plan, runs = bags
    for controller, run in runs.items():
        assert len(run.true_state) == len(run.joint_states)
        expected = run_case(CONFIG, plan, controller).metrics
        got = [s.metrics for s in analyze_run(run).steps]
        for name in ('true_t50_s', 'true_delay_s', 'true_overshoot_m', 'true_settling_time_s',
                     'true_steady_state_error_mean_m', 'true_jitter_rms_m'):
            np.testing.assert_array_equal([getattr(m, name) for m in got],
                                          [getattr(m, name) for m in expected], err_msg=name)
        assert all(0.0 < m.true_jitter_rms_m < 5e-9 for m in got)
    # without the topic (a real axis): the true metrics are unknown, the rest unchanged
    run = runs['pid+imc']
    blind = replace(run, true_state=type(run.true_state).empty(('position', 'velocity',
                                                                'friction')))
    steps = analyze_run(blind, nominal=False).steps
    assert all(math.isnan(s.metrics.true_jitter_rms_m) for s in steps)
    assert all(same(a.metrics, b.metrics) for a, b in zip(
        steps, analyze_run(run, nominal=False).steps))


def test_cut_and_faulted_steps_are_counted_and_left_out(bags):
    """A step aborted (its event says so) and one run while the output was off: both counted."""
    from friction_drive_axis.analysis.figures import run_figure
    from friction_drive_axis.analysis.recorded import Series, StatusRecord
    from friction_drive_axis.analysis.steps import disabled_spans
    from friction_drive_axis.analysis.time_bases import Signals
    _, runs = bags
    run = runs['pid+imc']
    first = analyze_run(run, nominal=False)
    js = run.joint_states
    # the output goes off 50 ms into step 3 (index 2) and back on after 100 ms
    t3 = first.steps[2].time_ns
    k = int(np.searchsorted(js.stamp_ns, t3 + 50_000_000))
    off, on = int(js.log_ns[k]), int(js.log_ns[k + 200])
    enabled = Series(np.array([0, off, on], np.int64), np.array([0, off, on], np.int64),
                     np.array([[1.0], [0.0], [1.0]]), ('enabled',))
    events = [replace(e, values={**e.values, 'aborted': 'True'}) if i == 0 else e
              for i, e in enumerate(run.step_events)]
    assert all(isinstance(e, StatusRecord) for e in events)
    analysis = analyze_run(replace(run, enabled=enabled, step_events=events), nominal=False)
    assert [(s.aborted, s.faulted) for s in analysis.steps] == [
        (True, False), (False, False), (False, True), (False, False)]
    s = analysis.summaries()['pid+imc']
    assert (s['steps'], s['aborted'], s['faulted'], s['complete']) == (4, 1, 1, 2)
    assert s['resolved'] <= 2 and s['n_t50_s'] <= 2
    sig = Signals(analysis.run, 0, len(js))
    [(begin, end)] = disabled_spans(analysis.run, sig)
    assert begin == js.stamp_ns[k] and end == js.stamp_ns[k + 200]
    assert run_figure(analysis) is not None  # the span is drawn


def test_unreadable_step_events_fall_back_to_the_set_points(bags):
    """Events of an older sequencer (other keys): the steps come from the set-points."""
    _, runs = bags
    run = runs['pid']
    old = [replace(e, values={k: v for k, v in e.values.items() if k != 'shift_m'})
           for e in run.step_events]
    analysis = analyze_run(replace(run, step_events=old), nominal=False)
    assert analysis.source == 'setpoints' and len(analysis.steps) == len(SIZES)
    assert any('found from the set-points' in n for n in analysis.notes)

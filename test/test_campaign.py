"""
The demo's campaign, shortened: bringup --campaign runs PID then PID + IMC and reports.

One size, two reverse steps per controller, through the real processes (driver, controller,
sequencer, recorder) and the services, then the bag analysis. The report files must exist and
metrics.json must show the IMC removing at least 90 % of PID's median pre-rolling delay.
"""

import json

from friction_drive_axis.cli import processes
from layout_refs import check_against_bag
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FIGURES = ('run.png', 'steps.png', 'compare.png', 'imc.png', 'timing.png')


def test_short_campaign_writes_the_report_and_the_imc_removes_the_delay(ros_graph, tmp_path):
    out = tmp_path / 'runs'
    proc = ros_graph.spawn([processes.find_executable('bringup'), '--campaign', '--localhost',
                            '--sizes', '25e-9', '--patterns', 'reverse', '--steps', '2',
                            '--dwell', '1.0', '--out', str(out), '--namespace', '/axis_demo'])
    code = proc.wait(timeout=360)
    text = ros_graph.output(proc)
    assert code == 0, text[-3000:]
    runs = list(out.iterdir())
    assert len(runs) == 1, runs
    run = runs[0]
    for name in ('campaign.mcap', 'metadata.yaml', 'report.html', 'metrics.json',
                 'params.yaml') + FIGURES:
        assert (run / name).is_file() and (run / name).stat().st_size > 0, name
    metrics = json.loads((run / 'metrics.json').read_text())
    assert metrics['delay_removed_fraction'] >= 0.90
    # the shipped Foxglove and PlotJuggler layouts plot what the demo's bag holds
    counts = check_against_bag(run / 'campaign.mcap', namespace='/axis_demo')
    # one numeric record per step event (the identification phase's steps included)
    assert counts['/axis_demo/step_results'] == \
        metrics['bag']['topics']['/axis_demo/step_events']['count'] >= len(metrics['steps'])
    summary = metrics['summary']
    assert summary['pid']['median_delay_s'] >= 0.100
    assert summary['pid+imc']['resolved_fraction'] == 1.0
    assert [c['pattern'] for c in metrics['campaign']['cases']] == ['reverse']
    # the sim driver's true state is recorded and the report takes the true metrics from it:
    # the IMC's price (the carriage's jitter at rest) next to its gain
    topics = metrics['bag']['topics']
    # (a reader matched after tick 0 misses the first samples: the driver publishes the true
    # state while someone listens, checked every 10 ms, and waits at tick 0 only for the
    # true-state readers it has discovered by then; the recorder's two subscriptions match and
    # stop independently, so either count may be the larger by a few hundred samples: once
    # truth 35619 against states 35406 on a loaded host)
    truth, states = (topics[f'/axis_demo/{t}']['count']
                     for t in ('axis_driver/sim/true_state', 'joint_states'))
    assert abs(truth - states) <= 0.1 * states, (truth, states)
    assert all(st['true_jitter_rms_m'] is not None and st['true_jitter_rms_m'] > 0.0
               for st in metrics['steps'])
    [case] = metrics['campaign']['cases']
    assert case['imc_true_jitter_rms_m'] > case['pid_true_jitter_rms_m'] > 0.0
    assert metrics['comparison']['delay_removed_fraction'] >= 0.90
    assert metrics['configuration']['imc_cutoff_hz'] == 300.0
    # every step's live metrics (the sequencer) equal the ones recomputed from the bag
    differing = [(st['plan_id'], st['step_id'], st['mismatches']) for st in metrics['steps']
                 if not st['matches_live']]
    assert metrics['live_comparison']['steps_with_live_metrics'] == 6  # 2 steps x 3 modes
    assert not differing, f'{differing}\n{text[-3000:]}'
    html = (run / 'report.html').read_text()
    assert html.count('data:image/png;base64,') >= len(FIGURES)
    assert 'IMC removes' in text and '[campaign] run 2/3: pid+imc' in text
    # the shipped default through the ROS loop: the delay removed without the IMC's jitter
    quiet = case['modes']['pid+friction']
    assert quiet['delay_removed_fraction'] >= 0.90
    assert quiet['true_jitter_rms_m'] < case['imc_true_jitter_rms_m']
    assert 'pid+friction' in metrics['summary'] and 'delta-t and jitter at rest per mode' in html
    assert 'IMC jit nm' in text and 'for a true jitter at rest of' in text
    # the identification phase: the plant FRF (nm, two bands; um) and the friction
    assert [f['injection'] for f in metrics['frf']] == ['force'] * 3
    small, large = metrics['frf'][0], metrics['frf'][2]
    assert small['motion_rms_m'] < 20e-9 < 1e-6 < large['motion_rms_m']
    assert small['plant_vs_sigma0']['median_abs_db'] < 1.0
    friction = metrics['friction']
    assert abs(friction['sigma0_n_per_m'] / friction['configured_sigma0_n_per_m'] - 1) < 0.1
    assert friction['rolling_resistance_identified']
    assert 'Frequency response' in html and 'Friction identification' in html
    assert (run / 'frf.png').stat().st_size > 10_000


def test_an_interrupted_campaign_says_so_reports_what_it_recorded_and_cleans_up(
        ros_graph, tmp_path):
    import os
    import signal
    import time
    out = tmp_path / 'runs'
    scratch = tmp_path / 'tmp'
    scratch.mkdir()
    ros_graph.env['TMPDIR'] = str(scratch)  # where the campaign's temporary folders go
    proc = ros_graph.spawn([processes.find_executable('bringup'), '--campaign', '--localhost',
                            '--sizes', '25e-9', '--patterns', 'reverse', '--steps', '4',
                            '--dwell', '1.0', '--out', str(out), '--namespace', '/axis_cut',
                            '--no-identify'],
                           own_group=True)
    deadline = time.monotonic() + 180
    while 'pid 25 nm reverse step 1/4' not in ros_graph.output(proc):
        assert proc.poll() is None and time.monotonic() < deadline, ros_graph.output(proc)
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: bringup's process group
    code = proc.wait(timeout=120)
    text = ros_graph.output(proc)
    assert code == 130, text[-3000:]
    assert 'campaign stopped: interrupted' in text and 'timeout' not in text.lower(), text[-3000:]
    assert 'Traceback' not in text, text[-3000:]
    (run,) = out.iterdir()
    for name in ('campaign.mcap', 'metadata.yaml', 'report.html', 'metrics.json', 'params.yaml'):
        assert (run / name).is_file(), name  # the bag closed, the report of what was recorded
    metrics = json.loads((run / 'metrics.json').read_text())
    assert 1 <= len(metrics['steps']) < 8
    assert not list(scratch.iterdir()), list(scratch.iterdir())  # no temporary folder left

"""The simulate and design_report command-line tools, run in-process."""

import json

from friction_drive_axis.cli import design_report, simulate
from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.simulation.closed_loop import SIGNALS, simulate as run
from friction_drive_axis.core.simulation.study import with_controller
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
from friction_drive_axis.share import config_path
import numpy as np
import pytest


def run_json(capsys, argv):
    assert simulate.main(argv + ['--json']) == 0
    return json.loads(capsys.readouterr().out)


def test_json_output_has_config_steps_and_summary(capsys):
    out = run_json(capsys, ['--pattern', 'reverse', '--steps', '2', '--dwell', '0.4'])
    assert out['config']['controller'] == 'pid+friction' and out['config']['rate_hz'] == 2000.0
    assert [s['direction'] for s in out['steps']] == [1, -1]
    assert all(s['resolved'] for s in out['steps'])
    assert out['summary']['median_delay_s'] < 0.03


def test_overrides_reach_the_run(capsys):
    out = run_json(capsys, ['--controller', 'pid', '--encoder', '1nm', '--friction', 'off',
                            '--rate', '5000', '--steps', '1', '--step', '50e-9', '--dwell',
                            '0.3', '--seed', '3'])
    cfg = out['config']
    assert (cfg['encoder_noise_std_m'], cfg['friction'], cfg['rate_hz'], cfg['seed']) == \
        (0.167e-9, 'none', 5000.0, 3)
    assert out['steps'][0]['size_m'] == 50e-9
    assert out['summary']['median_delay_s'] is None  # no friction: no Delta-t


@pytest.mark.parametrize('suffix', ['.npz', '.csv'])
def test_out_writes_every_tick(tmp_path, capsys, suffix):
    path = tmp_path / f'run{suffix}'
    assert simulate.main(['--steps', '1', '--dwell', '0.25', '--no-nominal', '--out',
                          str(path)]) == 0
    capsys.readouterr()
    if suffix == '.npz':
        data = np.load(path)
        t, y = data['t_s'], data['y_m']
        assert 'imc_estimate_n' in data.files
    else:
        table = np.genfromtxt(path, delimiter=',', names=True)
        t, y = table['t_s'], table['y_m']
    assert len(t) == 900 and t[1] - t[0] == pytest.approx(5e-4)
    assert y.max() > 20e-9


def test_table_output(capsys):
    assert simulate.main(['--steps', '1', '--dwell', '0.3']) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0].startswith('pid+friction at 2000 Hz (lockstep), Kp 0.236 N/um')
    assert 'IMC off, friction model sigma0 2 N/um' in lines[0] and 'DAC noise shaping' in lines[0]
    assert lines[1].split()[:3] == ['step', 'size', 't50'] and lines[2].split()[:2] == ['nm', 'ms']
    assert 'resolved' in out and 'median dt' in out and 'true jitter at rest' in out
    assert 'resolution floor' in out


@pytest.mark.parametrize('argv, needle', [(['--step', '0'], 'step_size_m'),
                                          (['--config', '/nonexistent.yaml'], 'nonexistent'),
                                          (['--dwell', '-1'], 'dwell_s')])
def test_bad_input_is_one_sentence_and_exit_2(capsys, argv, needle):
    assert simulate.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and err[0].startswith('simulate: ')


def test_design_report(capsys):
    assert design_report.main([]) == 0
    assert 'peak Hertz pressure' in capsys.readouterr().out
    assert design_report.main(['--json']) == 0
    rows = json.loads(capsys.readouterr().out)
    assert any(r['equation'] == '9' for r in rows)
    assert design_report.main(['--config', '/nonexistent.yaml']) == 2


def test_out_file_holds_exactly_the_closed_loop_run(tmp_path, capsys):
    # what test_lockstep_exact.py compares the ROS run with is what `simulate --out` writes
    out = tmp_path / 'run.npz'
    run_json(capsys, ['--pattern', 'reverse', '--step', '25e-9', '--steps', '3', '--dwell', '0.3',
                      '--start', '0.1', '--seed', '7', '--no-nominal', '--out', str(out)])
    config = with_overrides(load_params_file(config_path('axis_sim.yaml')),
                            {'driver.plant.seed': 7})
    expected = run(with_controller(config, 'pid+friction'),
                   make_plan(step_sizes('reverse', 25e-9, 3), 0.3, start_s=0.1))
    written = np.load(out)
    assert sorted(written.files) == sorted(SIGNALS)
    for name in SIGNALS:
        assert written[name].tobytes() == expected.signals[name].tobytes(), name


def test_a_reader_that_stops_early_ends_simulate_quietly():
    # ``simulate | head -1``: the pipe closes after the first line
    import subprocess
    import sys
    proc = subprocess.Popen([sys.executable, '-m', 'friction_drive_axis.cli.simulate',
                             '--steps', '40', '--dwell', '0.05'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.readline()
    proc.stdout.close()
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err.decode()
    assert b'Traceback' not in err and b'BrokenPipe' not in err, err.decode()

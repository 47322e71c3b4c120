"""analyze_bag: table, JSON, CSV, figures, HTML, --compare, truncated and bad files."""

import io
import json
from pathlib import Path

from friction_drive_axis.cli import analyze_bag
from friction_drive_axis.core.config.params_file import load_params_file
from friction_drive_axis.core.steps.plans import make_plan
from mcap.writer import Writer
import pytest
from simulated_bag import write_simulated_bag

CONFIG = load_params_file(Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml')
PNG = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('cli_bags')
    # a 1 s dwell as in the README tables: PID's steps must be measurably complete enough to
    # be significant (with 0.3 s its creep over a 60 ms steady state is not a resolved move)
    plan = make_plan((25e-9, -25e-9, 25e-9), 1.0, start_s=0.2)
    write_simulated_bag(root / 'pid', CONFIG, plan, 'pid')
    write_simulated_bag(root / 'imc', CONFIG, plan, 'pid+imc')
    return root


def run(capsys, *argv):
    code = analyze_bag.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_table_and_json(bags, capsys):
    code, out, err = run(capsys, bags / 'imc')
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith('configuration: sim backend, 2000 Hz lockstep, Kp 0.236 N/um')
    assert 'IMC order 2 at 300 Hz' in lines[0] and 'encoder 16nm' in lines[0]
    assert lines[1].split()[:5] == ['plan', 'step', 'ctrl', 'cut', 'size']
    assert len([line for line in lines if line.strip().endswith('same')]) == 3
    assert 'pid+imc: 3 steps; 3 significant, 3 accurate, 3 resolved; median' in out
    assert 'true jitter at rest' in out and 'resolution floor' in out
    code, out, err = run(capsys, bags / 'imc', '--json')
    data = json.loads(out)
    assert code == 0 and data['bag']['step_source'] == 'step_events'
    assert data['bag']['joint_states_samples'] == 6400 and data['bag']['closed']
    assert [s['matches_live'] for s in data['steps']] == [True] * 3
    assert all(0.0 < s['delay_s'] < 0.03 for s in data['steps'])
    assert data['live_comparison'] == {'steps_with_live_metrics': 3, 'steps_matching': 3}
    assert data['timing']['period_stamp']['p50_s'] == pytest.approx(5e-4)
    assert data['configuration']['imc_cutoff_hz'] == 300.0
    # the bag of the sim backend holds the true state: the true metrics come from it
    assert all(1e-10 < s['true_jitter_rms_m'] < 5e-9 and 0.0 < s['true_delay_s'] < 0.03
               for s in data['steps'])
    assert data['comparison'] is None  # one controller only
    floor = data['resolution_floor']
    assert floor['window_samples'] == 400 and 0.4e-9 < floor['configured_m'] < 0.7e-9
    assert 0.0 < floor['measured_m']['pid+imc'] < 2e-9
    code, out, _ = run(capsys, bags / 'imc', '--json', '--ignore-events')
    ignored = json.loads(out)
    assert ignored['bag']['step_source'] == 'setpoints'
    for a, b in zip(ignored['steps'], data['steps']):
        assert {k: a[k] for k in ('t50_s', 't90_s', 'settling_time_s', 'resolved')} == \
            {k: b['live'][k] for k in ('t50_s', 't90_s', 'settling_time_s', 'resolved')}


def test_csv_plots_and_self_contained_html(bags, tmp_path, capsys):
    code, _, err = run(capsys, bags / 'imc', '--csv', tmp_path / 'csv', '--plots',
                       tmp_path / 'png', '--html', tmp_path / 'r' / 'report.html')
    assert code == 0, err
    steps = (tmp_path / 'csv' / 'steps.csv').read_text().splitlines()
    assert len(steps) == 4 and 't50_s' in steps[0] and 'delay_s' in steps[0]
    assert 'pid+imc' in (tmp_path / 'csv' / 'summary.csv').read_text()
    pngs = sorted(p.name for p in (tmp_path / 'png').iterdir())
    assert pngs == ['imc.png', 'run.png', 'steps.png', 'timing.png']
    assert all((tmp_path / 'png' / p).read_bytes().startswith(PNG) for p in pngs)
    html = (tmp_path / 'r' / 'report.html').read_text()
    assert html.count('src="data:image/png;base64,') == 4
    assert 'http://' not in html and 'https://' not in html and '<link' not in html
    assert 'Loop timing' in html and '/axis/joint_states' in html


def test_compare_pid_against_pid_imc(bags, tmp_path, capsys):
    code, out, err = run(capsys, bags / 'pid', '--compare', bags / 'imc', '--json', '--plots',
                         tmp_path)
    assert code == 0, err
    data = json.loads(out)
    assert data['compare']['delay_removed_fraction'] > 0.9
    assert set(data['compare']['combined_summary']) == {'pid', 'pid+imc', 'all'}
    both = data['compare']['comparison']
    assert both['imc_true_jitter_rms_m'] > both['pid_true_jitter_rms_m'] > 0.0  # the price
    assert both['flags'] == [] and both['pid_steps'] == both['imc_steps'] == 3
    assert (tmp_path / 'compare.png').read_bytes().startswith(PNG)
    code, out, _ = run(capsys, bags / 'pid', '--compare', bags / 'imc')
    assert 'both bags: PID + IMC removes' in out and 'true jitter at rest' in out
    assert 'pid: 3 steps;' in out and 'pid+imc: 3 steps;' in out  # each bag's summary
    html = tmp_path / 'report.html'
    code, _, err = run(capsys, bags / 'pid', '--compare', bags / 'imc', '--html', html)
    assert code == 0, err
    text = html.read_text(encoding='utf-8')
    # a summary table per bag and one for both, not a sentence
    assert text.count('median true jitter at rest [nm] (n)') == 3 and 'Compared with' in text


def test_truncated_bag_is_read_with_a_warning(bags, tmp_path, capsys):
    (mcap,) = (bags / 'imc').glob('*.mcap')
    data = mcap.read_bytes()
    cut = tmp_path / 'killed.mcap'
    cut.write_bytes(data[:len(data) * 2 // 3])
    code, out, err = run(capsys, cut, '--json', '--no-nominal')
    assert code == 0
    assert 'warning:' in err and 'truncated' in err
    report = json.loads(out)
    assert report['bag']['truncated'] and not report['bag']['closed']
    assert 0 < report['bag']['joint_states_samples'] < 6400


def other_profile(path):
    buf = io.BytesIO()
    writer = Writer(buf)
    writer.start(profile='', library='test')
    writer.finish()
    path.write_bytes(buf.getvalue())


def test_bad_files_exit_2_with_one_sentence(tmp_path, capsys):
    (tmp_path / 'empty.mcap').write_bytes(b'')
    (tmp_path / 'text.mcap').write_text('hello\n')
    other_profile(tmp_path / 'plain.mcap')
    for name, words in (('empty.mcap', 'is empty'), ('text.mcap', 'not an MCAP file'),
                        ('plain.mcap', "profile ''"), ('missing.mcap', 'does not exist')):
        code, out, err = run(capsys, tmp_path / name)
        assert code == 2 and out == ''
        assert err.count('\n') == 1 and err.startswith('analyze_bag: ') and \
            err.rstrip().endswith('.'), err
        assert words in err


def test_namespace_and_progress(bags, capsys, monkeypatch):
    code, _, err = run(capsys, bags / 'imc', '--namespace', '/other')
    assert code == 2 and 'has no /other/joint_states' in err
    monkeypatch.setattr(analyze_bag, 'PROGRESS_MIN_BYTES', 1)
    code, _, err = run(capsys, bags / 'imc', '--namespace', 'axis', '--no-nominal')
    assert code == 0 and 'reading imc: 100.0 %' in err


def _chunk_offsets(data: bytes):
    """Return the byte offsets of the Chunk records of an MCAP file."""
    pos, out = 8, []
    while pos + 9 <= len(data):
        op, length = data[pos], int.from_bytes(data[pos + 1:pos + 9], 'little')
        if op == 0x06:
            out.append(pos)
        elif op == 0x0F:  # data end
            break
        pos += 9 + length
    return out


def test_a_bit_flipped_chunk_header_never_tracebacks(tmp_path, capsys):
    # every bit flip in the header of the first and a later chunk (opcode, length, times,
    # sizes, CRC, compression): the bag is read up to the damage or the damaged chunk is
    # skipped, each with a warning, or (nothing usable) one sentence and exit 2 -- never a
    # traceback or exit 1
    from friction_drive_axis.core.config.recorder import RecorderConfig
    plan = make_plan((25e-9, -25e-9), 0.3, start_s=0.1)
    write_simulated_bag(tmp_path / 'bag', CONFIG, plan, 'pid+imc',
                        recorder=RecorderConfig(chunk_size_bytes=20000))
    (mcap,) = (tmp_path / 'bag').glob('*.mcap')
    data = mcap.read_bytes()
    chunks = _chunk_offsets(data)
    assert len(chunks) > 5
    bad = tmp_path / 'bad.mcap'
    outcomes = set()
    for chunk in (chunks[0], chunks[3]):
        for offset in range(9 + 40):
            for bit in (0, 7):
                flipped = bytearray(data)
                flipped[chunk + offset] ^= 1 << bit
                bad.write_bytes(bytes(flipped))
                code, out, err = run(capsys, bad, '--no-nominal')
                assert code in (0, 2), (chunk, offset, bit, err)
                assert 'Traceback' not in err
                assert all(line.startswith('analyze_bag: ') for line in err.splitlines()), err
                if code == 2:
                    assert err.count('\n') == 1 and err.rstrip().endswith('.'), err
                outcomes.add(code)
    assert 0 in outcomes  # most flips leave a readable bag, read up to or around the damage


def test_non_utf8_metadata_yaml_is_a_warning_not_a_traceback(bags, tmp_path, capsys):
    import shutil
    copy = tmp_path / 'imc'
    shutil.copytree(bags / 'imc', copy)
    (copy / 'metadata.yaml').write_bytes(b'rosbag2_bagfile_information:\n  version: \xff\xfe\n')
    code, out, err = run(capsys, copy)
    assert code == 0 and 'Traceback' not in err, err
    assert 'metadata.yaml is not valid rosbag2 metadata' in err
    assert 'pid+imc: 3 steps; 3 significant, 3 accurate, 3 resolved; median' in out


def test_figure_series_are_decimated_to_their_end():
    import numpy as np
    from friction_drive_axis.analysis.figures import decimate
    t = np.arange(99493.0)  # not a multiple of the bin size: the tail is a bin of its own
    y = np.sin(t / 700.0)
    tt, yy = decimate(t, y)
    assert len(tt) <= 20002 and tt[-1] > t[-20] and np.all(np.diff(tt) >= 0)
    assert yy.max() == y.max() and yy.min() == y.min()

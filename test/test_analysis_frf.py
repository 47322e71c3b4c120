"""
Frequency responses from simulated bags (friction on), against the model, and their bad inputs.

The small-amplitude plant FRF is measured in two bands, as a stage builder would: 10-60 Hz with a
flat multisine and 60-500 Hz (a quarter of the servo rate) tilted by +1.2 (f^1.2). A single
wide-band multisine moves the carriage fast enough at its top lines that the Dahl element relaxes
at the bottom ones (a few degrees of extra lag below ~15 Hz), which the model linearised with
sigma0 does not have; split, each band stays within its linear range.
"""

from friction_drive_axis.analysis.frf import COHERENCE_MIN, frf_of_run
from friction_drive_axis.analysis.recorded import load_run
from friction_drive_axis.cli import analyze_bag
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.steps.plans import make_plan, step_sizes, StepPlan
import numpy as np
import pytest
from simulated_bag import write_simulated_bag

START_NS = 200_000_000
LOW = {'controller.excitation.f_min_hz': 10.0, 'controller.excitation.f_max_hz': 60.0,
       'controller.excitation.slope': 0.0, 'controller.excitation.force_amplitude_n': 0.02,
       'controller.excitation.lines': 20, 'controller.excitation.duration_s': 4.0}
HIGH = {'controller.excitation.f_min_hz': 60.0, 'controller.excitation.f_max_hz': 500.0,
        'controller.excitation.slope': 1.2, 'controller.excitation.force_amplitude_n': 0.6,
        'controller.excitation.lines': 20, 'controller.excitation.duration_s': 4.0}


def excited_bag(path, overrides, controller='pid+imc'):
    config = with_overrides(AxisConfig(), overrides)
    duration = config.controller.excitation.duration_s
    plan = StepPlan(0.0, START_NS + round((duration + 0.1) * 1e9), ())
    write_simulated_bag(path, config, plan, controller, events=False,
                        excitations=[(START_NS, True)])
    return frf_of_run(load_run(path))


@pytest.fixture(scope='module')
def small(tmp_path_factory):
    root = tmp_path_factory.mktemp('frf')
    return [excited_bag(root / 'low', LOW)[0], excited_bag(root / 'high', HIGH)[0]]


def test_small_amplitude_plant_matches_the_model_linearised_with_sigma0(small):
    freqs = np.concatenate([r.freqs_hz for r in small])
    coh = np.concatenate([r.responses['plant'].coherence for r in small])
    db = np.concatenate([r.model_error('plant_sigma0')[0] for r in small])
    deg = np.concatenate([r.model_error('plant_sigma0')[1] for r in small])
    assert freqs.min() == 10.0 and freqs.max() == 500.0
    # nanometre motion, inside pre-rolling (F_r / sigma0 = 1 um)
    assert all(r.motion_rms_m < 20e-9 for r in small)
    assert np.mean(coh >= COHERENCE_MIN) >= 0.8
    good = coh >= COHERENCE_MIN
    assert np.all(np.abs(db[good]) <= 1.0), np.max(np.abs(db[good]))
    within = (np.abs(db) <= 1.0) & (np.abs(deg) <= 5.0)
    # the lines that miss 5 deg are next to the pre-rolling resonance (~70 Hz; its damping
    # is the Dahl element's hysteresis, not in the linearised model) and at the band edge
    assert np.mean(within) >= 0.85, list(zip(freqs[~within], deg[~within]))
    # the rigid mass is far off at nanometre amplitudes
    rigid = np.concatenate([r.model_error('plant_rigid')[0] for r in small])
    assert np.median(np.abs(rigid)) > 3.0


def test_measured_loop_margins_match_the_model(small):
    high = small[1]
    measured, model = high.margins, high.model_margins['sigma0']
    assert measured.crossover_hz == pytest.approx(model.crossover_hz, rel=0.1)
    assert abs(measured.phase_margin_deg - model.phase_margin_deg) < 3.0
    # S + T = 1 at every line (both from the same spectra)
    s, t = small[0].responses['S'].values, small[0].responses['T'].values
    assert np.allclose(s + t, 1.0, atol=1e-9)


def test_large_amplitude_approaches_the_rigid_mass(tmp_path, small):
    big = excited_bag(tmp_path / 'big', {**LOW, 'controller.excitation.force_amplitude_n': 4.0,
                                         'controller.excitation.f_max_hz': 40.0})[0]
    assert big.motion_rms_m > 1e-6  # the contact rolls
    low = small[0]
    lines = np.isin(low.freqs_hz, big.freqs_hz)
    err_small = np.median(np.abs(low.model_error('plant_rigid')[0][lines]))
    err_big = np.median(np.abs(big.model_error('plant_rigid')[0]))
    assert err_big < 0.5 * err_small


def test_reference_excitation_gives_the_closed_loop(tmp_path):
    result = excited_bag(tmp_path / 'ref', {
        'controller.excitation.injection': 'reference', 'controller.excitation.slope': 0.0,
        'controller.excitation.reference_amplitude_m': 20e-9,
        'controller.excitation.f_max_hz': 200.0, 'controller.excitation.duration_s': 3.0})[0]
    assert result.injection == 'reference'
    model = result.model['L_sigma0']  # broken at the loop error: the IMC inside the plant
    for name, expected in (('L', model), ('T', model / (1.0 + model))):
        resp = result.responses[name]
        good = resp.coherence >= COHERENCE_MIN
        assert np.mean(good) > 0.7
        error = 20 * np.log10(np.abs(resp.values[good] / expected[good]))
        assert np.median(np.abs(error)) < 1.0, name


def test_a_bag_without_excitation_is_a_clear_error(tmp_path, capsys):
    config = AxisConfig()
    write_simulated_bag(tmp_path / 'steps', config,
                        make_plan(step_sizes('reverse', 25e-9, 2), 0.2, start_s=0.1))
    assert analyze_bag.main([str(tmp_path / 'steps'), '--frf']) == 2
    err = capsys.readouterr().err
    assert 'holds no excitation' in err and '~/excite' in err


def test_analyze_bag_frf_writes_json_csv_and_figure(tmp_path, capsys):
    excited_bag(tmp_path / 'bag', {**HIGH, 'controller.excitation.duration_s': 2.0})
    code = analyze_bag.main([str(tmp_path / 'bag'), '--frf', '--json', '--csv', str(tmp_path),
                             '--plots', str(tmp_path), '--html', str(tmp_path / 'frf.html')])
    assert code == 0
    import json
    data = json.loads(capsys.readouterr().out)
    assert data['frf'][0]['injection'] == 'force' and data['frf'][0]['margins']['crossover_hz'] > 0
    assert (tmp_path / 'frf.csv').read_text().count('\n') == len(data['frf'][0]['freqs_hz']) + 1
    assert (tmp_path / 'frf.png').stat().st_size > 10_000
    assert 'Frequency response' in (tmp_path / 'frf.html').read_text()

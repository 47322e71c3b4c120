"""
The tuner: a 60 Hz crossover goal, the loop measured on simulated bags against the prediction.

The goal is met on the design loop (the PID on the rigid plant). With friction on, the loop at
nanometre amplitudes is the small-signal one (the pre-rolling spring, the IMC as set): it is
measured with ``~/excite``'s force multisine and compared, at the measured lines, with the
tuner's model of it. The design loop itself is measured on the frictionless axis: with friction,
a motion large enough for the contact to roll through most of a 60 Hz cycle (tens of um) needs
more force than the DAC's 30 N.
"""

from friction_drive_axis.analysis.frf import frf_of_run
from friction_drive_axis.analysis.recorded import load_run
from friction_drive_axis.cli import tune as tune_cli
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import (load_params_files, to_params_tree,
                                                         with_overrides)
from friction_drive_axis.core.control.autotune import Goal
from friction_drive_axis.core.steps.plans import StepPlan
from friction_drive_axis.share import config_path
import pytest
from simulated_bag import write_simulated_bag
import yaml

EXCITE = {'controller.excitation.f_min_hz': 10.0, 'controller.excitation.f_max_hz': 500.0,
          'controller.excitation.slope': 1.2, 'controller.excitation.force_amplitude_n': 0.6,
          'controller.excitation.lines': 40, 'controller.excitation.duration_s': 4.0}


@pytest.fixture(scope='module')
def tuned():
    config = AxisConfig()
    fc = config.driver.plant.friction
    result = tune_cli.tune(config, Goal('crossover', 60.0), fc.initial_stiffness_n_per_m,
                           fc.rolling_resistance_n, config.shared.encoder.effective[0], [1],
                           workers=1)
    return config, result


def measure(path, config, result, overrides):
    """Simulate the tuned axis with a force excitation into a bag; return its FRF."""
    cfg = with_overrides(config.replace(controller=result['controller']), overrides)
    plan = StepPlan(0.0, 200_000_000 + round((cfg.controller.excitation.duration_s + 0.1) * 1e9),
                    ())
    write_simulated_bag(path, cfg, plan, 'pid+imc', events=False,
                        excitations=[(200_000_000, True)])
    return frf_of_run(load_run(path))[0]


def test_the_goal_is_met_on_the_design_loop_with_its_predictions(tuned):
    _, result = tuned
    assert result['design_margins']['crossover_hz'] == pytest.approx(60.0, rel=1e-4)
    assert 40.0 < result['design_margins']['phase_margin_deg'] < 60.0
    assert result['imc_cutoff_hz'] in [c['cutoff_hz'] for c in result['candidates']]
    assert all(c['median_delay_s'] < 0.02 for c in result['candidates'])  # IMC removes it


def test_measured_crossover_and_phase_margin_match_the_design_prediction(tuned, tmp_path):
    config, result = tuned
    frf = measure(tmp_path / 'nofriction', config, result,
                  {**EXCITE, 'driver.plant.friction.model': 'none'})
    predicted = result['design_margins']
    assert frf.margins.crossover_hz == pytest.approx(predicted['crossover_hz'], rel=0.1)
    assert abs(frf.margins.phase_margin_deg - predicted['phase_margin_deg']) < 3.0


def test_with_friction_the_small_signal_loop_matches_its_prediction(tuned, tmp_path):
    config, result = tuned
    frf = measure(tmp_path / 'friction', config, result,
                  {**EXCITE, 'controller.excitation.f_min_hz': 60.0,
                   'controller.excitation.lines': 20})
    predicted = frf.model_margins['sigma0']  # the tuned loop with the sigma0 spring, same lines
    assert frf.motion_rms_m < 20e-9
    assert frf.margins.crossover_hz == pytest.approx(predicted.crossover_hz, rel=0.1)
    assert abs(frf.margins.phase_margin_deg - predicted.phase_margin_deg) < 3.0


def test_the_overlay_loads_after_the_shipped_file(tuned, tmp_path):
    config, result = tuned
    path = tmp_path / 'tuned.yaml'
    path.write_text(yaml.safe_dump(tune_cli.overlay_tree(result)), encoding='utf-8')
    merged = load_params_files([config_path('axis_sim.yaml'), path])
    assert merged.controller.pid.kp_n_per_m == result['pid']['kp_n_per_m']
    assert merged.controller.imc.cutoff_hz == result['imc_cutoff_hz']
    assert merged.shared == load_params_files([config_path('axis_sim.yaml')]).shared
    assert to_params_tree(merged)['/**/axis_driver'] == to_params_tree(
        load_params_files([config_path('axis_sim.yaml')]))['/**/axis_driver']


def test_an_unreachable_goal_is_a_clear_error(capsys, tmp_path):
    assert tune_cli.main(['--crossover', '5000', '--out', str(tmp_path / 't.yaml')]) == 2
    assert 'crossover' in capsys.readouterr().err

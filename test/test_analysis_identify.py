"""Friction identification from the reverse steps of simulated bags, and its bad input."""

from friction_drive_axis.analysis.identify import friction_of_run
from friction_drive_axis.analysis.recorded import load_run
from friction_drive_axis.cli import analyze_bag
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
import pytest
from simulated_bag import write_simulated_bag

DEFAULT = AxisConfig().driver.plant.friction


@pytest.mark.parametrize('sigma0_factor, f_r_factor', [(1.3, 0.7), (0.7, 1.3)])
def test_sigma0_and_f_r_30_percent_off_are_recovered_within_10_percent(
        tmp_path, sigma0_factor, f_r_factor):
    sigma0 = DEFAULT.initial_stiffness_n_per_m * sigma0_factor
    f_r = DEFAULT.rolling_resistance_n * f_r_factor
    truth = with_overrides(AxisConfig(), {
        'driver.plant.friction.initial_stiffness_n_per_m': sigma0,
        'driver.plant.friction.rolling_resistance_n': f_r,
        # a stiffer contact needs a shorter sub-step (the config's bound on the trapezoidal
        # coupling's numerical damping: 229 us at sigma0 x 1.3)
        'driver.plant.substep_max_s': 1.25e-4})
    # micrometre reverse steps reach into the saturation of the pre-rolling curve
    write_simulated_bag(tmp_path / 'bag', truth,
                        make_plan(step_sizes('reverse', 2e-6, 6), 0.3, start_s=0.2))
    run = load_run(tmp_path / 'bag')
    # the analysis knows the defaults only (what a model file would say), not the truth
    est = friction_of_run(run, AxisConfig())
    assert est.sigma0_n_per_m == pytest.approx(sigma0, rel=0.1)
    assert est.rolling_resistance_n == pytest.approx(f_r, rel=0.1)
    assert est.rolling_resistance_identified and len(est.fits) == 5
    assert 0.0 < est.sigma0_std_n_per_m < 0.1 * sigma0
    assert est.configured_sigma0_n_per_m == DEFAULT.initial_stiffness_n_per_m


def test_nanometre_steps_give_sigma0_and_say_f_r_is_not_determined(tmp_path):
    write_simulated_bag(tmp_path / 'bag', AxisConfig(),
                        make_plan(step_sizes('reverse', 25e-9, 4), 0.3, start_s=0.2))
    est = friction_of_run(load_run(tmp_path / 'bag'))
    assert not est.rolling_resistance_identified
    assert est.sigma0_n_per_m == pytest.approx(DEFAULT.initial_stiffness_n_per_m, rel=0.5)


def test_analyze_bag_identify_prints_the_table_and_refuses_a_bag_without_reversals(
        tmp_path, capsys):
    write_simulated_bag(tmp_path / 'rev', AxisConfig(),
                        make_plan(step_sizes('reverse', 2e-6, 3), 0.3, start_s=0.2))
    assert analyze_bag.main([str(tmp_path / 'rev'), '--identify']) == 0
    out = capsys.readouterr().out
    assert 'sigma0 [N/um]' in out and 'configured' in out and 'F_r [N]' in out
    write_simulated_bag(tmp_path / 'stairs', AxisConfig(),
                        make_plan(step_sizes('staircase', 25e-9, 3), 0.2, start_s=0.1))
    assert analyze_bag.main([str(tmp_path / 'stairs'), '--identify']) == 2
    assert 'holds no reverse steps' in capsys.readouterr().err

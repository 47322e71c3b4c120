"""Parameter studies: the same results serially, on the local pool and on a Dask cluster."""

import math

from friction_drive_axis.cli import study
from friction_drive_axis.cli.sweep_runner import run_sweep
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.simulation.sweep import METRICS, run_serial, Sweep
from friction_drive_axis.errors import ConfigurationError
import pytest

SWEEP = Sweep(AxisConfig(), (('controller.imc.cutoff_hz', (100.0, 300.0)),
                             ('shared.dac_bits', (14, 16)), ('driver.plant.seed', (1, 2))),
              {'step_m': 25e-9, 'pattern': 'reverse', 'steps': 2, 'dwell_s': 0.2,
               'controller': 'pid+imc'})


def equal(u, v) -> bool:
    return u == v or (isinstance(u, float) and math.isnan(u) and math.isnan(v))


def same(a, b) -> bool:
    """Tell whether two result lists are equal value for value (nan equal to nan)."""
    return len(a) == len(b) and all(x.keys() == y.keys() and all(equal(x[k], y[k]) for k in x)
                                    for x, y in zip(a, b))


@pytest.fixture(scope='module')
def serial():
    return run_serial(SWEEP, SWEEP.cases())


def test_cases_are_the_product_and_metrics_react_to_the_axes(serial):
    assert len(serial) == 8 and [r['driver.plant.seed'] for r in serial[:2]] == [1, 2]
    assert all(set(METRICS) <= set(r) for r in serial)
    low, high = serial[0], serial[4]  # 100 Hz against 300 Hz, same DAC and seed
    assert low['median_delay_s'] > high['median_delay_s']     # a low cut-off leaves delay
    assert low['true_jitter_m'] < high['true_jitter_m']       # and less noise
    assert serial[0] != serial[1]                             # seeds differ


def test_the_pool_gives_the_serial_results(serial):
    assert same(run_sweep(SWEEP, workers=2), serial)


def test_a_local_dask_cluster_gives_the_pool_results(serial):
    distributed = pytest.importorskip('distributed')
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                  dashboard_address=None) as cluster:
        results = run_sweep(SWEEP, scheduler=cluster.scheduler_address)
    assert same(results, serial)


def test_bad_axes_fail_before_anything_runs(capsys, tmp_path):
    with pytest.raises(ConfigurationError, match='imc.cutoff_hz'):
        Sweep(AxisConfig(), (('controller.imc.cutoff_hz', (900.0,)),)).check()
    assert study.main(['--set', 'nonsense.key=1']) == 2
    assert 'nonsense.key' in capsys.readouterr().err
    code = study.main(['--set', 'controller.imc.cutoff_hz=150,300', '--steps', '2', '--dwell',
                       '0.2', '--workers', '1', '--csv', str(tmp_path / 's.csv'),
                       '--plot', str(tmp_path / 's.png')])
    assert code == 0
    assert (tmp_path / 's.csv').read_text().count('\n') == 3
    assert (tmp_path / 's.png').stat().st_size > 10_000

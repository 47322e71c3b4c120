"""
The paper's headline on the simulated axis, with the shipped defaults (16 nm encoder, 2 kHz).

PID alone shows the pre-rolling delay Delta-t on 25 and 50 nm steps; PID + IMC removes most of
it and resolves every step inside the encoder's noise band; a 2 nm step is below the ~8 nm
3-sigma floor and must be reported unresolved.
"""

from pathlib import Path

from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.simulation.study import delay_removed_fraction, run_case
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
import numpy as np
import pytest

CONFIG = load_params_file(Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml')
CASES = [(p, s) for p in ('staircase', 'reverse') for s in (25e-9, 50e-9)]


def plan(pattern, size, steps=6):
    return make_plan(step_sizes(pattern, size, steps), CONFIG.sequencer.dwell_s, start_s=0.2)


@pytest.fixture(scope='module')
def studies():
    return {case: {c: run_case(CONFIG, plan(*case), c) for c in ('pid', 'pid+imc')}
            for case in CASES}


@pytest.mark.parametrize('case', CASES, ids=[f'{p}-{s * 1e9:.0f}nm' for p, s in CASES])
def test_pid_shows_the_delay_and_imc_removes_it(studies, case):
    pid, imc = studies[case]['pid'], studies[case]['pid+imc']
    assert pid.summary['median_delay_s'] >= 0.100
    assert delay_removed_fraction(pid, imc) >= 0.90


@pytest.mark.parametrize('case', CASES, ids=[f'{p}-{s * 1e9:.0f}nm' for p, s in CASES])
def test_imc_resolves_every_step_with_sub_nm_mean_error(studies, case):
    imc = studies[case]['pid+imc']
    assert all(m.resolved for m in imc.metrics)
    assert all(abs(m.steady_state_error_mean_m) < 1e-9 for m in imc.metrics)
    sizes = step_sizes(case[0], case[1], 6)
    assert [m.direction for m in imc.metrics] == [1 if s > 0 else -1 for s in sizes]


def test_two_nanometre_steps_are_not_resolved_with_the_16nm_encoder():
    case = run_case(CONFIG, plan('reverse', 2e-9, 4), 'pid+imc', with_nominal=False)
    assert not any(m.resolved for m in case.metrics)


def test_same_seed_is_bit_identical_and_another_seed_differs():
    p = plan('reverse', 25e-9, 2)
    a, b = simulate(CONFIG, p), simulate(CONFIG, p)
    for name in ('y_m', 'command_n', 'applied_n', 'x_true_m', 'imc_estimate_n'):
        assert np.array_equal(a.signals[name], b.signals[name]), name
    c = simulate(with_overrides(CONFIG, {'driver.plant.seed': 2}), p)
    assert not np.array_equal(a.y_m, c.y_m)

"""
PID + IMC with commands one to three periods late at random (``simulate --late 0.3,0.05``).

Against the same realtime run with every command one period late: the loop stays stable, every
25 nm step of a reverse plan is resolved, the true jitter at rest stays within 1.3 x and the IMC
still removes at least 90 % of PID's Delta-t (the issue's goals for separate processes, whose
driver plays the commands out ``command_delay_samples`` = 2 periods late and pays a later one
back).
"""

from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.simulation.closed_loop import LateCommands
from friction_drive_axis.core.simulation.study import delay_removed_fraction, run_case
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
from friction_drive_axis.share import config_path
import numpy as np
import pytest

DWELL_S = 1.0
PLAN = make_plan(step_sizes('reverse', 25e-9, 6), DWELL_S, start_s=0.2)
#: the issue's delay model: 30 % of the commands two periods late, 5 % three
LATE = (0.3, 0.05)


@pytest.fixture(scope='module')
def config():
    """Return the shipped file in ``clock_mode: realtime`` (separate processes' playout)."""
    return with_overrides(load_params_file(config_path('axis_sim.yaml')),
                          {'shared.clock_mode': 'realtime'})


@pytest.mark.parametrize('seed', [12, 3])
def test_pid_imc_with_late_commands_stays_stable_and_keeps_its_gain(config, seed):
    late = LateCommands(*LATE, seed=seed)
    assert config.shared.command_delay == 2  # what separate processes resolve -1 to
    on_time = run_case(config, PLAN, 'pid+imc')
    imc = run_case(config, PLAN, 'pid+imc', late=late)
    pid = run_case(config, PLAN, 'pid', late=late)
    # the delays happened: about the asked fractions of the commands were late
    arrivals = np.asarray(late.arrivals(1000)) - np.arange(1000)
    assert 0.25 < np.mean(arrivals >= 2) < 0.45
    # stable: every step resolved, the position never far from the plan's targets
    assert imc.summary['resolved_fraction'] == 1.0, imc.summary
    targets = np.array([s.target_m for s in PLAN.steps])
    assert np.max(np.abs(imc.result.y_m)) < np.max(np.abs(targets)) + 50e-9
    # the metrics' one definition (core.steps.rest.jitter_at_rest_m), median over the steps
    jitter = 'median_true_jitter_rms_m'
    assert imc.summary[jitter] <= 1.3 * on_time.summary[jitter], (imc.summary[jitter],
                                                                  on_time.summary[jitter])
    assert delay_removed_fraction(pid, imc) >= 0.90, delay_removed_fraction(pid, imc)

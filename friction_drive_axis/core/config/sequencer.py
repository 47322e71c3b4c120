"""The step sequencer node (``step_sequencer``), offline step plans and the step metrics."""

from dataclasses import dataclass
import math
from typing import Tuple

from friction_drive_axis.core.config.schema import param, Section, section
from friction_drive_axis.errors import ConfigurationError


@dataclass(frozen=True)
class MetricsConfig(Section):
    """How step metrics are computed (shared by simulate, the sequencer and analyze_bag)."""

    baseline_s: float = param(0.02, 'Pre-step window whose mean is the step origin (>= 10 ms)',
                              unit='s', low=0.01, high=10.0)
    before_window_s: float = param(0.2, 'Window before the first step of a plan or a single '
                                   'step whose mean its move is measured from (later steps: '
                                   'the previous steady state)', unit='s', low=0.01, high=10.0)
    transient_smoothing_s: float = param(0.005, 'Centred moving average applied before the '
                                         'crossing, settling, in-position and overshoot '
                                         'metrics of the measured position (0 = raw)',
                                         unit='s', low=0.0, high=1.0)
    settle_window_m: float = param(0.0, 'Noise floor of the measured settling band max(10 % '
                                   'of the step, floor); 0 = 3 sigma_enc / sqrt(samples '
                                   'averaged by the transient smoothing)', unit='m', low=0.0,
                                   high=1e-2)
    true_settle_window_m: float = param(2e-9, 'Floor of the true-position settling band '
                                        'max(10 % of the step, floor)', unit='m', low=0.0,
                                        high=1e-2)
    in_position_window_m: float = param(0.0, 'Absolute in-position window on top of the '
                                        'settling band (in position: within min(band, window) '
                                        "for in_position_dwell_s); 0 = the band's noise floor",
                                        unit='m', low=0.0, high=1e-2)
    in_position_dwell_s: float = param(0.05, 'Time the smoothed position must stay inside the '
                                       'in-position window (shorter: the overshoot swing of '
                                       'PID + IMC passes for in position)', unit='s', low=0.0,
                                       high=10.0)
    steady_state_fraction: float = param(0.2, 'Final fraction of the dwell used for the '
                                         'steady state', low=0.01, high=1.0)
    significance_alpha: float = param(0.01, 'Level of the one-sided Welch test that a step '
                                      'moved the mean position in its direction', low=1e-6,
                                      high=0.5)
    significance_batches: int = param(5, 'Batches each window is cut into for the batch-means '
                                      'standard error of its mean (fewer: robust to slower '
                                      'correlations, less power)', low=2, high=1000)
    significance_batch_min_s: float = param(0.03, 'Shortest batch: a shorter window is cut '
                                            'into fewer batches (at least 2)', unit='s',
                                            low=0.0, high=10.0)
    accuracy_fraction: float = param(0.1, 'Accurate: |steady-state mean - target| <= max(this '
                                     'fraction of the step, accuracy_standard_errors SE)',
                                     low=0.0, high=1.0)
    accuracy_standard_errors: float = param(3.0, 'Standard errors of the steady-state mean '
                                            'allowed by accurate', low=0.0, high=100.0)

    def smoothing_samples(self, dt_s: float) -> int:
        """Return the samples averaged by the transient smoothing (odd; 1 = raw)."""
        half = round(self.transient_smoothing_s / dt_s) // 2
        return 2 * half + 1 if half >= 1 else 1

    def noise_floor_m(self, noise_std_m: float, dt_s: float) -> float:
        """Return the settling band's noise floor: settle_window_m or 3 sigma / sqrt(n_avg)."""
        return self.settle_window_m or 3.0 * noise_std_m / math.sqrt(self.smoothing_samples(dt_s))

    @property
    def history_s(self) -> float:
        """Return how far before its first step a plan's metrics reach back [s]."""
        return max(self.baseline_s, self.before_window_s)

    def min_batch_samples(self, dt_s: float) -> int:
        """Return the samples of the shortest batch of the batch-means standard error."""
        return max(1, round(self.significance_batch_min_s / dt_s))

    def in_position_m(self, noise_std_m: float, dt_s: float) -> float:
        """Return the absolute in-position window: in_position_window_m or the noise floor."""
        return self.in_position_window_m or self.noise_floor_m(noise_std_m, dt_s)


@dataclass(frozen=True)
class SequencerConfig(Section):
    """The step sequencer node (``step_sequencer``) and offline step plans."""

    pattern: str = param('staircase', 'Plan pattern',
                         choices=('staircase', 'reverse', 'updown', 'custom'))
    step_size_m: float = param(25e-9, 'Step size', unit='m', low=1e-12, high=1e-2)
    steps: int = param(6, 'Steps in the plan (updown: steps up, then as many down)',
                       low=1, high=10000)
    dwell_s: float = param(1.0, 'Time from one step to the next', unit='s', low=0.01,
                           high=1000.0)
    custom_steps_m: Tuple[float, ...] = param((), 'Signed step sizes for pattern "custom"',
                                              unit='m', low=-1e-2, high=1e-2)
    target_m: float = param(0.0, 'Absolute target of ~/move_to', unit='m', low=-10.0,
                            high=10.0)
    lead_s: float = param(0.05, 'How far ahead of its effective time a set-point is '
                          'published', unit='s', low=0.0, high=10.0)
    settle_timeout_s: float = param(2.0, 'Longest wait for a single step to be in position '
                                    '(a profiled move: after its profile ends)', unit='s',
                                    low=0.01, high=100.0)
    move_profile_min_m: float = param(0.5e-6, '~/move_to at least this far approaches the '
                                      'target on the move profile (steps and plans stay '
                                      'steps; 0 = never)', unit='m', low=0.0, high=10.0)
    move_max_velocity_m_s: float = param(1e-4, 'Velocity limit of the move profile',
                                         unit='m/s', low=1e-9, high=10.0)
    move_max_acceleration_m_s2: float = param(1e-5, 'Acceleration limit of the move profile '
                                              '(its braking sets the overshoot: see README)',
                                              unit='m/s^2', low=1e-9, high=1e4)
    metrics: MetricsConfig = section(MetricsConfig)

    def check(self) -> None:
        """Require steps for a custom plan, each non-zero, and a baseline inside the dwell."""
        if self.pattern == 'custom' and not self.custom_steps_m:
            raise ConfigurationError('custom_steps_m', self.custom_steps_m,
                                     'at least one step with pattern "custom"')
        if any(s == 0.0 for s in self.custom_steps_m):
            raise ConfigurationError('custom_steps_m', self.custom_steps_m, 'non-zero steps')
        if self.metrics.baseline_s >= self.dwell_s:
            # the step origin is the mean of the last baseline_s before the step: it must lie
            # inside the previous dwell, or it averages over the previous step's transient
            raise ConfigurationError('metrics.baseline_s', self.metrics.baseline_s,
                                     f'< dwell_s = {self.dwell_s!r} s')

"""The step sequencer node (``step_sequencer``), offline step plans and the step metrics."""

from dataclasses import dataclass
from typing import Tuple

from friction_drive_axis.core.config.schema import param, Section, section
from friction_drive_axis.errors import ConfigurationError


@dataclass(frozen=True)
class MetricsConfig(Section):
    """How step metrics are computed (shared by simulate, the sequencer and analyze_bag)."""

    baseline_s: float = param(0.02, 'Pre-step window whose mean is the step origin (>= 10 ms)',
                              unit='s', low=0.01, high=10.0)
    transient_smoothing_s: float = param(0.005, 'Centred moving average applied before the '
                                         'crossing, settling and overshoot metrics (0 = raw)',
                                         unit='s', low=0.0, high=1.0)
    settle_window_m: float = param(0.0, 'Settling half-window floor; 0 = 3 sigma of the encoder '
                                   'noise', unit='m', low=0.0, high=1e-2)
    settle_dwell_s: float = param(0.01, 'Time the position must stay inside the window',
                                  unit='s', low=0.0, high=10.0)
    steady_state_fraction: float = param(0.2, 'Final fraction of the dwell used for the '
                                         'steady state', low=0.01, high=1.0)
    resolved_sigma: float = param(3.0, 'Consecutive means must differ by this many pooled '
                                  'noise sigmas', low=0.0, high=100.0)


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
    settle_timeout_s: float = param(2.0, 'Longest wait for a single step to settle', unit='s',
                                    low=0.01, high=100.0)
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

"""
Step plans: which targets, when.

Patterns (as in the paper's figs. 14 and 15):

* ``staircase``: N forward steps of ``s``;
* ``reverse``: +s, -s, +s, ... (every step after the first reverses);
* ``updown``: N steps up, then N steps down;
* ``custom``: a list of signed steps.

Step times are absolute from t = 0 (the first servo tick): the first step at ``start_s``, then
one every ``dwell_s``. Times are integer nanoseconds, so the tick a step lands on is exact.
"""

from dataclasses import dataclass
import math
from typing import Sequence, Tuple

from friction_drive_axis.core.config.sequencer import SequencerConfig
from friction_drive_axis.errors import CommandRejectedError
from friction_drive_axis.timebase import ns_to_s, s_to_ns

PATTERNS = ('staircase', 'reverse', 'updown', 'custom')


@dataclass(frozen=True)
class PlannedStep:
    """One step of a plan."""

    index: int
    time_ns: int
    size_m: float
    target_m: float

    @property
    def time_s(self) -> float:
        """Return the effective time of the step [s]."""
        return ns_to_s(self.time_ns)


@dataclass(frozen=True)
class StepPlan:
    """A sequence of steps from a start position, with a dwell after each."""

    start_m: float
    dwell_ns: int
    steps: Tuple[PlannedStep, ...]

    @property
    def end_ns(self) -> int:
        """Return the end of the last dwell [ns] (a plan without steps holds for its dwell)."""
        return self.steps[-1].time_ns + self.dwell_ns if self.steps else self.dwell_ns

    @property
    def duration_s(self) -> float:
        """Return the time from t = 0 to the end of the last dwell [s]."""
        return ns_to_s(self.end_ns)


def step_sizes(pattern: str, step_size_m: float, steps: int,
               custom_steps_m: Sequence[float] = ()) -> Tuple[float, ...]:
    """
    Return the signed step sizes of a pattern.

    :raises CommandRejectedError: unknown pattern, zero or non-finite step, no steps.
    """
    if pattern == 'custom':
        sizes = tuple(float(s) for s in custom_steps_m)
    elif pattern == 'staircase':
        sizes = (step_size_m,) * steps
    elif pattern == 'reverse':
        sizes = tuple(step_size_m if k % 2 == 0 else -step_size_m for k in range(steps))
    elif pattern == 'updown':
        sizes = (step_size_m,) * steps + (-step_size_m,) * steps
    else:
        raise CommandRejectedError(f'unknown pattern {pattern!r}: use one of {PATTERNS}')
    if not sizes:
        raise CommandRejectedError('a plan needs at least one step')
    for s in sizes:
        if s == 0.0 or not math.isfinite(s):
            raise CommandRejectedError(f'step size must be finite and non-zero, got {s!r}')
    return sizes


def make_plan(sizes: Sequence[float], dwell_s: float, start_m: float = 0.0,
              start_s: float = 0.0, limits: Tuple[float, float] = (-math.inf, math.inf)
              ) -> StepPlan:
    """
    Build a plan from signed step sizes.

    :param sizes: signed step sizes [m].
    :param dwell_s: time from one step to the next [s].
    :param start_m: position the first step starts from [m].
    :param start_s: absolute time of the first step [s].
    :param limits: travel limits (min, max) every target must respect [m].
    :raises CommandRejectedError: a target outside the limits or a non-positive dwell.
    """
    if not dwell_s > 0.0:
        raise CommandRejectedError(f'dwell must be > 0 s, got {dwell_s!r}')
    dwell_ns = s_to_ns(dwell_s)
    t0 = s_to_ns(start_s)
    target = start_m
    steps = []
    for k, s in enumerate(sizes):
        target = start_m + math.fsum(sizes[:k + 1])
        if not limits[0] <= target <= limits[1]:
            raise CommandRejectedError(f'step {k + 1} target {target!r} m is outside the travel '
                                       f'limits [{limits[0]!r}, {limits[1]!r}] m')
        steps.append(PlannedStep(k, t0 + k * dwell_ns, float(s), target))
    return StepPlan(start_m, dwell_ns, tuple(steps))


def plan_from_config(config: SequencerConfig, start_m: float = 0.0, start_s: float = 0.0,
                     limits: Tuple[float, float] = (-math.inf, math.inf)) -> StepPlan:
    """Build the plan a sequencer configuration describes."""
    sizes = step_sizes(config.pattern, config.step_size_m, config.steps, config.custom_steps_m)
    return make_plan(sizes, config.dwell_s, start_m, start_s, limits)

"""
The simulated axis with the step sequencer's core, tick by tick in the lockstep order (no ROS).

Test scaffolding for the sequencer's logic: the plant, the controller and the sequencer as the
lockstep nodes run them, every action the sequencer hands out carried out at once.
"""

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.control.controller import AxisController
from friction_drive_axis.core.control.setpoints import SetpointSchedule
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.core.steps.report import StepReport
from friction_drive_axis.nodes.sequencer.jobs import JobFinished, SetpointCommand
from friction_drive_axis.nodes.sequencer.sequencer import StepSequencer
import numpy as np

PERIOD_NS = 500_000


def config(**overrides) -> AxisConfig:
    """Return the defaults with a 0.3 s dwell and the overrides."""
    return with_overrides(AxisConfig(), {'sequencer.dwell_s': 0.3, **overrides})


class Axis:
    """Plant + controller + sequencer, tick by tick in the lockstep order (no transport lag)."""

    def __init__(self, cfg: AxisConfig) -> None:
        self.cfg = cfg
        self.plant = FrictionDrivePlant(cfg.driver.plant, cfg.shared)
        self.ctrl = AxisController(cfg.shared, cfg.controller)
        self.seq = StepSequencer(cfg.shared, cfg.sequencer)
        self.schedule = SetpointSchedule()
        self.k = 0
        self.t_ns, self.y, self.x_true = [], [], []
        self.setpoints, self.reports, self.finished = [], [], []

    def take(self, actions) -> None:
        for a in actions:
            if isinstance(a, SetpointCommand):
                assert a.time_ns > self.k * PERIOD_NS - PERIOD_NS, 'late set-point'
                self.setpoints.append(a)
                self.schedule.push(a.time_ns, a.target_m, a.max_velocity_m_s,
                                   a.max_acceleration_m_s2)
            elif isinstance(a, StepReport):
                self.reports.append(a)
            else:
                assert isinstance(a, JobFinished)
                self.finished.append(a)

    def tick(self) -> None:
        t_ns = self.k * PERIOD_NS
        y = self.plant.output()
        if self.k == 0:
            self.ctrl.reset(y)
        self.t_ns.append(t_ns)
        self.y.append(y)
        self.take(self.seq.on_sample(t_ns, y))
        target = self.schedule.advance(t_ns)
        self.ctrl.set_move_limits(*self.schedule.current_limits)  # as the controller node does
        u = self.ctrl.update(y, self.ctrl.target_m if target is None else target)
        self.x_true.append(self.plant.position_m)
        self.plant.apply(u)
        self.k += 1

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds * 1e9 / PERIOD_NS)):
            self.tick()

    def until_finished(self, limit_s: float = 10.0) -> JobFinished:
        n = len(self.finished)
        for _ in range(round(limit_s * 1e9 / PERIOD_NS)):
            self.tick()
            if len(self.finished) > n:
                return self.finished[-1]
        raise AssertionError('job did not finish')

    def start(self, method, *args):
        started, actions = getattr(self.seq, method)(*args)
        self.take(actions)
        return started

    def mean_y(self, seconds: float) -> float:
        return float(np.mean(self.y[-round(seconds * 1e9 / PERIOD_NS):]))

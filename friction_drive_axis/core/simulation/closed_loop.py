"""
Offline closed loop: the plant's tick and the controller's update in the lockstep order.

Per tick k (t_k = k * period): ``y = plant.output()``; at k = 0 the controller is reset at y
(it holds the measured position until the first set-point); the target in effect at t_k (the
last set-point stamped <= t_k); ``u = controller.update(y, target)``; ``plant.apply(u)``. The
ROS driver and controller call exactly these methods in exactly this order, so a lockstep ROS
run reproduces a simulation bit for bit.

In ``realtime`` clock mode the driver plays commands out (:class:`~friction_drive_axis.core.
control.playout.CommandPlayout`): over period k it applies the command answering state
k - D, D = ``command_delay_samples`` (resolved as in separate processes: 2 unless set), and
pays a later one back. The simulation makes the same calls. Each command k reaches the driver
at the start of period k + 1 (one period late: it cannot act in the period of its own state),
or later with :class:`LateCommands` (``simulate --late``): two periods late with probability
``two``, three with ``three``, seeded on its own; delivery is in order (one reliable channel), so
command k never arrives before command k - 1.

``excitations`` start and stop the controller's excitation at given times, as ``~/excite``
does at a sample boundary (a start the controller would refuse raises with its reason).
"""

from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Deque, Dict, List, Optional, Sequence, Tuple, Union

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.control.controller import AxisController
from friction_drive_axis.core.control.playout import CommandPlayout
from friction_drive_axis.core.control.setpoints import SetpointSchedule
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.core.steps.plans import StepPlan
from friction_drive_axis.errors import CommandRejectedError
from friction_drive_axis.timebase import ns_to_s
import numpy as np

#: per-tick signals of a :class:`SimulationResult`, in file column order
SIGNALS = ('t_s', 'y_m', 'target_m', 'reference_m', 'command_n', 'applied_n', 'x_true_m',
           'v_true_m_s', 'imc_a_pred_m_s2', 'imc_a_meas_m_s2', 'imc_error_filtered_m_s2',
           'imc_estimate_n', 'imc_compensation_n', 'friction_n', 'excitation_n', 'excitation_m')


@dataclass
class SimulationResult:
    """Per-tick arrays of one closed-loop run (SI units) and what produced them."""

    config: AxisConfig
    plan: StepPlan
    signals: Dict[str, np.ndarray] = field(default_factory=dict)

    def __getattr__(self, name: str) -> np.ndarray:
        """Give the signals as attributes: ``result.y_m``."""
        if name != 'signals' and not name.startswith('__') and name in self.signals:
            return self.signals[name]
        raise AttributeError(name)

    @property
    def ticks(self) -> int:
        """Return the number of servo ticks simulated."""
        return len(self.signals['t_s'])

    def save(self, path: Union[str, Path]) -> None:
        """Write every signal to ``.npz`` (compressed arrays) or ``.csv`` (one column each)."""
        path = Path(path)
        if path.suffix == '.npz':
            np.savez_compressed(path, **self.signals)  # type: ignore[arg-type]
        elif path.suffix == '.csv':
            data = np.column_stack([self.signals[s] for s in SIGNALS])
            np.savetxt(path, data, delimiter=',', header=','.join(SIGNALS), comments='',
                       fmt='%.17g')
        else:
            raise ValueError(f'output file must end in .npz or .csv, got {path.name!r}')


@dataclass(frozen=True)
class LateCommands:
    """
    Commands later than one period, at random (the delay model of ``simulate --late``).

    :param two: fraction of the commands that reach the driver two periods after their state.
    :param three: fraction that reach it three periods after (the rest: one period).
    :param seed: seed of the delays (independent of the plant's noise).
    """

    two: float = 0.0
    three: float = 0.0
    seed: int = 12

    def __post_init__(self) -> None:
        """Require fractions that add up to at most one."""
        if not (0.0 <= self.two <= 1.0 and 0.0 <= self.three <= 1.0
                and self.two + self.three <= 1.0):
            raise ValueError(f'late fractions must be >= 0 and add up to <= 1, got '
                             f'{self.two!r}, {self.three!r}')

    def arrivals(self, ticks: int) -> List[int]:
        """Return, per command k, the period at whose start it reaches the driver (in order)."""
        r = np.random.default_rng(self.seed).random(ticks)
        delays = np.where(r < self.three, 3, np.where(r < self.three + self.two, 2, 1))
        out, last = [], 0
        for k in range(ticks):
            last = max(k + int(delays[k]), last)
            out.append(last)
        return out


def simulate(config: AxisConfig, plan: StepPlan,
             excitations: Sequence[Tuple[int, bool]] = (),
             late: Optional[LateCommands] = None) -> SimulationResult:
    """
    Run the closed loop from t = 0 to the end of the plan.

    :param config: the whole axis configuration (plant from the driver section, controller from
        the controller section, shared servo rate, DAC and encoder).
    :param plan: absolute step times and targets.
    :param excitations: ``(time_ns, start)``: the configured excitation is started (True) or
        faded out (False) at the sample boundary of the first tick at or after ``time_ns``.
    :raises CommandRejectedError: an excitation start the controller refuses (its reason).
    :param late: commands later than one period (realtime only; None: every one on time).
    :raises ValueError: late commands in lockstep (the driver waits for each command there).
    """
    shared = config.shared
    plant = FrictionDrivePlant(config.driver.plant, shared)
    ctrl = AxisController(shared, config.controller)
    period_ns = shared.period_ns
    ticks = plan.end_ns // period_ns
    delay = shared.command_delay  # 0: lockstep
    if late is not None and not delay:
        raise ValueError('late commands need clock_mode realtime (lockstep waits for each)')
    playout = CommandPlayout(delay) if delay else None
    arrivals = (late or LateCommands()).arrivals(ticks) if delay else []
    in_flight: Deque[Tuple[int, int, float]] = deque()  # (arrival period, stamp, force)
    limit_n = min(config.driver.force_limit_n, shared.force_max_n)
    cols = {name: [0.0] * ticks for name in SIGNALS}
    (t_s, y_m, target_m, reference_m, command_n, applied_n, x_true_m, v_true_m_s, a_pred, a_meas,
     e_f, est, comp, fric, exc_n, exc_m) = [cols[name] for name in SIGNALS]
    schedule = SetpointSchedule()
    for step in plan.steps:
        schedule.push(step.time_ns, step.target_m)
    pending = 0.0
    imc, profile, exc = ctrl.imc, ctrl.profile, ctrl.excitation
    switches = sorted(excitations)
    for k in range(ticks):
        t_ns = k * period_ns
        if playout is not None:  # the driver's cycle: take what arrived, pick, publish
            while in_flight and in_flight[0][0] <= k:
                _, stamp, force = in_flight.popleft()
                playout.received(stamp, force)
            pending = playout.force(limit_n)
            playout.sent(t_ns)
        y = plant.output()
        if k == 0:
            ctrl.reset(y)
        while switches and switches[0][0] <= t_ns:
            _switch(ctrl, switches.pop(0)[1], t_ns)
        target = schedule.advance(t_ns)
        if target is None:
            target = ctrl.target_m  # hold until the first set-point
        u = ctrl.update(y, target, plant.applied_force_n)
        command_n[k] = u  # what the controller sends (its DAC noise shaping included)
        if playout is not None:
            in_flight.append((arrivals[k], t_ns, u))
            u = pending
        t_s[k] = ns_to_s(t_ns)
        y_m[k] = y
        target_m[k] = target
        reference_m[k] = target if profile.is_step else profile.position_m
        applied_n[k] = ctrl.applied_n
        a_pred[k], a_meas[k], e_f[k] = imc.a_pred, imc.a_meas, imc.error_filtered
        est[k], comp[k] = imc.estimate_n, imc.compensation_n
        x_true_m[k] = plant.position_m
        v_true_m_s[k] = plant.velocity_m_s
        fric[k] = plant.friction_force_n
        if exc.on_reference:
            exc_m[k] = exc.value
        else:
            exc_n[k] = exc.value
        plant.apply(u)
    return SimulationResult(config, plan, {name: np.asarray(v) for name, v in cols.items()})


def _switch(ctrl: AxisController, start: bool, t_ns: int) -> None:
    """Start or stop the excitation at a sample boundary, as ``~/excite`` does."""
    if not start:
        ctrl.stop_excitation()
        return
    reason = ctrl.excitation_refusal()
    if reason:
        raise CommandRejectedError(f'excitation at {ns_to_s(t_ns)!r} s refused: {reason}')
    ctrl.start_excitation()

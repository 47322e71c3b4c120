"""
The paper's Internal Model Control compensator: an acceleration-level disturbance observer.

At sample n (``doc/plant_model.md``, section 5; each detail matters):

* ``a_pred = (u[n-1] + u[n-2]) / (2 M_eq)`` from the forces that *acted* over the last two
  periods. For a rigid mass under zero-order hold this equals the encoder's double difference
  exactly, so the modelling error of the nominal plant is zero. ``model_input: applied`` (the
  default) takes them from the driver's report (joint_states effort: the clamped, quantised
  force it applied over each period), which stays aligned whatever the transport delay and its
  jitter; ``command`` takes this controller's own clamped, quantised commands delayed by the
  transport delay d (``u[n-1-d] + u[n-2-d]``), for a backend that cannot report the force;
* ``a_meas = (y[n] - 2 y[n-1] + y[n-2]) / Ts^2``;
* ``eps = a_pred - a_meas`` (> 0: the axis accelerates less than the model, force is added),
  low-passed by a Butterworth filter of order 1-2;
* compensation ``= clamp(M_eq * eps_f)`` (the inverse model), added to the *current* sample's
  command; held at zero for a warm-up while the filter settles.

The model is driven by the total command (PID + compensation), in parallel with the process, and
runs whether or not the compensation is engaged, so its disturbance estimate is always
observable. A slow mean of the estimate (``estimate_mean_n``) is what a hand-over to the PID
integrator uses: the instantaneous estimate carries encoder noise of ~0.05 N, which would stay in
the integrator as a constant force. The cut-off must sit well above the servo bandwidth: a
"very low" cut-off leaves the pre-rolling spring as a residual drag and a slow, poorly damped
mode (see the README).
"""

from collections import deque
from typing import Optional

from friction_drive_axis.core.config.controller import ImcConfig
from friction_drive_axis.core.control.filters import butterworth_lowpass
from friction_drive_axis.core.control.scheduled import ScheduledFilter

#: time constant of the slow mean of the estimate used for hand-overs [s]
MEAN_TIME_S = 0.1


def clamp(value: float, limit: float) -> float:
    """Return ``value`` limited to ``[-limit, limit]``."""
    return limit if value > limit else -limit if value < -limit else value


def scheduled_filter(config: ImcConfig, rate_hz: float) -> Optional[ScheduledFilter]:
    """Return the scheduled observer filter of ``config`` (None without scheduling)."""
    return ScheduledFilter(config, rate_hz) if config.rest_cutoff_hz > 0.0 else None


class ImcCompensator:
    """
    Disturbance observer producing the IMC compensation force.

    :param config: cut-off, order, warm-up, clamp and enable flag.
    :param rate_hz: servo rate the filter is designed for.
    :param mass_eq_kg: model mass M_eq (the model is 1 / (M_eq s^2)).
    :param delay_samples: samples between a command and the period it acts in.
    """

    __slots__ = ('config', 'mass_eq_kg', 'delay_samples', 'enabled', '_filter', '_inv_2m',
                 '_rate', '_inv_ts2', '_warmup_samples', '_u', '_y1', '_y2', '_warmup_left',
                 'a_pred', 'a_meas', 'error_filtered', 'estimate_n', 'estimate_mean_n',
                 'compensation_n', 'engaged', '_alpha', '_use_acted', '_acted_prev', '_sched')

    def __init__(self, config: ImcConfig, rate_hz: float, mass_eq_kg: float,
                 delay_samples: int) -> None:
        self.config = config
        self.mass_eq_kg = mass_eq_kg
        self.delay_samples = delay_samples
        self.enabled = config.enabled
        self._filter = butterworth_lowpass(config.order, config.cutoff_hz, rate_hz)
        self._sched = scheduled_filter(config, rate_hz)
        self._inv_2m = 0.5 / mass_eq_kg
        self._rate = rate_hz
        self._use_acted = config.model_input == 'applied'
        self._inv_ts2 = rate_hz * rate_hz
        self._warmup_samples = round(config.warmup_s * rate_hz)
        self._alpha = min(1.0, 1.0 / (MEAN_TIME_S * rate_hz))
        self._u: deque = deque(maxlen=delay_samples + 2)
        self.reset(0.0)

    def retune(self, config: ImcConfig, delay_samples: int) -> None:
        """
        Change cut-off, order, delay or limits between samples without a warm-up.

        The new filter starts in the steady state of the current filtered error, and the
        command history is kept (padded with its oldest value when the delay grows), so a live
        change is bumpless at rest.
        """
        self.config = config
        self.enabled = config.enabled
        self._use_acted = config.model_input == 'applied'
        self._filter = butterworth_lowpass(config.order, config.cutoff_hz, self._rate)
        self._filter.reset(self.error_filtered)
        sched = self._sched
        self._sched = scheduled_filter(config, self._rate)
        if self._sched is not None:
            # bumpless both ways: the new filters start at the current output
            self._sched.reset(self.error_filtered)
            if sched is not None and sched.weight > 0.0:
                self._sched.begin_move()
        self._warmup_samples = round(config.warmup_s * self._rate)
        history = list(self._u)
        self.delay_samples = delay_samples
        self._u = deque(maxlen=delay_samples + 2)
        self._u.extend([history[0]] * max(0, delay_samples + 2 - len(history)) + history)

    def reset(self, y: float, hold_n: float = 0.0) -> None:
        """
        Forget the history at a (still) measured position ``y`` and start a warm-up.

        :param hold_n: the force the axis holds at rest (0 at start-up). The history and the
            filter start in the steady state of holding it, where the model's acceleration
            ``hold_n / M_eq`` is all modelling error, so the estimate starts at ``hold_n``
            and engaging (after the warm-up, or at once without one) is bumpless.
        """
        self._u.extend([hold_n] * (self.delay_samples + 2))
        self._acted_prev = hold_n
        self._y1 = self._y2 = y
        self._filter.reset(hold_n / self.mass_eq_kg)
        if self._sched is not None:
            self._sched.reset(hold_n / self.mass_eq_kg)
        self._warmup_left = self._warmup_samples
        self.a_pred = self.a_meas = self.error_filtered = 0.0
        self.estimate_n = self.estimate_mean_n = clamp(hold_n, self.config.limit_n)
        self.compensation_n = 0.0
        self.engaged = False

    @property
    def warming_up(self) -> bool:
        """Tell whether the compensation is still held at zero after a reset."""
        return self._warmup_left > 0

    def update(self, y: float, acted_n: Optional[float] = None) -> float:
        """
        Process the measurement of this sample and return the compensation force [N].

        :param y: measured position of this sample [m].
        :param acted_n: the force that acted over the period ending at this sample, as the
            driver reports it (joint_states effort). With ``model_input: applied`` the model
            uses it, so a late command cannot misalign the model; without it, or with
            ``model_input: command``, the model uses this controller's own applied commands
            delayed by ``delay_samples``.

        The caller adds the result to this sample's command and then reports the applied
        total with :meth:`record`.
        """
        if acted_n is not None and self._use_acted:
            self.a_pred = a_pred = (acted_n + self._acted_prev) * self._inv_2m
            self._acted_prev = acted_n
        else:
            u = self._u
            self.a_pred = a_pred = (u[1] + u[0]) * self._inv_2m
        self.a_meas = a_meas = (y - 2.0 * self._y1 + self._y2) * self._inv_ts2
        self._y2, self._y1 = self._y1, y
        sched = self._sched
        if sched is None:
            self.error_filtered = ef = self._filter(a_pred - a_meas)
        else:
            self.error_filtered = ef = sched(a_pred - a_meas)
        est = self.mass_eq_kg * ef
        lim = self.config.limit_n
        self.estimate_n = est = lim if est > lim else -lim if est < -lim else est
        self.estimate_mean_n += self._alpha * (est - self.estimate_mean_n)
        if self._warmup_left > 0:
            self._warmup_left -= 1
            self.engaged = False
        else:
            self.engaged = self.enabled
        self.compensation_n = est if self.engaged else 0.0
        return self.compensation_n

    def begin_move(self) -> None:
        """Tell a scheduled observer that the target has changed (a move begins)."""
        if self._sched is not None:
            self._sched.begin_move()

    @property
    def move_weight(self) -> float:
        """Return the scheduled observer's move weight (1 without scheduling)."""
        return self._sched.weight if self._sched is not None else 1.0

    def record(self, applied_n: float) -> None:
        """Report the total force applied for this sample (drives the model)."""
        self._u.append(applied_n)

    def __repr__(self) -> str:
        """Show settings and the internal signals."""
        c = self.config
        return (f'ImcCompensator(enabled={self.enabled}, cutoff={c.cutoff_hz:g} Hz, '
                f'order={c.order}, delay={self.delay_samples}, M_eq={self.mass_eq_kg:g} kg, '
                f'limit={c.limit_n:g} N; a_pred={self.a_pred:.6g}, a_meas={self.a_meas:.6g}, '
                f'estimate={self.estimate_n:.6g} N, warming_up={self.warming_up})')

"""
Position PID with force output, shaped for step tests.

``u = Kp (b (r - r0) - (y - r0)) + I + D + ff + offset``, clamped to +-``output_limit_n``:

* the proportional term weights the set-point by ``b`` (``r0`` is the reference at the last
  reset, which keeps the integrator near zero; any constant is absorbed by the integrator, so
  the closed loop is that of the textbook ``Kp (b r - y)``),
* the derivative acts on the measurement through a first-order low-pass (backward Euler),
* the integrator has an explicit anti-windup strategy: none, clamping (conditional
  integration) or back-calculation with tracking time ``Tt``, always on the saturation of the
  *total* output, IMC compensation (``offset``) included,
* ``dt`` is handed in on every update; the PID never reads a clock.
"""

from friction_drive_axis.core.config.controller import PidConfig


class Pid:
    """
    Discrete PID with derivative on measurement and anti-windup.

    :param config: gains, filter, set-point weight and anti-windup strategy.
    :param output_limit_n: symmetric clamp of the total output [N].
    """

    __slots__ = ('_config', '_gains', 'output_limit_n', 'r0', 'integral', 'i_term', 'd_term',
                 'p_term', 'y_prev', 'output', 'saturated')

    def __init__(self, config: PidConfig, output_limit_n: float) -> None:
        self.config = config
        self.output_limit_n = output_limit_n
        self.reset(0.0)

    @property
    def config(self) -> PidConfig:
        """Return the gains and settings in use."""
        return self._config

    @config.setter
    def config(self, config: PidConfig) -> None:
        """Use new gains from the next update on (the state is kept)."""
        self._config = config
        self._gains = (config.kp_n_per_m, config.ki_n_per_m_s, config.kd_n_s_per_m,
                       config.derivative_filter_s, config.setpoint_weight, config.anti_windup,
                       config.tracking_time_s)

    def reset(self, y: float, hold_n: float = 0.0) -> None:
        """
        Re-initialise bumplessly at the measured position ``y``.

        :param y: measured position; becomes the reference origin r0.
        :param hold_n: force the integrator takes over, so the output stays continuous.
        """
        self.r0 = y
        self.y_prev = y
        self.integral = self.i_term = hold_n
        self.d_term = 0.0
        self.p_term = 0.0
        self.output = hold_n
        self.saturated = False

    def absorb(self, force_n: float) -> None:
        """Move ``force_n`` into the integrator (bumpless hand-over from or to the IMC)."""
        self.integral += force_n

    def update(self, r: float, y: float, dt: float, feedforward_n: float = 0.0,
               offset_n: float = 0.0) -> float:
        """
        Compute the clamped total output for one sample.

        :param r: reference position [m].
        :param y: measured position [m].
        :param dt: sample period [s], > 0.
        :param feedforward_n: feed-forward force added before the clamp [N].
        :param offset_n: extra force added before the clamp (the IMC compensation) [N].
        :returns: the clamped total output [N].
        """
        if not dt > 0.0:
            raise ValueError(f'dt must be > 0, got {dt!r}')
        kp, ki, kd, tf, b, aw, tt = self._gains
        e = r - y
        r0 = self.r0
        p = kp * (b * (r - r0) - (y - r0))
        d = (tf * self.d_term - kd * (y - self.y_prev)) / (tf + dt)
        self.i_term = i = self.integral
        u = p + i + d + feedforward_n + offset_n
        lim = self.output_limit_n
        out = lim if u > lim else -lim if u < -lim else u
        self.saturated = out != u
        if aw == 'back_calculation':
            self.integral = i + ki * dt * e + dt / tt * (out - u)
        elif aw == 'none' or not self.saturated or (e > 0.0) != (u > 0.0):
            self.integral = i + ki * dt * e
        self.p_term, self.d_term, self.y_prev, self.output = p, d, y, out
        return out

    def __repr__(self) -> str:
        """Show gains and state."""
        c = self.config
        return (f'Pid(kp={c.kp_n_per_m:g} N/m, ki={c.ki_n_per_m_s:g} N/(m s), '
                f'kd={c.kd_n_s_per_m:g} N s/m, tf={c.derivative_filter_s:g} s, '
                f'b={c.setpoint_weight:g}, anti_windup={c.anti_windup!r}, '
                f'limit={self.output_limit_n:g} N; P={self.p_term:.6g}, I={self.integral:.6g}, '
                f'D={self.d_term:.6g}, out={self.output:.6g}, saturated={self.saturated})')

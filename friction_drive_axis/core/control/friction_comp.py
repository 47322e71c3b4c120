"""
The controller's friction compensation and DAC noise shaping (issue 18), beside the PID.

* :class:`FrictionCompensator`: the Dahl feed-forward of the nominal trajectory and the
  stiffness integrator (:mod:`friction_drive_axis.core.control.nominal`), with their bumpless
  hand-overs: both start from zero, and what they stop applying goes into the PID integrator.
* :class:`NoiseShaper`: first-order error feedback of the DAC's quantisation (each command
  carries the previous quantisation error), which moves the DAC's error to high frequency where
  the mass filters it out. One 16-bit LSB is ~0.46 nm of pre-rolling deflection at rest.
"""

from typing import Optional

from friction_drive_axis.core.config.controller import ControllerConfig, FrictionCompConfig
from friction_drive_axis.core.control.nominal import NominalModel
from friction_drive_axis.core.control.pid import Pid
from friction_drive_axis.core.plant.actuator import ForceDac


class FrictionCompensator:
    """
    Friction feed-forward and stiffness integrator of the controller's Dahl model.

    :param config: the controller section (its ``friction`` and ``pid`` sections).
    :param mass_kg: rigid model mass M_eq.
    :param dt_s: servo period.
    :param force_limit_n: the DAC's full scale.
    """

    __slots__ = ('model', 'config', '_mass', '_ts', '_limit', 'ff_on', 'k2', 'friction_ff_n',
                 'stiffness_i_n')

    def __init__(self, config: ControllerConfig, mass_kg: float, dt_s: float,
                 force_limit_n: float) -> None:
        self._mass = mass_kg
        self._ts = dt_s
        self._limit = force_limit_n
        self.model: Optional[NominalModel] = None
        self.config = config.friction
        self.ff_on = False
        self.k2 = 0.0
        self.friction_ff_n = self.stiffness_i_n = 0.0
        self._build(config)

    @property
    def active(self) -> bool:
        """Tell whether the feed-forward or the integrator is on."""
        return self.model is not None

    def _build(self, config: ControllerConfig) -> None:
        fr = config.friction
        self.config = fr
        self.ff_on = fr.feedforward
        self.k2 = fr.integral_gain_n_per_m_s
        if fr.feedforward or fr.integral_gain_n_per_m_s > 0.0:
            if self.model is None:
                self.model = NominalModel(config.pid, fr, self._mass, self._ts, self._limit)
        else:
            self.model = None

    def set_force_limit(self, limit_n: float) -> None:
        """Clamp the model loop's force to ``limit_n`` (the live limit of the real output)."""
        self._limit = limit_n
        if self.model is not None:
            self.model.pid.output_limit_n = limit_n

    def reset(self, y: float, hold_n: float = 0.0) -> None:
        """Start at rest at ``y`` holding ``hold_n`` (the model's Dahl state starts there)."""
        if self.model is not None:
            self.model.reset(y, hold_n)
        self.friction_ff_n = self.stiffness_i_n = 0.0

    def retune(self, config: ControllerConfig, pid: Pid, y: float, held_n: float) -> None:
        """
        Apply new settings between samples, bumplessly.

        What the feed-forward and the integrator stop applying goes to the PID integrator;
        each starts from zero; a changed model starts at rest at ``y`` holding ``held_n``.
        """
        old: FrictionCompConfig = self.config
        new = config.friction
        if old.feedforward and not new.feedforward:
            pid.absorb(self.friction_ff_n)
            self.friction_ff_n = 0.0
        if old.integral_gain_n_per_m_s > 0.0 and new.integral_gain_n_per_m_s == 0.0:
            pid.absorb(self.stiffness_i_n)
            self.stiffness_i_n = 0.0
        if new != old:
            model = self.model
            if (new.stiffness_n_per_m, new.rolling_resistance_n, new.exponent,
                    new.scale_velocity_m_s) != (old.stiffness_n_per_m, old.rolling_resistance_n,
                                                old.exponent, old.scale_velocity_m_s):
                self.model = None
            self._build(config)
            if self.model is not None and self.model is not model:
                self.model.reset(y, held_n)  # the next feed-forward is 0
            elif self.model is not None and new.feedforward and not old.feedforward:
                self.model.rebase()
        self.config = new
        if self.model is not None:
            self.model.pid.config = config.pid

    def step(self, r: float, held_n: float, rate: float) -> float:
        """
        Advance the model toward the reference ``r`` and return this tick's compensation.

        :param held_n: slow mean of the applied force (the model's re-sync at rest).
        :param rate: fraction of the re-sync taken per tick.
        :returns: feed-forward plus stiffness integrator [N].
        """
        model = self.model
        if model is None:
            return 0.0
        model.sync(held_n, rate)
        model.step(r)
        self.friction_ff_n = model.ff_n if self.ff_on else 0.0
        return self.friction_ff_n + self.stiffness_i_n

    def integrate(self, y: float, saturated: bool, limit_n: float) -> None:
        """Advance the stiffness integrator on ``x_m - y`` (held while the output saturates)."""
        model = self.model
        if model is None or self.k2 <= 0.0 or saturated:
            return
        si = self.stiffness_i_n + self.k2 * model.scale * self._ts * (model.x_m_prev - y)
        self.stiffness_i_n = limit_n if si > limit_n else -limit_n if si < -limit_n else si


class NoiseShaper:
    """
    First-order error feedback of the DAC quantisation.

    :param dac: the force DAC the commands are quantised by.
    """

    __slots__ = ('_dac', 'enabled', 'error_n')

    def __init__(self, dac: ForceDac, enabled: bool) -> None:
        self._dac = dac
        self.enabled = enabled
        self.error_n = 0.0

    def set_enabled(self, enabled: bool) -> None:
        """Switch shaping on or off from the next sample (off forgets the carried error)."""
        self.enabled = enabled
        if not enabled:
            self.error_n = 0.0

    def shape(self, out: float) -> float:
        """Return the command carrying the last quantisation error (clamped to full scale)."""
        out += self.error_n
        lim = self._dac.force_max_n
        out = lim if out > lim else -lim if out < -lim else out
        self.error_n = out - self._dac.applied_force_n(out)
        return out

"""
The axis controller: reference profile + PID + IMC + a model of the actuator.

One call per servo sample, ``update(y, target) -> force``, in this order:

1. reference ``r`` (and its velocity/acceleration for feed-forward) toward the target,
2. IMC: modelling error from ``y`` and the previously applied commands -> compensation,
3. PID on ``r - y`` with the compensation added before the output clamp, and (issue 18) the
   friction model's feed-forward and stiffness integrator
   (:class:`~friction_drive_axis.core.control.friction_comp.FrictionCompensator`),
4. optionally the DAC's last quantisation error added (noise shaping); the applied force is
   predicted exactly as the DAC will quantise it and fed to the IMC model (less the friction
   feed-forward, which the model explains).

An excitation started with :meth:`start_excitation` (``~/excite``) is added, sample by sample,
to the force output (inside the clamp; the IMC model sees it as a known input through the
applied force) or to the reference (with full weight on all three PID terms, so that the
position's response to it is the complementary sensitivity T of the loop; the set-point weight
and the derivative on the measurement would make it a two-degree-of-freedom response). It fades
out when the target changes and ends at once on a reset. With no excitation playing the update
is the same arithmetic as without it.

Hand-overs are bumpless: engaging the IMC hands the held force (the slow mean of the applied
force) from the PID integrator to the IMC, disengaging hands the IMC's mean estimate back, and
:meth:`reset` re-initialises at the measured position with the held force kept by the integrator.
"""

from dataclasses import dataclass
from typing import Optional, Tuple

from friction_drive_axis.core.config.controller import (check_controller, ControllerConfig,
                                                        ProfileConfig, transport_delay_samples)
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.control.excitation import excitation_waveform, ExcitationPlayer
from friction_drive_axis.core.control.friction_comp import FrictionCompensator, NoiseShaper
from friction_drive_axis.core.control.imc import clamp, ImcCompensator, MEAN_TIME_S
from friction_drive_axis.core.control.pid import Pid
from friction_drive_axis.core.control.reference import ReferenceProfile
from friction_drive_axis.core.plant.actuator import ForceDac


@dataclass(frozen=True)
class ControllerState:
    """
    Snapshot of the controller's internal signals after one update (SI units).

    Its fields are ``interface.CONTROLLER_STATE_FIELDS``, in order (a test keeps them equal).
    """

    target_m: float
    reference_m: float
    position_m: float
    error_m: float
    p_term_n: float
    i_term_n: float
    d_term_n: float
    feedforward_n: float
    imc_a_pred_m_s2: float
    imc_a_meas_m_s2: float
    imc_error_filtered_m_s2: float
    imc_estimate_n: float
    imc_compensation_n: float
    output_n: float
    applied_n: float
    excitation_n: float
    excitation_m: float


class AxisController:
    """
    PID + IMC position controller with force output.

    :param shared: servo rate, DAC and force constant, model mass, clock mode.
    :param config: PID gains, IMC settings and reference profile.
    :raises ConfigurationError: when the two sections are inconsistent.
    """

    def __init__(self, shared: SharedConfig, config: ControllerConfig) -> None:
        check_controller(shared, config)
        self.shared = shared
        self.config = config
        self.dt_s = shared.dt_s
        self.dac = ForceDac(shared.dac_bits, shared.current_max_a, shared.force_constant_n_per_a)
        self.pid = Pid(config.pid, self.dac.force_max_n)
        self.imc = ImcCompensator(config.imc, 1.0 / self.dt_s, shared.mass_eq_kg,
                                  transport_delay_samples(shared, config.imc))
        #: the friction model's feed-forward and stiffness integrator (issue 18)
        self.friction = FrictionCompensator(config, shared.mass_eq_kg, self.dt_s,
                                            self.dac.force_max_n)
        self.shaper = NoiseShaper(self.dac, config.dac_noise_shaping)
        self.profile = ReferenceProfile(config.profile, self.dt_s)
        #: limits of the move in progress ((0, 0): the configured profile)
        self.move_limits: Tuple[float, float] = (0.0, 0.0)
        self._kv = config.pid.velocity_feedforward_n_s_per_m
        self._ka = config.pid.acceleration_feedforward_kg
        self._engaged = False
        self._alpha = min(1.0, self.dt_s / MEAN_TIME_S)
        self.target_m = 0.0
        self.feedforward_n = 0.0
        self.applied_n = 0.0
        self.excitation = ExcitationPlayer()
        #: updates since the target last changed
        self.still_samples = 0
        self._y = 0.0
        self.reset(0.0)

    def reset(self, y: float, hold_n: float = 0.0) -> None:
        """
        Re-initialise at the measured position: reference := y, IMC history and warm-up reset.

        :param y: measured position [m].
        :param hold_n: force the PID integrator keeps applying (:meth:`held_force_n` for a
            bumpless reset of a running axis; 0 at start-up).
        """
        self.target_m = y
        self.profile.reset(y)
        self.pid.reset(y, hold_n)
        self.imc.reset(y, hold_n)
        self.friction.reset(y, hold_n)
        self._engaged = False
        self.feedforward_n = 0.0
        self.applied_n = self.applied_mean_n = hold_n
        self.excitation.cancel('the loop was re-initialised')
        self.still_samples = 0
        self._y = y

    def reconfigure(self, config: ControllerConfig) -> None:
        """
        Apply new settings between two samples, keeping the loop's state (bumpless at rest).

        Gains, limits and feed-forward take effect at the next update; a new IMC filter starts
        in the steady state of the current one (:meth:`ImcCompensator.retune`).

        :raises ConfigurationError: when the settings are inconsistent with the shared ones.
        """
        check_controller(self.shared, config)
        self.pid.config = config.pid
        self._kv = config.pid.velocity_feedforward_n_s_per_m
        self._ka = config.pid.acceleration_feedforward_kg
        self.imc.retune(config.imc, transport_delay_samples(self.shared, config.imc))
        self.friction.retune(config, self.pid, self.pid.y_prev, self.applied_mean_n)
        self.shaper.set_enabled(config.dac_noise_shaping)
        if config.profile != self.config.profile and self.move_limits == (0.0, 0.0):
            profile = ReferenceProfile(config.profile, self.dt_s)
            profile.reset(self.profile.position_m if not self.profile.is_step
                          else self.target_m)
            self.profile = profile
        self.config = config

    def set_move_limits(self, max_velocity_m_s: float, max_acceleration_m_s2: float) -> None:
        """
        Approach the targets from the next update on within these limits (0, 0: configured).

        A set-point may carry the profile of its move (``SetpointSchedule.current_limits``);
        the reference continues from where it is, at rest. Nothing changes when the limits are
        those in effect.
        """
        limits = (max_velocity_m_s, max_acceleration_m_s2)
        if limits == self.move_limits:
            return
        config = self.config.profile if limits == (0.0, 0.0) else ProfileConfig(
            max_velocity_m_s=max_velocity_m_s, max_acceleration_m_s2=max_acceleration_m_s2)
        profile = ReferenceProfile(config, self.dt_s)
        profile.reset(self.profile.position_m if not self.profile.is_step else self.target_m)
        self.profile = profile
        self.move_limits = limits

    def set_force_limit(self, limit_n: float) -> None:
        """
        Clamp the output to ``limit_n`` from the next sample (the driver's live force limit).

        The friction model's noise-free copy of the loop is clamped the same way: its nominal
        trajectory must not run ahead of an axis that cannot follow (a feed-forward and a
        stiffness integrator built on it would then kick the axis when the limit comes back).
        """
        self.pid.output_limit_n = limit_n
        fc = self.friction
        fc.set_force_limit(limit_n)

    def held_force_n(self) -> float:
        """Return the static force the loop holds: the slow mean of the applied force."""
        return self.applied_mean_n

    def set_target(self, target_m: float) -> None:
        """Set the target the reference approaches from the next update on."""
        self.target_m = target_m

    def set_imc(self, enabled: bool) -> None:
        """
        Engage or disengage the IMC compensation (bumpless, at the next sample).

        The stiffness integrator (``friction.integral_gain_n_per_m_s``) is suspended while the
        IMC is engaged (the IMC cancels the pre-rolling spring the integrator needs as its
        plant): its force goes to the PID integrator, and it starts from zero when the IMC
        disengages.
        """
        self.imc.enabled = enabled

    def reference_still(self) -> bool:
        """Tell whether the reference rests at the target (no profile motion under way)."""
        profile = self.profile
        return profile.is_step or (profile.position_m == self.target_m
                                   and profile.velocity_m_s == 0.0)

    def excitation_refusal(self) -> str:
        """
        Return why :meth:`start_excitation` would be refused now ('' when it would not).

        Refused while the reference moves (a profile under way, or a target that changed less
        than ``excitation.quiet_s`` ago: a step is running) and when the force peak on top of
        the held force would leave the DAC's range.
        """
        exc = self.config.excitation
        quiet = round(exc.quiet_s / self.dt_s)
        if not self.reference_still():
            return 'the reference is moving (profile under way)'
        if self.still_samples < quiet:
            return (f'the reference is moving: the target changed '
                    f'{self.still_samples * self.dt_s * 1e3:.1f} ms ago, less than '
                    f'excitation.quiet_s = {exc.quiet_s:g} s (a step is running)')
        if exc.injection == 'force':
            peak = exc.force_amplitude_n + abs(self.held_force_n())
            if peak > self.dac.force_max_n:
                return (f'excitation.force_amplitude_n {exc.force_amplitude_n:g} N on top of '
                        f'the held {self.held_force_n():.3g} N exceeds the force limit '
                        f'{self.dac.force_max_n:g} N')
        return ''

    def start_excitation(self) -> None:
        """Start the configured excitation at the next update (bumpless: it fades in)."""
        exc = self.config.excitation
        on_reference = exc.injection == 'reference'
        amplitude = exc.reference_amplitude_m if on_reference else exc.force_amplitude_n
        rate = 1.0 / self.dt_s
        self.excitation.start(excitation_waveform(exc, rate, amplitude), on_reference,
                              round(exc.ramp_s * rate))

    def stop_excitation(self, reason: str = 'stopped') -> None:
        """Fade the excitation out from the next update on (bumpless)."""
        self.excitation.stop(reason)

    def update(self, y: float, target_m: float, acted_n: Optional[float] = None) -> float:
        """
        Compute the force command for one sample.

        :param y: measured position of this sample [m].
        :param target_m: target position in effect at this sample [m].
        :param acted_n: the force that acted over the period ending at this sample, as the
            driver reports it (joint_states effort); see :meth:`ImcCompensator.update`.
        :returns: the force command [N], clamped to the DAC's full scale.
        """
        exc = self.excitation
        if target_m != self.target_m:
            self.still_samples = 0
            self.imc.begin_move()
            if exc.active:
                exc.stop('the target changed')
        else:
            self.still_samples += 1
        self.target_m = target_m
        self._y = y
        profile = self.profile
        if profile.is_step:
            r = target_m
            ff = 0.0
        else:
            r, v, a = profile.update(target_m)
            ff = self._kv * v + self._ka * a
        imc = self.imc
        fc = self.friction
        if fc.model is not None:
            # the observer sees only the force the feed-forward does not explain
            comp = imc.update(y, None if acted_n is None else acted_n - fc.friction_ff_n)
            comp += fc.step(r, self.applied_mean_n, self._alpha)
        else:
            comp = imc.update(y, acted_n)
        engaged = imc.engaged
        if engaged != self._engaged:
            # hand-over between integrator and IMC, with slow means (the instantaneous values
            # carry encoder noise): at rest the IMC estimate equals the applied force, so on
            # engaging the integrator gives that up; on disengaging it takes the IMC's mean
            # (what the IMC takes over is at most its clamp)
            # (the IMC's model sees the force beside the friction feed-forward: so does this)
            self.pid.absorb(-clamp(self.applied_mean_n - fc.friction_ff_n, imc.config.limit_n)
                            if engaged else imc.estimate_mean_n)
            self._engaged = engaged
            if engaged and fc.stiffness_i_n != 0.0:  # suspended while the IMC is engaged
                self.pid.absorb(fc.stiffness_i_n)
                comp -= fc.stiffness_i_n
                fc.stiffness_i_n = 0.0
        self.feedforward_n = ff
        if exc.active:
            e = exc.sample()
            if exc.on_reference:  # the loop's error is r + e - y on every term
                out = self.pid.update(r, y - e, self.dt_s, ff, comp)
            else:
                out = self.pid.update(r, y, self.dt_s, ff, comp + e)
        else:
            out = self.pid.update(r, y, self.dt_s, ff, comp)
        if fc.model is not None and not engaged:
            fc.integrate(y, self.pid.saturated, imc.config.limit_n)
        if self.shaper.enabled:
            out = self.shaper.shape(out)
        self.applied_n = applied = self.dac.applied_force_n(out)
        self.applied_mean_n += self._alpha * (applied - self.applied_mean_n)
        imc.record(applied - fc.friction_ff_n if fc.model is not None else applied)
        return out

    def state_values(self) -> Tuple[float, ...]:
        """Return the internal signals of the last update, in CONTROLLER_STATE_FIELDS order."""
        pid, imc, exc = self.pid, self.imc, self.excitation
        y = self._y
        e = exc.value
        return (self.target_m, self.profile.position_m if not self.profile.is_step
                else self.target_m, y, self.target_m - y, pid.p_term, pid.i_term, pid.d_term,
                self.feedforward_n, imc.a_pred, imc.a_meas, imc.error_filtered, imc.estimate_n,
                imc.compensation_n, pid.output, self.applied_n,
                0.0 if exc.on_reference else e, e if exc.on_reference else 0.0)

    def state(self) -> ControllerState:
        """Return the internal signals of the last update, named."""
        return ControllerState(*self.state_values())

    def __repr__(self) -> str:
        """Show the components."""
        return f'AxisController(dt={self.dt_s:g} s, {self.pid!r}, {self.imc!r})'

"""
Live changes of the controller section, ROS-free: checked for stability, applied bumplessly.

:class:`LiveGainCheck` is the cross-field rule the controller node's parameters run: the
core's rules (:func:`~friction_drive_axis.core.config.controller.check_controller`), then,
when the change touches the loop (PID gains or filter, IMC, the friction model's stiffness
integrator), the loop check of
:func:`~friction_drive_axis.core.control.loop_check.change_refusal` on the whole new setting:
several gains set in one call are one candidate, checked together.

:func:`bumpless_gains` keeps the output continuous when the gains change at a sample
boundary: the step the new proportional gain would make at the last sample goes into the
integrator.
"""

from typing import Optional

from friction_drive_axis.core.config.controller import check_controller, ControllerConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.control.controller import AxisController
from friction_drive_axis.core.control.loop_check import change_refusal
from friction_drive_axis.errors import ConfigurationError

#: the controller fields in the linear loop the check models (a change of any is checked)
LOOP_FIELDS = ('pid.kp_n_per_m', 'pid.ki_n_per_m_s', 'pid.kd_n_s_per_m', 'pid.derivative_filter_s',
               'imc.enabled', 'imc.cutoff_hz', 'imc.order', 'imc.model_input',
               'imc.transport_delay_samples', 'friction.integral_gain_n_per_m_s')


def _field(config: ControllerConfig, name: str) -> object:
    section, field = name.split('.')
    return getattr(getattr(config, section), field)


def _loop_part(config: ControllerConfig) -> tuple:
    return tuple(_field(config, name) for name in LOOP_FIELDS)


class LiveGainCheck:
    """The controller's cross-field rule with the stability check of live changes."""

    def __init__(self) -> None:
        #: the setting in effect (None until the node started: the start-up one is not checked)
        self.current: Optional[ControllerConfig] = None

    def __call__(self, shared: SharedConfig, config: ControllerConfig) -> None:
        """
        Check a candidate controller section.

        :raises ConfigurationError: the core's rules, or a loop that is unstable or whose
            margins fall below the floor.
        """
        check_controller(shared, config)
        old = self.current
        if old is None or _loop_part(old) == _loop_part(config):
            return
        reason = change_refusal(shared, old, config)
        if reason is not None:
            changed = [n for n in LOOP_FIELDS if _field(old, n) != _field(config, n)]
            raise ConfigurationError(', '.join(changed), [_field(config, n) for n in changed],
                                     f'a stable loop with margins (this setting: {reason})')


def bumpless_gains(ctrl: AxisController, config: ControllerConfig) -> None:
    """Reconfigure ``ctrl`` at a sample boundary without a step of the proportional term."""
    pid = ctrl.pid
    old = pid.config
    before = pid.p_term
    ctrl.reconfigure(config)
    new = config.pid
    if (new.kp_n_per_m, new.setpoint_weight) == (old.kp_n_per_m, old.setpoint_weight):
        return  # the proportional term does not change: nothing to hand over
    r = ctrl.target_m if ctrl.profile.is_step else ctrl.profile.position_m
    r0, y = pid.r0, pid.y_prev
    after = new.kp_n_per_m * (new.setpoint_weight * (r - r0) - (y - r0))
    pid.integral += before - after

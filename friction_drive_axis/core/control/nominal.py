"""
The controller's friction model on the nominal trajectory (issue 18: delay removal without jitter).

:class:`NominalModel` runs a noise-free copy of the PID loop on the rigid mass ``1/(M_eq s^2)``
(the frictionless nominal loop), driven by the reference. Its position ``x_m`` is where the
carriage would be without friction. A Dahl model advanced by ``x_m``'s increments gives the
pre-rolling force of that trajectory: the *friction feed-forward*, which removes the
pre-rolling delay without feeding back any encoder noise. ``x_m - y`` is the error of the
*stiffness integrator* (what the feed-forward missed, and loads at rest); its gain is scaled by
the model's small-signal stiffness (:attr:`NominalModel.scale`), so at rest it uses the
pre-rolling spring as its plant instead of cancelling it the way the IMC does.

At rest the model's Dahl state is pulled toward the force the axis holds (:meth:`sync`): the
encoder noise dithers a saturated contact relaxed, which a noise-free model never sees. The
feed-forward itself does not change when this happens.

Deterministic: no clock, no random numbers.
"""

import math

from friction_drive_axis.core.config.controller import FrictionCompConfig, PidConfig
from friction_drive_axis.core.control.pid import Pid
from friction_drive_axis.core.plant.friction import DahlFriction


class NominalModel:
    """
    The frictionless nominal loop, its Dahl force and the stiffness-integrator scale.

    :param pid: the PID gains of the real loop (same discretisation).
    :param friction: the controller's Dahl model parameters.
    :param mass_kg: rigid model mass M_eq.
    :param dt_s: servo period.
    :param force_limit_n: clamp of the model PID's output.
    """

    __slots__ = ('pid', 'dahl', '_ts', '_inv_m', 'x_m', 'x_m_prev', 'v_m', 'force_n', 'ff_n',
                 '_f_ref', '_fr', 'scale', '_inv_v0')

    def __init__(self, pid: PidConfig, friction: FrictionCompConfig, mass_kg: float,
                 dt_s: float, force_limit_n: float) -> None:
        self.pid = Pid(pid, force_limit_n)
        self.dahl = DahlFriction(friction.rolling_resistance_n, friction.stiffness_n_per_m,
                                 friction.exponent)
        self._fr = friction.rolling_resistance_n
        self._inv_v0 = 1.0 / friction.scale_velocity_m_s
        self._ts = dt_s
        self._inv_m = 1.0 / mass_kg
        self.x_m = self.x_m_prev = self.v_m = 0.0
        self.force_n = self.ff_n = self._f_ref = 0.0
        self.scale = 1.0
        self.reset(0.0)

    def reset(self, y: float, friction_n: float = 0.0) -> None:
        """Start at rest at ``y``; the Dahl model starts at ``friction_n`` (feed-forward 0)."""
        self.pid.reset(y, 0.0)
        self.x_m = self.x_m_prev = y
        self.v_m = 0.0
        self.dahl.set_force(friction_n)  # the held force is the best guess of the state
        self._f_ref = self.force_n = self.dahl.force_n
        self.ff_n = 0.0
        self.scale = 1.0

    def rebase(self) -> None:
        """Make the feed-forward of the current state zero (it starts without a step)."""
        self._f_ref = self.force_n
        self.ff_n = 0.0

    def sync(self, held_n: float, rate: float) -> None:
        """
        Pull the Dahl model's state toward the force the axis holds, at rest.

        The feed-forward is kept unchanged (bumpless); only the state that sets the next
        move's stiffness moves.

        :param held_n: slow mean of the applied force.
        :param rate: fraction of the difference taken this tick (weighted by how still the
            model is).
        """
        w = rate * (1.0 - abs(math.tanh(self.v_m * self._inv_v0)))
        if w <= 0.0:
            return
        lim = 0.999 * self._fr
        target = lim if held_n > lim else -lim if held_n < -lim else held_n
        delta = w * (target - self.force_n)
        self.dahl.set_force(self.force_n + delta)
        self.force_n = self.dahl.force_n
        self._f_ref += delta

    def step(self, r: float) -> float:
        """
        Advance one servo period toward the reference ``r``.

        :returns: the feed-forward for the command of this tick: the model's Dahl force over
            the coming period (mean of its start and end values, like the plant's coupling),
            relative to its value at the last reset.
        """
        ts = self._ts
        self.x_m_prev = self.x_m
        u = self.pid.update(r, self.x_m, ts)
        a = u * self._inv_m
        dx = ts * (self.v_m + 0.5 * ts * a)
        self.v_m += ts * a
        self.x_m += dx
        f0 = self.force_n
        self.force_n = f1 = self.dahl.advance(dx)
        self.ff_n = 0.5 * (f0 + f1) - self._f_ref
        # small-signal stiffness / sigma0: 1 - F/F_r in the direction of a model motion (0 once
        # it rolls), the mean of both directions (1) at rest, where the carriage dithers
        q = f1 / self._fr * math.tanh(self.v_m * self._inv_v0)
        self.scale = 1.0 - q if q < 1.0 else 0.0
        return self.ff_n

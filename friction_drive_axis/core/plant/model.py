"""
The simulated friction-drive axis (``doc/plant_model.md``, sections 2-4).

Two masses joined by the tangential contact (stiffness K_T, damping c_T): the rotor referred to
the roller surface (m1 = J / r^2, driven by kf * i) and the carriage (M, viscous drag c_v,
pre-rolling friction F_pr, optional load F_d). A first-order current loop follows the N-bit DAC.

Numerics: the linear part, in coordinates ``z = [x, v, d = q - x, dd = q' - x', i]``, is
discretised exactly (zero-order hold, one matrix exponential at construction) over a sub-step
``h <= substep_max_s``; the friction force enters as the mean of its values at the start and
the (predicted) end of the sub-step (trapezoidal, second order: holding the start value would
undamp the pre-rolling mode), the load is held at its mid-sub-step value, and the Dahl force is
then advanced in closed form by the sub-step's displacement. Writing positions as ``x`` plus the
contact deflection ``d`` keeps the rigid-body motion exact (no drift of the absolute position).

The tick contract, which ``simulate`` and the driver share: :meth:`output` is the encoder
reading for the current tick k (sampled once, when the tick begins); :meth:`apply` holds a force
command for one servo period and advances to tick k + 1.
"""

import math
from typing import Tuple

from friction_drive_axis.core.config.plant import PlantConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.actuator import ForceDac
from friction_drive_axis.core.plant.encoder import Encoder
from friction_drive_axis.core.plant.friction import make_friction
import numpy as np
from scipy.linalg import expm  # type: ignore[import-untyped]


def plant_matrices(plant: PlantConfig) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the continuous-time ``(A, B)`` of the linear part.

    State ``[x, v, d, dd, i]`` (carriage position and velocity, contact deflection and its
    rate, motor current); inputs ``[i_dac, F_ext]`` with ``F_ext = F_pr + F_d`` opposing motion.
    """
    m = plant.carriage_mass_kg
    m1 = plant.rotor_mass_kg
    k = plant.contact_stiffness_n_per_m
    c = plant.contact_damping_n_s_per_m
    cv = plant.viscous_damping_n_s_per_m
    kf = plant.force_constant_n_per_a
    tau_i = 1.0 / (2.0 * math.pi * plant.current_bandwidth_hz)
    a = np.zeros((5, 5))
    b = np.zeros((5, 2))
    a[0, 1] = 1.0
    a[1, 1:4] = [-cv / m, k / m, c / m]
    a[2, 3] = 1.0
    # dd' = q'' - x'' = (kf i - k d - c dd) / m1 - (k d + c dd - cv v - F) / M
    a[3, 1:5] = [cv / m, -k / m1 - k / m, -c / m1 - c / m, kf / m1]
    a[4, 4] = -1.0 / tau_i
    b[1, 1] = -1.0 / m
    b[3, 1] = 1.0 / m
    b[4, 0] = 1.0 / tau_i
    return a, b


def discretise(a: np.ndarray, b: np.ndarray, h: float) -> Tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation over ``h``: ``(expm(A h), int_0^h expm(A s) B ds)``."""
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a * h
    aug[:n, n:] = b * h
    e = expm(aug)
    return e[:n, :n], e[:n, n:]


class FrictionDrivePlant:
    """
    The simulated axis, advanced one servo period at a time.

    :param plant: physical parameters.
    :param shared: servo rate, DAC and encoder (shared with the controller's model).
    """

    def __init__(self, plant: PlantConfig, shared: SharedConfig) -> None:
        self.config = plant
        self.dt_s = shared.dt_s
        self.dac = ForceDac(shared.dac_bits, shared.current_max_a, shared.force_constant_n_per_a)
        noise, resolution = shared.encoder.effective
        self.encoder = Encoder(noise, resolution, plant.seed)
        self.friction = make_friction(plant.friction)
        self.substeps = max(1, math.ceil(self.dt_s / plant.substep_max_s - 1e-9))
        self.h_s = self.dt_s / self.substeps
        phi, gam = discretise(*plant_matrices(plant), self.h_s)
        # nothing depends on the absolute position: x is carried exactly, row 0 gives dx
        assert np.all(phi[1:, 0] == 0.0) and phi[0, 0] == 1.0
        # rows x (as dx), v, d, dd on columns v, d, dd, i; friction/load input; DAC input
        self._coef = tuple(float(c) for c in np.concatenate(
            [phi[:4, 1:].ravel(), gam[:4, 1], gam[:, 0], [phi[4, 4]]]))
        self._lsb_a = self.dac.lsb_a
        self._advance = self.friction.advance
        self._force_after = self.friction.force_after
        self._load_a = plant.load.amplitude_n
        self._load_w = 2.0 * math.pi * plant.load.frequency_hz
        self._state = (plant.initial_position_m, 0.0, 0.0, 0.0, 0.0)
        self.tick = 0
        self.code = 0
        self._counts = self.encoder.counts(plant.initial_position_m)

    # -- the tick contract ---------------------------------------------------------------------
    def output(self) -> float:
        """Return the encoder reading of the current tick [m] (already sampled; no new draw)."""
        return self._counts * self.encoder.resolution_m

    def output_counts(self) -> int:
        """Return the encoder reading of the current tick in counts."""
        return self._counts

    def apply(self, force_n: float) -> None:
        """Hold ``force_n`` (quantised by the DAC) for one period and advance to the next tick."""
        self.apply_code(self.dac.code(force_n))

    def apply_code(self, code: int) -> None:
        """Hold a DAC code for one period and advance to the next tick."""
        self.code = code
        i_dac = code * self._lsb_a
        (p0, p1, p2, p3, q0, q1, q2, q3, r0, r1, r2, r3, s0, s1, s2, s3, e0, e1, e2, e3,
         g0, g1, g2, g3, g4, pii) = self._coef
        cx, cv, cd, cdd, ci = g0 * i_dac, g1 * i_dac, g2 * i_dac, g3 * i_dac, g4 * i_dac
        advance = self._advance
        force_after = self._force_after
        f_pr = self.friction.force_n
        x, v, d, dd, i = self._state
        load_a = self._load_a
        if load_a:
            h = self.h_s
            t0 = self.tick * self.dt_s + 0.5 * h
            w = self._load_w
        for n in range(self.substeps):
            f = f_pr + load_a * math.sin(w * (t0 + n * h)) if load_a else f_pr
            dx = p0 * v + p1 * d + p2 * dd + p3 * i + cx + e0 * f
            v, d, dd = (q0 * v + q1 * d + q2 * dd + q3 * i + cv + e1 * f,
                        r0 * v + r1 * d + r2 * dd + r3 * i + cd + e2 * f,
                        s0 * v + s1 * d + s2 * dd + s3 * i + cdd + e3 * f)
            # trapezoidal coupling: the friction force over the sub-step is the mean of its
            # start and (predicted) end values; the linear part is linear in it, so the
            # correction is exact for that mean. Holding the start value alone delays the
            # force by h/2, which undamps the ~70 Hz pre-rolling mode of a free carriage.
            df = 0.5 * (force_after(dx) - f_pr)
            if df:
                dx += e0 * df
                v += e1 * df
                d += e2 * df
                dd += e3 * df
            i = pii * i + ci
            x += dx
            f_pr = advance(dx)
        self._state = (x, v, d, dd, i)
        self.tick += 1
        self._counts = self.encoder.counts(x)

    # -- observation (true state, for tests and diagnostics) -----------------------------------
    @property
    def time_s(self) -> float:
        """Return the time of the current tick, ``tick * dt`` (t = 0 is the first tick)."""
        return self.tick * self.dt_s

    @property
    def position_m(self) -> float:
        """Return the true carriage position x [m]."""
        return self._state[0]

    @property
    def velocity_m_s(self) -> float:
        """Return the true carriage velocity [m/s]."""
        return self._state[1]

    @property
    def applied_force_n(self) -> float:
        """Return the nominal force of the DAC code applied over the last period [N]."""
        return self.dac.force_n(self.code)

    @property
    def friction_force_n(self) -> float:
        """Return the pre-rolling friction force [N]."""
        return self.friction.force_n

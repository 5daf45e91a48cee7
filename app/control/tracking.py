r"""The controller's last stage: the arm tracks the virtual body.

The commanded tip twist is the virtual twist fed forward (plus a lead over the known loop
delay) and a proportional pull onto the virtual pose, so tracking errors never accumulate
into drift:

.. math:: \nu_{cmd} = v_v + t_{lead}\,a_v + w
          + k \begin{bmatrix} p_v - p_B \\ \log(R_v R_B^T) \end{bmatrix}

with ``w`` the optional servo inverse (:class:`ServoInverse`, ``arm.ik.servo_feedforward``).

Differential IK (:class:`~app.control.ik.DifferentialIK`) turns it into joint velocities.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from app.config import Config
from app.control.ik import DifferentialIK, IKResult
from app.control.virtual_body import VirtualStep
from app.maths import rotations as rot
from app.maths.se3 import SE3
from app.model.pa10 import ArmFrames
from app.model.servo import servo_natural_frequency

AUTO_LEAD_MAX_S = 0.010
"""Cap of the automatic feed-forward lead [s]. The lead acts on the virtual acceleration,
which carries the payload's own (delayed) inertial force: measured on astro_landing with
20 ms sensor delay, a 16 ms lead made free flight unstable; 12 ms stayed stable to 30 ms."""


def command_path_lag_s(cfg: Config) -> float:
    r"""The arm's first-order lag behind its command [s]: the command latency
    (``controller.command_latency_s``) plus the drive's velocity lag
    (``arm.servo.velocity_time_constant_s``). A lead of this much on the virtual
    acceleration, :math:`u = v_v + (L + \tau)\,a_v`, undoes both to first order
    (:math:`e^{-sL}/(1 + s\tau) \approx 1 - s(L + \tau)`); the joint servo itself passes a
    velocity ramp without lag (:math:`1 - H(s) \propto s^2`)."""
    return cfg.controller.command_latency_s + cfg.arm.servo.velocity_time_constant_s


def tracking_twist_W(
    virtual: VirtualStep, T_W_B: SE3, k_track_1_s: float, lead_s: float
) -> np.ndarray:
    """(6,) commanded twist of B in W [m/s, rad/s] (module docstring).

    virtual: the body to track. T_W_B: measured pose of B. k_track_1_s: proportional gain
    [1/s]. lead_s: feed-forward lead on the virtual acceleration [s].
    """
    R_v = rot.quat_to_matrix(virtual.quat_W)
    e_rot = rot.matrix_to_rotvec(R_v @ T_W_B.R.T)
    e = np.concatenate([virtual.p_W - T_W_B.p, e_rot])
    return virtual.twist_W + lead_s * virtual.accel_W + k_track_1_s * e


class ServoInverse:
    r"""Feed-forward that inverts the joint servo's model on the virtual acceleration.

    The servo passes :math:`H(s) = (2\zeta\omega s + \omega^2)/(s^2 + 2\zeta\omega s +
    \omega^2)` (``arm.servo``, :func:`app.model.servo.servo_natural_frequency`), so the
    command :math:`u = H^{-1} v = v + w` with

    .. math:: w = \frac{s}{2\zeta\omega s + \omega^2}\, a_v

    makes the arm's velocity the virtual one. Realised without differentiating ``a_v``:
    :math:`y = 2\zeta\omega w - a_v` obeys :math:`\dot y = -\frac{\omega}{2\zeta}(y + a_v)`,
    stepped exactly over each cycle (``a_v`` held). Only the servo's model is inverted: its
    deviations (payload-dependent joint inertia, the command latency) stay.
    """

    def __init__(self, dt: float, omega_n_rad_s: float, zeta: float) -> None:
        """dt: control period [s]; omega_n_rad_s, zeta: the servo's model."""
        self.gain = 1.0 / (2.0 * zeta * omega_n_rad_s)
        self.decay = float(np.exp(-omega_n_rad_s / (2.0 * zeta) * dt))
        self._y = np.zeros(6)

    def reset(self) -> None:
        self._y = np.zeros(6)

    def step(self, accel_W: np.ndarray) -> np.ndarray:
        """(6,) twist to add to the command [m/s, rad/s] for this cycle's virtual
        acceleration [m/s^2, rad/s^2]."""
        w = (self._y + accel_W) * self.gain
        self._y = self.decay * self._y + (self.decay - 1.0) * accel_W
        return w


class Tracking(NamedTuple):
    """What the tracking stage decided this cycle."""

    twist_cmd_W: np.ndarray
    """(6,) commanded twist of B in W [m/s, rad/s]."""
    ik: IKResult
    """The IK solution (joint velocities before the safety gate)."""


class Tracker:
    """Commanded twist and differential IK of the tip point B."""

    def __init__(
        self,
        ik: DifferentialIK,
        T_F_B: SE3,
        dt: float,
        k_track_1_s: float,
        lead_s: float,
        servo_inverse: ServoInverse | None = None,
    ) -> None:
        """T_F_B: the tracked point's frame on the flange. dt: control period [s]."""
        self.ik = ik
        self.servo_inverse = servo_inverse
        self.p_F_B = T_F_B.p
        self.dt = dt
        self.k_track_1_s = k_track_1_s
        self.lead_s = lead_s
        """Feed-forward lead of the arm command over the known loop delay [s]."""

    @classmethod
    def from_config(cls, cfg: Config, T_F_B: SE3) -> Tracker:
        """Gain from ``arm.ik``; a lead only in delay-compensation mode 'lead' (see
        :meth:`lead_of`)."""
        ik = DifferentialIK.from_config(cfg.arm)
        inverse = (
            ServoInverse(cfg.loop.dt, servo_natural_frequency(cfg), cfg.arm.servo.damping_ratio)
            if cfg.arm.ik.servo_feedforward
            else None
        )
        k = cfg.arm.ik.position_gain_1_s
        return cls(ik, T_F_B, cfg.loop.dt, k, cls.lead_of(cfg), inverse)

    @staticmethod
    def lead_of(cfg: Config) -> float:
        """The feed-forward lead [s] of this configuration: in delay-compensation mode
        'lead' ``arm.ik.velocity_lead_s`` (None: the loop delay capped at
        AUTO_LEAD_MAX_S); in mode 'predictor' the arm's command-path lag
        (:func:`command_path_lag_s`: the predictor covers the sensor delay, this the arm's
        own lag behind the virtual body); 0 otherwise ('off' is off)."""
        mode = cfg.controller.delay_compensation.mode
        if mode == "predictor":
            return command_path_lag_s(cfg)
        if mode != "lead":
            return 0.0
        configured = cfg.arm.ik.velocity_lead_s
        if configured is not None:
            return configured
        loop_delay_s = cfg.sensor.delay_s + cfg.controller.command_latency_s
        return min(loop_delay_s, AUTO_LEAD_MAX_S)

    def track(self, q: np.ndarray, frames: ArmFrames, virtual: VirtualStep, T_W_B: SE3) -> Tracking:
        """Twist and joint velocities that bring B (measured T_W_B) onto the virtual body.

        q: (7,) measured joint angles [rad]; frames: their FK pass.
        """
        twist = tracking_twist_W(virtual, T_W_B, self.k_track_1_s, self.lead_s)
        if self.servo_inverse is not None:
            twist = twist + self.servo_inverse.step(virtual.accel_W)
        return Tracking(twist, self.ik.solve(q, twist, self.p_F_B, self.dt, frames))

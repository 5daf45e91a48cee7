r"""Gravity compensation in ASTRO's limb servos on the simulated testbed.

Each control cycle the servos add the torque :math:`\tau = -Q(q, R_{WB}^T g_c)` that holds
the limbs' own weight in the gravity :math:`g_c` they cancel
(:func:`app.model.limb_gravity.servo_gravity_W`: the lab's 1 g less the emulated gravity),
from what the robot knows itself: its joint angles q and its attitude :math:`R_{WB}` (the
IMU's, taken as exact), :math:`Q` the model's gravity torques
(:func:`app.model.astro.limb_gravity_torques`, MuJoCo's to 1e-9 N m). It is applied the way
a position servo takes a feed-forward, as a target offset :math:`\tau / k` (servo
stiffness k), so the servo's torque limit bounds the sum and the target stays within the
joint range (a target at a limit loses the part of the offset beyond it; a joint of zero
stiffness gets none). With :math:`\tau` from the measured q, the static equilibrium
:math:`k(q_t - q) + Q(q) + \tau(q) = 0` is :math:`q = q_t`, and gravity's stiffness
:math:`\partial Q/\partial q` is cancelled too: the limbs answer a contact with k alone, as
in the emulated world. The offset is held over the cycle's physics steps (zero-order hold).
"""

from __future__ import annotations

import mujoco
import numpy as np

from app.config import Config
from app.model.astro import LimbGravity
from app.model.limb_gravity import servo_gravity_W
from app.sim.reference import RobotIds


class LimbGravityCompensation:
    """The limb servos' gravity feed-forward (None from :meth:`of` when there is none)."""

    def __init__(self, model: mujoco.MjModel, ids: RobotIds, cfg: Config) -> None:
        a = ids.limb_servos
        k = model.actuator_gainprm[a, 0]
        self.inv_k = np.where(k > 0.0, 1.0 / np.where(k > 0.0, k, 1.0), 0.0)
        self.lo, self.hi = model.actuator_ctrlrange[a, 0].copy(), model.actuator_ctrlrange[a, 1]
        self.g_W = servo_gravity_W(cfg)
        self.gravity = LimbGravity(cfg.robot)
        self._qpos, self._base = ids.limb_qpos, ids.base_body

    @classmethod
    def of(
        cls, model: mujoco.MjModel, ids: RobotIds, cfg: Config
    ) -> LimbGravityCompensation | None:
        """The compensation of this testbed; None without limbs or with it off."""
        if ids.limb_servos.size == 0 or not servo_gravity_W(cfg).any():
            return None
        return cls(model, ids, cfg)

    def torques(self, data: mujoco.MjData) -> np.ndarray:
        """(3 n,) feed-forward torques [N m] at the state in data (joint angles, attitude)."""
        R_W_B = data.xmat[self._base].reshape(3, 3)
        return -self.gravity.torques(data.qpos[self._qpos], R_W_B.T @ self.g_W)

    def controls(self, u_target: np.ndarray, data: mujoco.MjData) -> np.ndarray:
        """Servo controls (3 n,) [rad]: the targets' offsets u_target plus tau / k, within
        the joint range."""
        u = u_target + self.torques(data) * self.inv_k
        return np.minimum(np.maximum(u, self.lo), self.hi)

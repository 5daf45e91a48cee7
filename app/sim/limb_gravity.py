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

Per cycle it runs as one compiled function (:func:`_controls`, numba, like
:mod:`app.sim.sensor_model`), pinned to the numpy model to 1e-12
(tests/sim/test_limb_gravity.py); the numpy form cost ~80 us a cycle, as much as the
physics steps.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numba import njit

from app.config import Config
from app.model.astro import LimbGravity
from app.model.limb_gravity import servo_gravity_W
from app.sim.reference import RobotIds


class LimbGravityCompensation:
    """The limb servos' gravity feed-forward (None from :meth:`of` when there is none), bound
    to one world's data: it reads the state and writes the controls through views of its
    arrays (they live as long as the data)."""

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, ids: RobotIds, cfg: Config
    ) -> None:
        a = ids.limb_servos
        k = model.actuator_gainprm[a, 0]
        self.inv_k = np.where(k > 0.0, 1.0 / np.where(k > 0.0, k, 1.0), 0.0)
        self.lo = model.actuator_ctrlrange[a, 0].copy()
        self.hi = model.actuator_ctrlrange[a, 1].copy()
        self.g_W = servo_gravity_W(cfg)
        self.gravity = LimbGravity(cfg.robot)
        g = self.gravity
        self._consts = np.array([g.alpha, g.beta, g.gamma])
        self._qpos, self._base, self._servos = ids.limb_qpos, ids.base_body, a
        self._data_qpos, self._data_xmat, self._data_ctrl = data.qpos, data.xmat, data.ctrl
        load_kernel()

    @classmethod
    def of(
        cls, model: mujoco.MjModel, data: mujoco.MjData, ids: RobotIds, cfg: Config
    ) -> LimbGravityCompensation | None:
        """The compensation of this testbed's data; None without limbs or with it off."""
        if ids.limb_servos.size == 0 or not servo_gravity_W(cfg).any():
            return None
        return cls(model, data, ids, cfg)

    def torques(self) -> np.ndarray:
        """(3 n,) feed-forward torques [N m] at the data's state (joint angles, attitude):
        the numpy model, the specification of :meth:`controls`."""
        R_W_B = self._data_xmat[self._base].reshape(3, 3)
        return -self.gravity.torques(self._data_qpos[self._qpos], R_W_B.T @ self.g_W)

    def controls(self, u_target: np.ndarray) -> np.ndarray:
        """Servo controls (3 n,) [rad]: the targets' offsets u_target plus tau / k, within
        the joint range."""
        out = np.empty(len(u_target))
        self._kernel(u_target, out, np.arange(len(u_target)))
        return out

    def apply(self, u_target: np.ndarray) -> None:
        """Write :meth:`controls` into the data's controls (no temporaries: once per control
        cycle)."""
        self._kernel(u_target, self._data_ctrl, self._servos)

    def _kernel(self, u_target: np.ndarray, out: np.ndarray, idx: np.ndarray) -> None:
        _controls(
            u_target, self._data_qpos, self._qpos, self._data_xmat, self._base, self.g_W,
            self.gravity.phi, self._consts, self.inv_k, self.lo, self.hi, out, idx,
        )  # fmt: skip


_loaded = False


def load_kernel() -> None:
    """Load (or compile) the kernel once per process, before any cycle needs it."""
    global _loaded
    if not _loaded:
        z3, i3 = np.zeros(3), np.arange(3)
        eye = np.eye(3).reshape(1, 9)
        _controls(z3, z3, i3, eye, 0, z3, np.zeros(1), z3, z3, z3, z3, np.zeros(3), i3)
        _loaded = True


@njit(cache=True, error_model="numpy")
def _controls(
    u_target: np.ndarray,
    qpos: np.ndarray,
    qadr: np.ndarray,
    xmat_all: np.ndarray,
    base: int,
    g_W: np.ndarray,
    phi: np.ndarray,
    consts: np.ndarray,
    inv_k: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    out: np.ndarray,
    idx: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """:meth:`LimbGravityCompensation.controls` into out[idx] (3 n,): the limb angles
    qpos[qadr], g_B = R^T g_W (R_W_B = xmat_all[base], row-major), the torques of
    :meth:`app.model.astro.LimbGravity.torques` negated, over k, added to u_target, clipped
    to [lo, hi]. consts: alpha, beta, gamma."""
    xmat = xmat_all[base]
    gx = xmat[0] * g_W[0] + xmat[3] * g_W[1] + xmat[6] * g_W[2]
    gy = xmat[1] * g_W[0] + xmat[4] * g_W[1] + xmat[7] * g_W[2]
    gz = xmat[2] * g_W[0] + xmat[5] * g_W[1] + xmat[8] * g_W[2]
    alpha, beta, gamma = consts[0], consts[1], consts[2]
    for i in range(phi.shape[0]):
        a = phi[i] + qpos[qadr[3 * i]]
        ca, sa = math.cos(a), math.sin(a)
        q1 = qpos[qadr[3 * i + 1]]
        q12 = q1 + qpos[qadr[3 * i + 2]]
        c1, s1, c12, s12 = math.cos(q1), math.sin(q1), math.cos(q12), math.sin(q12)
        g_r = gx * ca + gy * sa
        rho = alpha * c1 + beta * c12
        tau = (
            -(gamma + rho) * (gy * ca - gx * sa),
            (alpha * s1 + beta * s12) * g_r + rho * gz,
            beta * (s12 * g_r + c12 * gz),
        )
        for j in range(3):
            k = 3 * i + j
            out[idx[k]] = min(max(u_target[k] + tau[j] * inv_k[k], lo[k]), hi[k])

"""The compiled stages of one control cycle, behind the reference stages' own types.

:class:`CompiledStages` packs the constants of the arm, the mount, the payload and the IK
once into the fixed arrays :mod:`app.control.kernels` reads, runs the front end (FK, mount
poses, contact wrench, Jacobian of B) and the tracking + IK stage, and hands back the same
:class:`~app.model.pa10.ArmFrames`, :class:`~app.model.mount.MountPoses` (or the
:class:`~app.model.mount.ArmPoses` they read) and :class:`~app.control.tracking.Tracking`
the reference stages return (their arrays are views into one fresh block per stage and
cycle: safe to keep; the front end makes each view when it is first read).
"""

from __future__ import annotations

import numpy as np

from app.control import kernels as k
from app.control.ik import DifferentialIK
from app.control.tracking import Tracker, Tracking
from app.control.virtual_body import VirtualStep
from app.control.wrench import G_W, PayloadModel
from app.maths.se3 import SE3
from app.model.mount import Mount, MountPoses
from app.model.pa10 import ArmFrames, PA10Kinematics

_POSE_AT = (k.FRONT_F, k.FRONT_S, k.FRONT_B)
"""Where the flange's, the sensor's and the base's (3, 4) rows start in a front-end block."""


class FrontEnd:
    """Stage 1's results for one cycle: views into the kernel's fresh output block, each
    made when first read (a cycle reads a few of them: the preview reads no T_W_S), and an
    :class:`~app.model.mount.ArmPoses` itself."""

    __slots__ = ("block", "_poses")

    def __init__(self, block: np.ndarray) -> None:
        """block: a :func:`~app.control.kernels.front_end` output (FRONT_SIZE,)."""
        self.block = block
        """The kernel's output block (read by stage 3's kernel)."""
        self._poses: list[SE3 | None] = [None, None, None]

    def _pose(self, i: int) -> SE3:
        """Pose i of the block's flange, sensor and base rows (3, 4), built once."""
        T = self._poses[i]
        if T is None:
            at = _POSE_AT[i]
            M = self.block[at : at + 12].reshape(3, 4)
            T = self._poses[i] = SE3.of_float_arrays(M[:, :3], M[:, 3])
        return T

    @property
    def T_W_F(self) -> SE3:
        """Flange F in W."""
        return self._pose(0)

    @property
    def T_W_S(self) -> SE3:
        """Sensor tool face S in W."""
        return self._pose(1)

    @property
    def T_W_B(self) -> SE3:
        """Robot base B in W."""
        return self._pose(2)

    @property
    def p_W_F(self) -> np.ndarray:
        """(3,) flange origin in W [m]: ``T_W_F.p``, without building the pose."""
        return self.block[k.FRONT_F + 3 : k.FRONT_S : 4]

    @property
    def p_W_B(self) -> np.ndarray:
        """(3,) B's origin in W [m]: ``T_W_B.p``, without building the pose."""
        return self.block[k.FRONT_B + 3 : k.FRONT_WRENCH : 4]

    @property
    def poses(self) -> MountPoses:
        """Flange, sensor and base poses in W."""
        return MountPoses(self.T_W_F, self.T_W_S, self.T_W_B)

    @property
    def wrench_B_W(self) -> np.ndarray:
        """(6,) compensated contact wrench at B in W [N, N m]."""
        return self.block[k.FRONT_WRENCH : k.FRONT_J]

    @property
    def J_B_W(self) -> np.ndarray:
        """(6, 7) geometric Jacobian of B in W (stages 2 and 3)."""
        return self.block[k.FRONT_J : k.FRONT_QUAT_B].reshape(6, k.N_JOINTS)

    @property
    def quat_W_B(self) -> np.ndarray:
        """(4,) orientation of B in W (w, x, y, z), w >= 0: ``T_W_B.quat()``."""
        return self.block[k.FRONT_QUAT_B : k.FRONT_SIZE]

    @property
    def frames(self) -> ArmFrames:
        """Frames 0..7 of the arm in W (built on use: the cycle itself needs none)."""
        rows = self.block[k.FRONT_ROWS : k.FRONT_S].reshape(8, 3, 4)
        return ArmFrames(rows[:7, :, 2], rows[:7, :, 3], self.T_W_F, rows.reshape(8, 12))


def geometry_params(kin: PA10Kinematics, mount: Mount) -> np.ndarray:
    """(GEOM_SIZE,) the DH constants, base height and the mount's T_F_S, T_F_B."""
    consts = [c for joint in kin.dh_constants for c in joint]
    T = [np.hstack([t.R, t.p[:, None]]).reshape(-1) for t in (mount.T_F_S, mount.T_F_B)]
    return np.concatenate([np.array(consts), [kin.base_height_m], *T])


def payload_params(payload: PayloadModel, g_W: np.ndarray = G_W) -> np.ndarray:
    """(PAYLOAD_SIZE,) the payload's bias, gravity map and g_W."""
    return np.concatenate([payload.bias_S, payload._gravity_map.reshape(-1), g_W])


class CompiledStages:
    """Stages 1 and 3 of :class:`~app.control.emulation.EmulationController`, compiled."""

    def __init__(self, kin: PA10Kinematics, mount: Mount, tracker: Tracker) -> None:
        k.load()
        self._geom = geometry_params(kin, mount)
        self._tracker = tracker
        self._ik: DifferentialIK = tracker.ik
        self._ik_params = tracker.ik.kernel_params(tracker.dt, tracker.k_track_1_s, tracker.lead_s)
        self._payload: PayloadModel | None = None
        self._payload_params = np.zeros(k.PAYLOAD_SIZE)

    def front(self, q: np.ndarray, raw_S: np.ndarray, payload: PayloadModel) -> FrontEnd:
        """FK, mount poses, the contact wrench at B and the Jacobian of B (one kernel)."""
        if payload is not self._payload:  # a new tare or calibration
            self._payload_params = payload_params(payload)
            self._payload = payload
        block = np.empty(k.FRONT_SIZE)
        k.front_end(q, raw_S, self._geom, self._payload_params, block)
        return FrontEnd(block)

    def track(self, q: np.ndarray, front: FrontEnd, virtual: VirtualStep) -> Tracking:
        """Tracking twist and differential IK of B (one kernel)."""
        twist_v = virtual.twist_W
        inverse = self._tracker.servo_inverse
        if inverse is not None:  # the command is linear in the twist: the servo inverse adds
            twist_v = twist_v + inverse.step(virtual.accel_W)
        out = np.empty(k.TRACK_SIZE)
        k.track_ik(
            q, front.block, virtual.p_W, virtual.quat_W, twist_v, virtual.accel_W,
            self._ik_params, out,
        )  # fmt: skip
        twist = out[k.TRACK_TWIST : k.TRACK_QD]
        t = self._tracker
        return Tracking(twist, self._ik.result_of_kernel(q, twist, t.p_F_B, t.dt, out))

r"""PA10-7C kinematics: standard DH forward kinematics, frames and the geometric Jacobian.

Standard Denavit-Hartenberg convention, all theta offsets 0 (FACTS.md):

.. math:: T_{i-1,i} = R_z(\theta_i)\,T_z(d_i)\,T_x(a_i)\,R_x(\alpha_i),
          \qquad T_{W,F}(q) = T_z(h_{base}) \prod_{i=1}^{7} T_{i-1,i}(q_i)

Frame 0 is the arm base (z up, at height ``base_height_m`` in W); frame 7 is the flange F.

This runs every cycle of the 1 kHz loop, so the chain is a plain Python loop over seven
precomputed DH constants with ``math.sin``/``math.cos`` and scalar arithmetic (fk ~8 us
here, its result an :class:`ArmFrames` with the flange as an SE3, against ~21 us for the
textbook numpy 4x4 product per joint; see benchmarks/bench_ik.py). Each step uses
``R_i = R_{i-1} R_z(q_i) R_x(alpha_i)`` written out column by column, and
``p_i = p_{i-1} + d_i z_{i-1} + a_i x_i``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from app.errors import ConfigError
from app.maths.se3 import SE3

if TYPE_CHECKING:
    from app.config import ArmConfig

N_JOINTS = 7


Vec3 = tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class ArmFrames:
    """Frames 0..7 in W from one forward-kinematics pass: the base frame 0, joint frames
    1..7; frame 7 is the flange F. Joint i turns about z_{i-1} through o_{i-1}.

    The per-cycle quantities (joint axes, the flange pose) are ready; the matrices of all
    frames are built on first use.
    """

    axes_W: Sequence[Vec3] | np.ndarray
    """Unit axis z_{i-1} of joints i = 1..7, in W [-] (or a (7, 3) array)."""
    origins_W: Sequence[Vec3] | np.ndarray
    """Point o_{i-1} on the axis of joints i = 1..7, in W [m] (or a (7, 3) array)."""
    T_W_F: SE3
    """Pose of the flange F in W."""
    rows: Sequence[tuple[float, ...]] | np.ndarray = field(repr=False)
    """Frames 0..7, each the top three rows [R | p] of its matrix, row-major (12 floats)
    (or an (8, 12) array)."""

    @cached_property
    def matrices(self) -> np.ndarray:
        """(8, 3, 4) [R | p] of frames 0..7 in W."""
        return np.array(self.rows).reshape(N_JOINTS + 1, 3, 4)

    def frame(self, i: int) -> SE3:
        """Pose T_W_i of frame i (0: base, 7: flange)."""
        M = self.matrices
        return SE3(M[i, :, :3], M[i, :, 3])

    @property
    def joint_axes_W(self) -> np.ndarray:
        """(7, 3) axes z_{i-1} of joints 1..7 in W [-]."""
        return np.array(self.axes_W)

    @property
    def joint_origins_W(self) -> np.ndarray:
        """(7, 3) points o_{i-1} on the axes of joints 1..7 in W [m]."""
        return np.array(self.origins_W)


class TipKinematics(NamedTuple):
    """Flange pose, tip point and tip Jacobian from one pass over the chain."""

    T_W_F: SE3
    """Pose of the flange F in W."""
    p_tip_W: np.ndarray
    """(3,) tip point in W [m]."""
    J: np.ndarray
    """(6, 7) geometric Jacobian of the tip point, [linear; angular] in W."""


def _vec7(name: str, values: ArrayLike) -> np.ndarray:
    arr = np.array(values, dtype=float).reshape(-1)
    if arr.shape != (N_JOINTS,):
        raise ConfigError(f"{name}: must have {N_JOINTS} values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: must be finite, got {arr.tolist()}")
    arr.flags.writeable = False
    return arr


def _snap(x: float) -> float:
    """0.0 for |x| < 1e-15 (cos(pi/2) is 6e-17 in floating point), else x."""
    return 0.0 if abs(x) < 1e-15 else x


class PA10Kinematics:
    """Forward kinematics and geometric Jacobian of a 7-joint standard-DH arm (PA10-7C).

    Args:
        alpha_rad: (7,) DH link twists alpha_i [rad].
        a_m: (7,) DH link lengths a_i [m].
        d_m: (7,) DH link offsets d_i [m].
        base_height_m: Height of the base frame above W's origin [m].
        q_min_rad, q_max_rad: (7,) joint position limits [rad]; None: unlimited (+/-inf).
        qd_max_rad_s: (7,) joint velocity limits [rad/s]; None: unlimited (inf).
    """

    def __init__(
        self,
        alpha_rad: ArrayLike,
        a_m: ArrayLike,
        d_m: ArrayLike,
        base_height_m: float = 0.0,
        q_min_rad: ArrayLike | None = None,
        q_max_rad: ArrayLike | None = None,
        qd_max_rad_s: ArrayLike | None = None,
    ) -> None:
        self.alpha_rad = _vec7("alpha_rad", alpha_rad)
        self.a_m = _vec7("a_m", a_m)
        self.d_m = _vec7("d_m", d_m)
        if not math.isfinite(base_height_m):
            raise ConfigError(f"base_height_m: must be finite, got {base_height_m}")
        self.base_height_m = float(base_height_m)
        inf7 = [math.inf] * N_JOINTS
        self.q_min = np.array(q_min_rad if q_min_rad is not None else [-x for x in inf7], float)
        self.q_max = np.array(q_max_rad if q_max_rad is not None else inf7, float)
        self.qd_max = np.array(qd_max_rad_s if qd_max_rad_s is not None else inf7, float)
        for name, arr in (("q_min", self.q_min), ("q_max", self.q_max), ("qd_max", self.qd_max)):
            if arr.shape != (N_JOINTS,) or np.any(np.isnan(arr)):
                raise ConfigError(f"{name}: must have {N_JOINTS} non-NaN values, got {arr}")
            arr.flags.writeable = False
        if np.any(self.q_min >= self.q_max):
            raise ConfigError(f"joint limits: need q_min < q_max, got {self.q_min}, {self.q_max}")
        if np.any(self.qd_max <= 0.0):
            raise ConfigError(f"qd_max: must be > 0, got {self.qd_max.tolist()}")
        # (cos alpha, sin alpha, a, d) per joint; exact zeros for +/-90 deg twists.
        self._consts = [
            (_snap(math.cos(al)), _snap(math.sin(al)), float(a), float(d))
            for al, a, d in zip(self.alpha_rad, self.a_m, self.d_m, strict=True)
        ]

    @property
    def dh_constants(self) -> list[tuple[float, float, float, float]]:
        """(cos alpha_i, sin alpha_i, a_i [m], d_i [m]) per joint, as the chain uses them."""
        return list(self._consts)

    @classmethod
    def from_config(cls, arm_cfg: ArmConfig) -> PA10Kinematics:
        """Build from the ``arm`` config section (degrees converted to radians)."""
        lim = np.deg2rad(arm_cfg.joint_limits_deg)
        return cls(
            np.deg2rad(arm_cfg.dh_alpha_deg),
            arm_cfg.dh_a_m,
            arm_cfg.dh_d_m,
            arm_cfg.base_height_m,
            q_min_rad=-lim,
            q_max_rad=lim,
            qd_max_rad_s=arm_cfg.joint_velocity_limits_rad_s,
        )

    # ------------------------------------------------------------------ core chain

    def chain(self, q: ArrayLike) -> ArmFrames:
        """Frames 0..7 in W (the control loop's one FK pass per cycle).

        Args:
            q: (7,) joint angles [rad].
        """
        qa = np.asarray(q, dtype=float)
        if qa.shape != (N_JOINTS,):
            raise ValueError(f"q: must have shape ({N_JOINTS},), got {qa.shape}")
        cos, sin = math.cos, math.sin
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
        px, py, pz = 0.0, 0.0, self.base_height_m
        rows = [(r00, r01, r02, px, r10, r11, r12, py, r20, r21, r22, pz)]
        axes: list[Vec3] = []
        origins: list[Vec3] = []
        for qi, (ca, sa, a, d) in zip(qa.tolist(), self._consts, strict=True):
            axes.append((r02, r12, r22))
            origins.append((px, py, pz))
            c, s = cos(qi), sin(qi)
            # x_i = R_{i-1} (c, s, 0); u = R_{i-1} (-s, c, 0)
            x0, x1, x2 = c * r00 + s * r01, c * r10 + s * r11, c * r20 + s * r21
            u0, u1, u2 = c * r01 - s * r00, c * r11 - s * r10, c * r21 - s * r20
            px += a * x0 + d * r02
            py += a * x1 + d * r12
            pz += a * x2 + d * r22
            # y_i = ca u + sa z_{i-1}; z_i = -sa u + ca z_{i-1}
            r01, r11, r21 = ca * u0 + sa * r02, ca * u1 + sa * r12, ca * u2 + sa * r22
            r02, r12, r22 = ca * r02 - sa * u0, ca * r12 - sa * u1, ca * r22 - sa * u2
            r00, r10, r20 = x0, x1, x2
            rows.append((r00, r01, r02, px, r10, r11, r12, py, r20, r21, r22, pz))
        R_W_F = np.array((r00, r01, r02, r10, r11, r12, r20, r21, r22)).reshape(3, 3)
        return ArmFrames(axes, origins, SE3(R_W_F, np.array((px, py, pz))), rows)

    @staticmethod
    def jacobian_from_chain(frames: ArmFrames, p_tip_W: ArrayLike) -> np.ndarray:
        r"""Geometric Jacobian (6, 7) [m/rad; 1] of the point p_tip_W (3,) in W [m].

        Revolute joint i about z_{i-1} through o_{i-1}:
        :math:`J_i = [z_{i-1} \times (p_{tip} - o_{i-1});\ z_{i-1}]` (scalar loop: for
        seven 3-vectors it is faster than numpy's element-wise operations).
        """
        tx, ty, tz = np.asarray(p_tip_W, dtype=float).tolist()
        j0, j1, j2, j3, j4, j5 = [], [], [], [], [], []
        for (zx, zy, zz), (ox, oy, oz) in zip(frames.axes_W, frames.origins_W, strict=True):
            rx, ry, rz = tx - ox, ty - oy, tz - oz
            j0.append(zy * rz - zz * ry)
            j1.append(zz * rx - zx * rz)
            j2.append(zx * ry - zy * rx)
            j3.append(zx)
            j4.append(zy)
            j5.append(zz)
        return np.array((j0, j1, j2, j3, j4, j5))

    # ------------------------------------------------------------------ public API

    def fk(self, q: ArrayLike) -> SE3:
        """Flange pose T_W_F for joint angles q (7,) [rad]."""
        return self.chain(q).T_W_F

    def frames(self, q: ArrayLike) -> np.ndarray:
        """(8, 4, 4) homogeneous poses in W of the base frame 0 and joint frames 1..7 (=F)."""
        out = np.zeros((N_JOINTS + 1, 4, 4))
        out[:, :3, :] = self.chain(q).matrices
        out[:, 3, 3] = 1.0
        return out

    def jacobian(self, q: ArrayLike, p_tip_W: ArrayLike | None = None) -> np.ndarray:
        """Geometric Jacobian (6, 7), rows [linear (m/s per rad/s); angular], in W.

        Args:
            q: (7,) joint angles [rad].
            p_tip_W: (3,) point rigidly attached to the flange, in W [m]; None: flange origin.
        """
        ch = self.chain(q)
        return self.jacobian_from_chain(ch, ch.T_W_F.p if p_tip_W is None else p_tip_W)

    def tip_kinematics(self, q: ArrayLike, p_tip_F: ArrayLike | None = None) -> TipKinematics:
        """Flange pose, tip point and tip Jacobian in one chain pass (cheaper than fk + jacobian).

        Args:
            q: (7,) joint angles [rad].
            p_tip_F: (3,) tip point rigidly attached to the flange, in F [m]; None: origin.
        """
        ch = self.chain(q)
        T_W_F = ch.T_W_F
        p_tip_W = T_W_F.p.copy() if p_tip_F is None else T_W_F.apply(p_tip_F)
        return TipKinematics(T_W_F, p_tip_W, self.jacobian_from_chain(ch, p_tip_W))

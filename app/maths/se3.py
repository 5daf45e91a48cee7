r"""Rigid transforms: one frozen type for every frame pose.

``T_A_B = SE3(R_A_B, p_A_B)`` maps B-coordinates to A-coordinates,
:math:`x_A = R_{AB}\,x_B + p_{AB}`, so poses chain like the names do:
``T_W_S = T_W_F @ T_F_S`` and ``T_W_F.inverse() == T_F_W``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from app.maths.rotations import matrix_to_quat, quat_to_matrix


@dataclass(frozen=True, eq=False, slots=True)
class SE3:
    """Pose of a frame B in a frame A: rotation R_A_B (3, 3) [-] and origin p_A_B (3,) [m].

    Frozen: the arrays are not copied, so treat them as read-only (build a new SE3 instead).
    """

    R: np.ndarray
    """(3, 3) rotation matrix R_A_B."""
    p: np.ndarray
    """(3,) position of B's origin in A [m]."""

    def __post_init__(self) -> None:
        R, p = self.R, self.p
        if type(R) is not np.ndarray or R.dtype != np.float64:  # fast path: float arrays
            R = np.asarray(R, dtype=float)
            object.__setattr__(self, "R", R)
        if type(p) is not np.ndarray or p.dtype != np.float64:
            p = np.asarray(p, dtype=float)
            object.__setattr__(self, "p", p)
        if R.shape != (3, 3) or p.shape != (3,):
            raise ValueError(f"SE3: R must be (3, 3) and p (3,), got {R.shape} and {p.shape}")

    @staticmethod
    def of_float_arrays(R: np.ndarray, p: np.ndarray) -> SE3:
        """The pose of R (3, 3) and p (3,), float64 arrays already (a compiled kernel's
        output views, once per control cycle): built without the checks."""
        T = object.__new__(SE3)
        object.__setattr__(T, "R", R)
        object.__setattr__(T, "p", p)
        return T

    @staticmethod
    def identity() -> SE3:
        """The frame itself: R = I, p = 0."""
        return SE3(np.eye(3), np.zeros(3))

    @staticmethod
    def from_quat(quat_wxyz: ArrayLike, p: ArrayLike) -> SE3:
        """From a unit quaternion (w, x, y, z) (normalized first) and a position [m]."""
        return SE3(quat_to_matrix(quat_wxyz), np.asarray(p, dtype=float))

    @staticmethod
    def from_matrix(T: ArrayLike) -> SE3:
        """From a homogeneous matrix (4, 4) (or its top three rows (3, 4))."""
        M = np.asarray(T, dtype=float)
        if M.shape not in ((4, 4), (3, 4)):
            raise ValueError(f"SE3.from_matrix: need (4, 4) or (3, 4), got {M.shape}")
        return SE3(M[:3, :3], M[:3, 3])

    def quat(self) -> np.ndarray:
        """Rotation as a unit quaternion (4,) (w, x, y, z) with w >= 0."""
        return matrix_to_quat(self.R)

    def as_matrix(self) -> np.ndarray:
        """Homogeneous matrix (4, 4)."""
        out = np.eye(4)
        out[:3, :3] = self.R
        out[:3, 3] = self.p
        return out

    def compose(self, other: SE3) -> SE3:
        """T_A_C = T_A_B @ T_B_C (self is T_A_B, other T_B_C)."""
        return SE3(self.R @ other.R, self.p + self.R @ other.p)

    def __matmul__(self, other: SE3) -> SE3:
        return self.compose(other)

    def inverse(self) -> SE3:
        """T_B_A of T_A_B: (R^T, -R^T p)."""
        Rt = self.R.T
        return SE3(Rt, -(Rt @ self.p))

    def apply(self, points_B: ArrayLike) -> np.ndarray:
        """Points given in B, in A [m]: R p_B + p; (3,) or (n, 3)."""
        pts = np.asarray(points_B, dtype=float)
        return pts @ self.R.T + self.p if pts.ndim == 2 else self.R @ pts + self.p

    def rotate(self, vectors_B: ArrayLike) -> np.ndarray:
        """Free vectors (directions, forces) given in B, in A: R v_B; (3,) or (n, 3)."""
        v = np.asarray(vectors_B, dtype=float)
        return v @ self.R.T if v.ndim == 2 else self.R @ v

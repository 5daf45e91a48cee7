r"""Rotations, in one place: unit quaternions (w, x, y, z), rotation vectors, matrices.

Quaternions are Hamilton, scalar first, and represent the rotation of a frame in the
world: ``quat_W_B`` maps B-coordinates to W-coordinates,
``R_W_B = quat_to_matrix(quat_W_B)``. A world-frame rotation increment ``delta_W`` is
applied by left multiplication: ``quat_mul(quat_exp(delta_W), quat_W_B)``.

Every function takes and returns numpy arrays of one rotation ((4,) quaternion, (3,)
rotation vector, (3, 3) matrix). The arithmetic runs on Python floats (``tolist``), which
for a single rotation is several times faster than numpy element-wise operations; the
1 kHz controller calls them every cycle. Pinned against scipy and MuJoCo in
tests/maths/test_rotations.py.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

_SMALL_ANGLE = 1e-6
"""Below this rotation angle [rad] the series form of exp is used."""
_SMALL_SIN = 1e-8
"""Below this |vector part| of a quaternion the series form of log is used."""


def _floats(values: ArrayLike, n: int, name: str) -> list[float]:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"{name}: must have shape ({n},), got {arr.shape}")
    return arr.tolist()


def quat_mul(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Hamilton product a * b of two quaternions (4,) (w, x, y, z)."""
    aw, ax, ay, az = _floats(a, 4, "quaternion a")
    bw, bx, by, bz = _floats(b, 4, "quaternion b")
    return np.array(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        )
    )


def quat_conj(q: ArrayLike) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    w, x, y, z = _floats(q, 4, "quaternion")
    return np.array((w, -x, -y, -z))


def _unit(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) / |(w, x, y, z)|."""
    inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return w * inv, x * inv, y * inv, z * inv


def quat_normalize(q: ArrayLike) -> np.ndarray:
    """Unit quaternion q / |q|."""
    return np.array(_unit(*_floats(q, 4, "quaternion")))


def quat_exp(rotvec: ArrayLike) -> np.ndarray:
    r"""Unit quaternion (4,) of a rotation vector (3,) [rad]: (cos(θ/2), sin(θ/2) n)."""
    x, y, z = _floats(rotvec, 3, "rotation vector")
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < _SMALL_ANGLE:
        s = 0.5 - angle * angle / 48.0  # sin(θ/2)/θ
        c = 1.0 - angle * angle / 8.0
    else:
        s = math.sin(0.5 * angle) / angle
        c = math.cos(0.5 * angle)
    return np.array((c, s * x, s * y, s * z))


def quat_log(q: ArrayLike) -> np.ndarray:
    """Rotation vector (3,) [rad] of a unit quaternion, angle in [0, pi] (shortest rotation)."""
    w, x, y, z = _floats(q, 4, "quaternion")
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    if n < _SMALL_SIN:
        factor = 2.0 / w  # 2 atan(n/w)/n, error ~ n^2/3
    else:
        factor = 2.0 * math.atan2(n, w) / n
    return np.array((factor * x, factor * y, factor * z))


def quat_to_matrix(q: ArrayLike) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (normalized first)."""
    w, x, y, z = _unit(*_floats(q, 4, "quaternion"))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: ArrayLike) -> np.ndarray:
    """Unit quaternion (4,) with w >= 0 of a rotation matrix (3, 3) (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    if m.shape != (3, 3):
        raise ValueError(f"rotation matrix: must have shape (3, 3), got {m.shape}")
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m.tolist()
    tr = m00 + m11 + m22
    if tr >= max(m00, m11, m22):
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    w, x, y, z = _unit(*q)
    return np.array((-w, -x, -y, -z) if w < 0.0 else (w, x, y, z))


def matrix_to_rotvec(R: ArrayLike) -> np.ndarray:
    """Rotation vector (axis * angle) (3,) [rad] of a rotation matrix, angle in [0, pi]."""
    return quat_log(matrix_to_quat(R))


def rot_x(angle_rad: float) -> np.ndarray:
    """Rotation matrix (3, 3) about x by angle_rad [rad]."""
    c, s = float(np.cos(angle_rad)), float(np.sin(angle_rad))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> np.ndarray:
    """Rotation matrix (3, 3) about y by angle_rad [rad]; a positive angle tilts +x down."""
    c, s = float(np.cos(angle_rad)), float(np.sin(angle_rad))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle_rad: float) -> np.ndarray:
    """Rotation matrix (3, 3) about z by angle_rad [rad]."""
    c, s = float(np.cos(angle_rad)), float(np.sin(angle_rad))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def skew(v: ArrayLike) -> np.ndarray:
    """Cross-product matrix [v]x (3, 3): skew(a) @ b == a x b."""
    x, y, z = _floats(v, 3, "vector")
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def cross3(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """a x b for two (3,) vectors (faster than np.cross for single vectors)."""
    ax, ay, az = _floats(a, 3, "vector a")
    bx, by, bz = _floats(b, 3, "vector b")
    return np.array([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx])

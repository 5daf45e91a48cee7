r"""The control cycle's compiled stages (numba): the same maths as the reference modules.

Every stage of one cycle that the reference Python code (:mod:`app.model.pa10`,
:mod:`app.control.wrench`, :mod:`app.control.admittance`, :mod:`app.control.tracking`,
:mod:`app.control.ik`, :mod:`app.control.joint_estimator`,
:mod:`app.control.delay_compensation`, :mod:`app.control.safety`) does with small numpy
temporaries and Python floats runs here as one compiled function on fixed-size float64
arrays, writing into arrays the caller owns:

0. :func:`smoother_update`: the joint accelerations at the F/T sample's age;
1. :func:`front_end`: forward kinematics (the DH chain), the mount's sensor and base
   poses, the compensated contact wrench at B, the Jacobian of B and B's quaternion;
2. :func:`passivity_step`: the passivity observer and controller;
   :func:`force_predictor_step`: the force predictor; :func:`admittance_step`: eq. (1)'s
   linear step and the orientation update;
3. :func:`track_ik`: the tracking twist and the differential IK with its limits;
4. :func:`limits_hold`: the safety supervisor's array checks (its messages stay Python).

The stages are pure functions of their arguments (no globals, no I/O), compiled once and
cached on disk (``cache=True``: the first start of a new version compiles, later ones
load; :func:`load` does it before the first cycle). Floating-point errors follow numpy
(``error_model="numpy"``: 1/0 is inf, as in the reference, never an exception). Each is
pinned to its reference to 1e-12 on random states (tests/control/test_kernels.py), so the
two cannot drift; the reference stays the readable specification, and
``EmulationController(cfg, compiled=False)`` runs it.

Layouts (row-major, SI units) are fixed by the constants below; :class:`FrontLayout`
names the slices of :func:`front_end`'s output.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

N_JOINTS = 7

# ---------------------------------------------------------------------- layouts

FRONT_ROWS = 0
"""front_end output: frames 0..7 as [R | p] rows (8, 12) ..."""
FRONT_F = 84
"""... (the flange pose [R | p], frame 7, the last of them) ..."""
FRONT_S = 96
"""... the sensor pose [R | p] (12) ..."""
FRONT_B = 108
"""... the base pose [R | p] (12) ..."""
FRONT_WRENCH = 120
"""... the compensated contact wrench at B in W (6) ..."""
FRONT_J = 126
"""... the Jacobian of B (6, 7) ..."""
FRONT_QUAT_B = 168
"""... and the orientation of B as a unit quaternion (w, x, y, z), w >= 0 (4)."""
FRONT_SIZE = 172

GEOM_SIZE = 4 * N_JOINTS + 1 + 12 + 12
"""Geometry parameters: (cos alpha, sin alpha, a, d) per joint, base height, T_F_S, T_F_B."""
PAYLOAD_SIZE = 6 + 18 + 3
"""Payload parameters: bias_S (6), gravity map (6, 3), g_W (3)."""

IK_VEC = 9
"""IK parameters: nine (7,) vectors (q_rest, centre, half_free, zone_hi, zone_lo, q_min,
q_max, inv_qd_max, workspace box lo/hi in the first three of the last) ..."""
IK_SCALARS = 10
"""... then k_ns, lam0^2, lam_max^2, eps^2, margin, qd_peak, dt, k_track, lead, ns_gain."""
IK_SIZE = IK_VEC * N_JOINTS + IK_SCALARS

TRACK_TWIST = 0
TRACK_QD = 6
TRACK_INFO = 13
"""track_ik output: twist (6), qd (7), info: status, sigma_min, scale, velocity scale,
flags (1 velocity limit, 2 position step), removed-joint bits, in workspace."""
TRACK_SIZE = 20
STATUS_OK = 0.0
STATUS_BAD_INPUT = 1.0
STATUS_BAD_SOLUTION = 2.0
FLAG_VELOCITY = 1
FLAG_POSITION = 2

STEP_SAFETY = 1.0 - 1e-9
"""As app.control.ik: stop this fraction of the way to a limit (rounding margin)."""
SMALL_ANGLE = 1e-6
SMALL_SIN = 1e-8
"""As app.maths.rotations: series forms of exp and log below these."""


class FrontLayout(NamedTuple):
    """Named views into one front_end output block."""

    rows: np.ndarray
    """(8, 3, 4) [R | p] of frames 0..7 in W."""
    S: np.ndarray
    """(3, 4) sensor pose in W."""
    B: np.ndarray
    """(3, 4) base pose in W."""
    wrench_B_W: np.ndarray
    """(6,) compensated contact wrench at B in W [N, N m]."""
    J_B: np.ndarray
    """(6, 7) geometric Jacobian of B's origin, [linear; angular] in W."""

    @staticmethod
    def of(block: np.ndarray) -> FrontLayout:
        return FrontLayout(
            block[FRONT_ROWS:FRONT_S].reshape(8, 3, 4),
            block[FRONT_S:FRONT_B].reshape(3, 4),
            block[FRONT_B:FRONT_WRENCH].reshape(3, 4),
            block[FRONT_WRENCH:FRONT_J],
            block[FRONT_J:FRONT_QUAT_B].reshape(6, N_JOINTS),
        )


# ---------------------------------------------------------------------- rotations


@njit(cache=True, error_model="numpy")
def _quat_normalize(q: np.ndarray) -> None:  # pragma: no cover - compiled
    inv = 1.0 / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for i in range(4):
        q[i] *= inv


@njit(cache=True, error_model="numpy")
def _quat_mul(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    out[0] = aw * bw - ax * bx - ay * by - az * bz
    out[1] = aw * bx + ax * bw + ay * bz - az * by
    out[2] = aw * by - ax * bz + ay * bw + az * bx
    out[3] = aw * bz + ax * by - ay * bx + az * bw


@njit(cache=True, error_model="numpy")
def _quat_exp(x: float, y: float, z: float, out: np.ndarray) -> None:  # pragma: no cover
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < SMALL_ANGLE:
        s = 0.5 - angle * angle / 48.0
        c = 1.0 - angle * angle / 8.0
    else:
        s = math.sin(0.5 * angle) / angle
        c = math.cos(0.5 * angle)
    out[0], out[1], out[2], out[3] = c, s * x, s * y, s * z


@njit(cache=True, error_model="numpy")
def _quat_log(q: np.ndarray, out: np.ndarray, o: int) -> None:  # pragma: no cover
    w, x, y, z = q[0], q[1], q[2], q[3]
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    if n < SMALL_SIN:
        factor = 2.0 / w
    else:
        factor = 2.0 * math.atan2(n, w) / n
    out[o], out[o + 1], out[o + 2] = factor * x, factor * y, factor * z


@njit(cache=True, error_model="numpy")
def _matrix_to_quat(m: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """Shepperd's method, w >= 0 (app.maths.rotations.matrix_to_quat)."""
    m00, m01, m02 = m[0, 0], m[0, 1], m[0, 2]
    m10, m11, m12 = m[1, 0], m[1, 1], m[1, 2]
    m20, m21, m22 = m[2, 0], m[2, 1], m[2, 2]
    tr = m00 + m11 + m22
    if tr >= max(m00, m11, m22):
        s = 2.0 * math.sqrt(1.0 + tr)
        out[0], out[1], out[2], out[3] = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        out[0], out[1], out[2], out[3] = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 >= m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        out[0], out[1], out[2], out[3] = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        out[0], out[1], out[2], out[3] = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    _quat_normalize(out)
    if out[0] < 0.0:
        for i in range(4):
            out[i] = -out[i]


@njit(cache=True, error_model="numpy")
def _quat_to_matrix(q: np.ndarray, R: np.ndarray) -> None:  # pragma: no cover
    """Rotation matrix of a quaternion, normalized first (app.maths.rotations)."""
    inv = 1.0 / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w, x, y, z = q[0] * inv, q[1] * inv, q[2] * inv, q[3] * inv
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)


# ---------------------------------------------------------------------- stage 0

SMOOTH_HEAD = 0
"""Smoother state (SMOOTH_STATE,): the ring's next slot, ..."""
SMOOTH_COUNT = 1
"""... the samples in it, ..."""
SMOOTH_T_FIRST = 2
"""... and the time of the first sample since the reset [s]."""
SMOOTH_STATE = 3


@njit(cache=True, error_model="numpy")
def smoother_update(
    q_ring: np.ndarray,
    t_ring: np.ndarray,
    state: np.ndarray,
    q: np.ndarray,
    t_s: float,
    span_s: float,
    tol_s: float,
    qdd: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """JointAccelerationSmoother.update: the sample q (size,) at t_s [s] enters the ring
    (q_ring (n, size), t_ring (n,), state (SMOOTH_STATE,)) unless its time stamp repeats
    the last one; once the window is covered qdd (size,) becomes 2 c2 of the least-squares
    quadratic over the samples inside it (in place; unchanged otherwise)."""
    n, size = q_ring.shape
    head, count = int(state[SMOOTH_HEAD]), int(state[SMOOTH_COUNT])
    if count > 0:
        if abs(t_s - t_ring[(head - 1) % n]) < tol_s:
            return
    else:
        state[SMOOTH_T_FIRST] = t_s
    for i in range(size):
        q_ring[head, i] = q[i]
    t_ring[head] = t_s
    count = min(count + 1, n)
    state[SMOOTH_HEAD] = (head + 1) % n
    state[SMOOTH_COUNT] = count
    if t_s - state[SMOOTH_T_FIRST] < span_s - tol_s:
        return
    lo = t_s - span_s - tol_s  # the window; the ring is filled from slot 0
    m0 = 0.0
    t_sum = 0.0
    for j in range(count):
        if t_ring[j] >= lo:
            m0 += 1.0
            t_sum += t_ring[j]
    if m0 < 3.0:
        return
    t_mean = t_sum / m0
    m1 = m2 = m3 = m4 = 0.0
    for j in range(count):
        if t_ring[j] >= lo:
            x = t_ring[j] - t_mean
            x2 = x * x
            m1 += x
            m2 += x2
            m3 += x * x2
            m4 += x2 * x2
    c0, c1, c2 = m1 * m3 - m2 * m2, m1 * m2 - m0 * m3, m0 * m2 - m1 * m1
    det = m2 * c0 + m3 * c1 + m4 * c2
    r0, r1, r2 = c0 / det, c1 / det, c2 / det
    for i in range(size):
        qdd[i] = 0.0
    for j in range(count):
        if t_ring[j] >= lo:
            x = t_ring[j] - t_mean
            c = 2.0 * (x * (r1 + r2 * x) + r0)  # acceleration = 2 c2
            for i in range(size):
                qdd[i] += c * q_ring[j, i]


# ---------------------------------------------------------------------- stage 1


@njit(cache=True, error_model="numpy")
def _compose(A: np.ndarray, Bm: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """[R | p] of T_A_C = T_A_B T_B_C, all (3, 4)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * Bm[0, j] + A[i, 1] * Bm[1, j] + A[i, 2] * Bm[2, j]
        out[i, 3] = A[i, 3] + (A[i, 0] * Bm[0, 3] + A[i, 1] * Bm[1, 3] + A[i, 2] * Bm[2, 3])


@njit(cache=True, error_model="numpy")
def front_end(
    q: np.ndarray, raw_S: np.ndarray, geom: np.ndarray, payload: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    r"""Stage 1 into ``out`` (FRONT_SIZE,): FK chain, mount poses, wrench at B, J of B,
    B's quaternion.

    q: (7,) joint angles [rad]. raw_S: (6,) raw sensor wrench [N, N m] (NaN stays NaN).
    geom: (GEOM_SIZE,) DH constants, base height, T_F_S, T_F_B. payload: (PAYLOAD_SIZE,).
    Same operations in the same order as PA10Kinematics.chain, Mount.poses,
    contact_wrench_B_W, PA10Kinematics.jacobian_from_chain and SE3.quat.
    """
    rows = out[FRONT_ROWS:FRONT_S].reshape(8, 3, 4)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, geom[4 * N_JOINTS]
    for k in range(8):
        if k > 0:
            ca, sa, a, d = geom[4 * k - 4], geom[4 * k - 3], geom[4 * k - 2], geom[4 * k - 1]
            c, s = math.cos(q[k - 1]), math.sin(q[k - 1])
            x0, x1, x2 = c * r00 + s * r01, c * r10 + s * r11, c * r20 + s * r21
            u0, u1, u2 = c * r01 - s * r00, c * r11 - s * r10, c * r21 - s * r20
            px += a * x0 + d * r02
            py += a * x1 + d * r12
            pz += a * x2 + d * r22
            r01, r11, r21 = ca * u0 + sa * r02, ca * u1 + sa * r12, ca * u2 + sa * r22
            r02, r12, r22 = ca * r02 - sa * u0, ca * r12 - sa * u1, ca * r22 - sa * u2
            r00, r10, r20 = x0, x1, x2
        f = rows[k]
        f[0, 0], f[0, 1], f[0, 2], f[0, 3] = r00, r01, r02, px
        f[1, 0], f[1, 1], f[1, 2], f[1, 3] = r10, r11, r12, py
        f[2, 0], f[2, 1], f[2, 2], f[2, 3] = r20, r21, r22, pz
    g0 = 4 * N_JOINTS + 1
    S = out[FRONT_S:FRONT_B].reshape(3, 4)
    B = out[FRONT_B:FRONT_WRENCH].reshape(3, 4)
    _compose(rows[7], geom[g0 : g0 + 12].reshape(3, 4), S)
    _compose(rows[7], geom[g0 + 12 : g0 + 24].reshape(3, 4), B)
    # Wrench: raw - (bias + G (g_W R_W_S)), then about B and into W.
    gmap = payload[6:24].reshape(6, 3)
    gx = payload[24] * S[0, 0] + payload[25] * S[1, 0] + payload[26] * S[2, 0]
    gy = payload[24] * S[0, 1] + payload[25] * S[1, 1] + payload[26] * S[2, 1]
    gz = payload[24] * S[0, 2] + payload[25] * S[1, 2] + payload[26] * S[2, 2]
    w = np.empty(6)
    for i in range(6):
        w[i] = raw_S[i] - (payload[i] + (gmap[i, 0] * gx + gmap[i, 1] * gy + gmap[i, 2] * gz))
    wr = out[FRONT_WRENCH:FRONT_J]
    for i in range(3):
        wr[i] = S[i, 0] * w[0] + S[i, 1] * w[1] + S[i, 2] * w[2]
    dx, dy, dz = S[0, 3] - B[0, 3], S[1, 3] - B[1, 3], S[2, 3] - B[2, 3]
    cx = dy * wr[2] - dz * wr[1]
    cy = dz * wr[0] - dx * wr[2]
    cz = dx * wr[1] - dy * wr[0]
    for i in range(3):
        wr[3 + i] = S[i, 0] * w[3] + S[i, 1] * w[4] + S[i, 2] * w[5]
    wr[3] += cx
    wr[4] += cy
    wr[5] += cz
    # Jacobian of B: J_i = [z_{i-1} x (p_B - o_{i-1}); z_{i-1}].
    J = out[FRONT_J:FRONT_QUAT_B].reshape(6, N_JOINTS)
    tx, ty, tz = B[0, 3], B[1, 3], B[2, 3]
    for i in range(N_JOINTS):
        f = rows[i]
        zx, zy, zz = f[0, 2], f[1, 2], f[2, 2]
        rx, ry, rz = tx - f[0, 3], ty - f[1, 3], tz - f[2, 3]
        J[0, i] = zy * rz - zz * ry
        J[1, i] = zz * rx - zx * rz
        J[2, i] = zx * ry - zy * rx
        J[3, i], J[4, i], J[5, i] = zx, zy, zz
    _matrix_to_quat(B[:, :3], out[FRONT_QUAT_B:FRONT_SIZE])


# ---------------------------------------------------------------------- stage 2


ADM_DX = 0
ADM_V = 6
ADM_ACCEL = 12
ADM_P = 18
"""admittance_step output: dx (6), v (6), the acceleration over the step (6), p_W (3)."""
ADM_SIZE = 21


@njit(cache=True, error_model="numpy")
def admittance_step(
    M: np.ndarray,
    u: np.ndarray,
    quat: np.ndarray,
    quat0_inv: np.ndarray,
    rotation: bool,
    mK: np.ndarray,
    p0: np.ndarray,
    dt: float,
    m_extra: float,
    out: np.ndarray,
) -> float:  # pragma: no cover - compiled
    """Eq. (1)'s step: out[:12] = M (12, 18) u (18,) = [dx_n, v_n]; with rotation the
    orientation quat (4,) advances in place and out[3:6] becomes log(quat quat0^-1); u's
    state part becomes out[:12], then out[12:18] = (v_n - v_{n-1}) / dt and out[18:21] =
    p0 + dx_n[:3] (AdmittanceController.step; out (ADM_SIZE,)). Returns the energy of the
    new state, 1/2 sum m v^2 + 1/2 sum K dx^2 [J] (mK: (12,) m then K). m_extra > 0: the
    input's translational part first becomes AdmittanceController.with_own_inertia's (the
    same operations, in the same order)."""
    if m_extra > 0.0:
        for i in range(3):
            free = M[6 + i, i] * u[i] + (M[6 + i, 6 + i] - 1.0) * u[6 + i]
            u[12 + i] = (u[12 + i] - m_extra * free / dt) / (1.0 + m_extra * M[6 + i, 12 + i] / dt)
    for i in range(12):
        acc = 0.0
        for j in range(18):
            acc += M[i, j] * u[j]
        out[i] = acc
    if rotation:
        delta = np.empty(4)
        tmp = np.empty(4)
        _quat_exp(out[3] - u[3], out[4] - u[4], out[5] - u[5], delta)
        _quat_mul(delta, quat, tmp)
        _quat_normalize(tmp)
        quat[:] = tmp
        _quat_mul(quat, quat0_inv, tmp)
        _quat_log(tmp, out, 3)
    for i in range(6):
        out[ADM_ACCEL + i] = (out[ADM_V + i] - u[ADM_V + i]) / dt
    for i in range(3):
        out[ADM_P + i] = p0[i] + out[i]
    u[:12] = out[:12]
    ev = 0.0
    ex = 0.0
    for i in range(6):
        ev += mK[i] * (out[6 + i] * out[6 + i])
        ex += mK[6 + i] * (out[i] * out[i])
    return 0.5 * (ev + ex)


# ---------------------------------------------------------------------- stage 3


JACOBI_SWEEPS = 30
"""Most sweeps of the cyclic Jacobi eigensolver (a 6 x 6 converges in 5-8)."""
JACOBI_TOL = 2.3e-16
"""An off-diagonal entry below this times the trace counts as zero (machine epsilon: the
rounding level; the eigenvalues it leaves out are of its square over their gap)."""


@njit(cache=True, error_model="numpy")
def _sym_eig(A: np.ndarray, s: np.ndarray, U: np.ndarray) -> None:  # pragma: no cover
    """Eigenvalues s (n,) ascending and eigenvectors U (n, n) (columns) of the symmetric
    A (n, n), which is overwritten: cyclic Jacobi rotations (as LAPACK's to ~1e-15)."""
    n = A.shape[0]
    trace = 0.0
    for i in range(n):
        trace += abs(A[i, i])
        for j in range(n):
            U[i, j] = 1.0 if i == j else 0.0
    tol = JACOBI_TOL * trace
    for _ in range(JACOBI_SWEEPS):
        rotated = False
        for pp in range(n - 1):
            for qq in range(pp + 1, n):
                apq = A[pp, qq]
                app, aqq = A[pp, pp], A[qq, qq]
                if abs(apq) <= tol:
                    A[pp, qq] = A[qq, pp] = 0.0
                    continue
                rotated = True
                theta = (aqq - app) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                sn = t * c
                for r in range(n):
                    arp, arq = A[r, pp], A[r, qq]
                    A[r, pp] = c * arp - sn * arq
                    A[r, qq] = sn * arp + c * arq
                for r in range(n):
                    apr, aqr = A[pp, r], A[qq, r]
                    A[pp, r] = c * apr - sn * aqr
                    A[qq, r] = sn * apr + c * aqr
                for r in range(n):
                    urp, urq = U[r, pp], U[r, qq]
                    U[r, pp] = c * urp - sn * urq
                    U[r, qq] = sn * urp + c * urq
        if not rotated:
            break
    for i in range(n):
        s[i] = A[i, i]
    for i in range(1, n):  # insertion sort, ascending, columns of U along
        j = i
        while j > 0 and s[j - 1] > s[j]:
            s[j - 1], s[j] = s[j], s[j - 1]
            for r in range(n):
                U[r, j - 1], U[r, j] = U[r, j], U[r, j - 1]
            j -= 1


@njit(cache=True, error_model="numpy")
def _dls(
    J: np.ndarray, e: np.ndarray, lam0_sq: float, lam_max_sq: float, eps_sq: float, dq: np.ndarray
) -> float:  # pragma: no cover - compiled
    """dq = J^# e with per-direction adaptive damping (DifferentialIK._dls); sigma_min."""
    m, n = J.shape
    A = np.empty((m, m))
    for i in range(m):
        for j in range(i, m):
            acc = 0.0
            for c in range(n):
                acc += J[i, c] * J[j, c]
            A[i, j] = A[j, i] = acc
    s = np.empty(m)
    U = np.empty((m, m))
    _sym_eig(A, s, U)
    s_min = s[0]
    w = np.empty(m)
    if s_min >= eps_sq and s_min > 0.0:
        for i in range(m):
            w[i] = 1.0 / (s[i] + lam0_sq)
    else:
        s_min = max(s_min, 0.0)
        for i in range(m):
            si = max(s[i], 0.0)
            grow = max(1.0 - si / eps_sq, 0.0) if eps_sq > 0.0 else 0.0
            w[i] = 1.0 / (si + lam0_sq + lam_max_sq * grow)
    y = np.empty(m)
    for i in range(m):
        acc = 0.0
        for r in range(m):
            acc += U[r, i] * e[r]
        y[i] = w[i] * acc
    x = np.empty(m)
    for r in range(m):
        acc = 0.0
        for i in range(m):
            acc += U[r, i] * y[i]
        x[r] = acc
    for c in range(n):
        acc = 0.0
        for r in range(m):
            acc += J[r, c] * x[r]
        dq[c] = acc
    return math.sqrt(s_min)


@njit(cache=True, error_model="numpy")
def track_ik(
    q: np.ndarray,
    front: np.ndarray,
    p_v: np.ndarray,
    quat_v: np.ndarray,
    twist_v: np.ndarray,
    accel_v: np.ndarray,
    p: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""Stage 3 into ``out`` (TRACK_SIZE,): tracking twist (tracking_twist_W) and the
    differential IK of B (DifferentialIK.solve with the front end's Jacobian).

    q: (7,) [rad]. front: a front_end block. p_v (3,), quat_v (4,), twist_v (6,), accel_v
    (6,): the virtual body's position, orientation, twist and acceleration in W.
    p: (IK_SIZE,) parameters.
    """
    n = N_JOINTS
    q_rest, centre, half_free = p[0:n], p[n : 2 * n], p[2 * n : 3 * n]
    zone_hi, zone_lo = p[3 * n : 4 * n], p[4 * n : 5 * n]
    q_min, q_max, inv_qd_max = p[5 * n : 6 * n], p[6 * n : 7 * n], p[7 * n : 8 * n]
    box = p[8 * n : 9 * n]
    s0 = IK_VEC * n
    lam0_sq, lam_max_sq, eps_sq = p[s0 + 1], p[s0 + 2], p[s0 + 3]
    margin, qd_peak, dt = p[s0 + 4], p[s0 + 5], p[s0 + 6]
    k_track, lead, ns_gain = p[s0 + 7], p[s0 + 8], p[s0 + 9]
    B = front[FRONT_B:FRONT_WRENCH].reshape(3, 4)
    J = front[FRONT_J:FRONT_QUAT_B].reshape(6, n)
    F = front[FRONT_ROWS:FRONT_S].reshape(8, 3, 4)[7]
    twist = out[TRACK_TWIST:TRACK_QD]
    qd = out[TRACK_QD:TRACK_INFO]
    info = out[TRACK_INFO:TRACK_SIZE]
    # Tracking twist: v + lead a + k [p_v - p_B; log(R_v R_B^T)].
    R_v = np.empty((3, 3))
    _quat_to_matrix(quat_v, R_v)
    E = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            E[i, j] = R_v[i, 0] * B[j, 0] + R_v[i, 1] * B[j, 1] + R_v[i, 2] * B[j, 2]
    qe = np.empty(4)
    _matrix_to_quat(E, qe)
    e = np.empty(6)
    for i in range(3):
        e[i] = p_v[i] - B[i, 3]
    _quat_log(qe, e, 3)
    for i in range(6):
        twist[i] = twist_v[i] + lead * accel_v[i] + k_track * e[i]
    info[:] = 0.0
    x, y, zf = F[0, 3], F[1, 3], F[2, 3]
    inside = box[0] <= x <= box[3] and box[1] <= y <= box[4] and box[2] <= zf <= box[5]
    info[6] = 1.0 if inside else 0.0
    total = 0.0
    for i in range(n):
        total += q[i]
    for i in range(6):
        total += twist[i]
    if not (math.isfinite(total + dt) and dt > 0.0):
        qd[:] = 0.0
        info[0] = STATUS_BAD_INPUT
        return
    # Steps 1-3: null-space pull, DLS, removal of joints moving out of a margin zone.
    z = np.empty(n)
    in_zone = False
    for i in range(n):
        z[i] = ns_gain * (q_rest[i] - q[i])
        if abs(q[i] - centre[i]) - half_free[i] >= 0.0:
            in_zone = True
    Jm = J.copy()
    dq = np.empty(n)
    removed = 0
    sigma_min = 0.0
    r = np.empty(6)
    for _ in range(n + 1):
        for i in range(6):
            acc = 0.0
            for c in range(n):
                acc += Jm[i, c] * z[c]
            r[i] = twist[i] - acc
        sigma_min = _dls(Jm, r, lam0_sq, lam_max_sq, eps_sq, dq)
        for i in range(n):
            qd[i] = z[i] + dq[i]
        if not in_zone:
            break
        outward = 0
        for i in range(n):
            up = q[i] >= zone_hi[i] and qd[i] > 0.0
            lo = q[i] <= zone_lo[i] and qd[i] < 0.0
            if up or lo:
                outward |= 1 << i
        if outward == 0:
            break
        removed |= outward
        for i in range(n):
            if outward & (1 << i):
                z[i] = 0.0
                for k in range(6):
                    Jm[k, i] = 0.0
    sq = 0.0
    for i in range(n):
        sq += qd[i] * qd[i]
    if not math.isfinite(sq):
        qd[:] = 0.0
        info[0] = STATUS_BAD_SOLUTION
        return
    # Steps 4-5: uniform scaling into the velocity and position limits.
    ratio = 0.0
    for i in range(n):
        ratio = max(ratio, abs(qd[i] * inv_qd_max[i]))
    scale = 1.0
    flags = 0
    if ratio > 1.0:
        scale = 1.0 / ratio
        info[3] = scale
        for i in range(n):
            qd[i] = qd[i] * scale
        flags |= FLAG_VELOCITY
    step_scale = 1.0
    if not dt * qd_peak < margin:
        frac = math.inf
        hit = False
        for i in range(n):
            step = qd[i] * dt
            q_next = q[i] + step
            if step > 0.0 and q_next > q_max[i]:
                frac = min(frac, (q_max[i] - q[i]) / step)
                hit = True
            elif step < 0.0 and q_next < q_min[i]:
                frac = min(frac, (q_min[i] - q[i]) / step)
                hit = True
        if hit:
            step_scale = min(max(frac, 0.0), 1.0) * STEP_SAFETY
    if step_scale < 1.0:
        for i in range(n):
            qd[i] = qd[i] * step_scale
        scale *= step_scale
        flags |= FLAG_POSITION
    info[0] = STATUS_OK
    info[1] = sigma_min
    info[2] = scale
    info[4] = flags
    info[5] = removed


# ---------------------------------------------------------------------- passivity

PC_E_PORT = 0
"""passivity_step state (PC_STATE,): the port energy [J], ..."""
PC_POWER = 1
"""... the port power of the last update [W], ..."""
PC_E_MODEL0 = 2
"""... the model's energy when observing started [J], ..."""
PC_HEAD = 3
PC_COUNT = 4
"""... the twist ring's next slot and its count, ..."""
PC_BETA = 5
PC_DISSIPATED = 6
"""... and the damper's rate [1/s] and the energy it removed [J]."""
PC_STATE = 7


@njit(cache=True, error_model="numpy")
def passivity_step(
    wrench_W: np.ndarray,
    twist_W: np.ndarray,
    ring: np.ndarray,
    state: np.ndarray,
    m: np.ndarray,
    dt: float,
    threshold_J: float,
    max_beta_dt: float,
    model_energy_J: float,
    out: np.ndarray,
) -> bool:  # pragma: no cover - compiled
    """PassivityController.step: the observer's update with the twist of ring.shape[0] - 1
    cycles ago (ring (d + 1, 6), state (PC_STATE,)), then the damper; True when it acts
    (out (6,) is then the damped wrench), False when the wrench passes unchanged."""
    n = ring.shape[0]
    head, count = int(state[PC_HEAD]), int(state[PC_COUNT])
    for i in range(6):
        ring[head, i] = twist_W[i]
    head = (head + 1) % n
    count = min(count + 1, n)
    state[PC_HEAD], state[PC_COUNT] = head, count
    old = (head - count) % n  # the oldest twist kept
    p = wrench_W[0] * ring[old, 0]
    for i in range(1, 6):
        p += wrench_W[i] * ring[old, i]
    state[PC_E_PORT] += 0.5 * (p + state[PC_POWER]) * dt
    state[PC_POWER] = p
    state[PC_BETA] = 0.0
    surplus = ((model_energy_J - state[PC_E_MODEL0]) - state[PC_E_PORT]) - threshold_J
    if surplus <= 0.0:
        return False
    two_ke = 0.0
    for i in range(6):
        two_ke += m[i] * twist_W[i] * twist_W[i]
    if two_ke <= 0.0 or not math.isfinite(two_ke):
        return False
    beta = min(surplus / (two_ke * dt), max_beta_dt / dt)
    state[PC_BETA] = beta
    state[PC_DISSIPATED] += beta * two_ke * dt
    for i in range(6):
        out[i] = wrench_W[i] - beta * m[i] * twist_W[i]
    return True


FP_STEPS = 0
"""force_predictor_step state: samples since the reset (the history ring's count), ..."""
FP_PAIRED = 1
"""... paired samples since the reset (the window's and the noise window's count), ..."""
FP_HAS_V = 2
FP_V_PREV = 3
"""... whether a previous tip velocity is held, and it (3) [m/s], ..."""
FP_K = 6
"""... the contact stiffness estimate of the last full window (3) [N/m], ..."""
FP_NOISE_SUM = 9
"""... and the sum of the measured forces in the noise window (3) [N]."""
FP_STATE = 12

FP_MASS = 0
FP_THRESHOLD = 1
FP_FLOOR = 2
FP_GAIN = 3
FP_EPS = 4
FP_INV_DT = 5
FP_DELAY = 6
FP_AGE = 7
FP_NO_PULL = 8
"""force_predictor_step parameters: payload mass [kg], contact threshold [N], noise floor
[N], force gain (0: the contact-force estimate is regressed), eps [m^2], 1/dt [1/s],
sensor delay and acceleration age [cycles] (the pairing age is the history's length - 1),
no pull (1: a prediction of the opposite sign to the contact force is 0)."""
FP_PARAMS = 9


@njit(cache=True, error_model="numpy")
def force_predictor_step(
    wrench_W: np.ndarray,
    v_tip_W: np.ndarray,
    p_tip_W: np.ndarray,
    p_target_W: np.ndarray,
    a_tip_W: np.ndarray,
    has_a: bool,
    hist: np.ndarray,
    win: np.ndarray,
    noise: np.ndarray,
    state: np.ndarray,
    par: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """ForcePredictor.step into out (6,): hist (pairing + 1, 9) rings B's force, acceleration
    and position per sample, win (window, 9) the window's F_c, F_m and x, noise (n, 3) the
    noise window's forces, state (FP_STATE,), par (FP_PARAMS,). has_a False: a_tip_W is
    ignored and the difference of v_tip_W over the cycle is used."""
    mp, th, floor = par[FP_MASS], par[FP_THRESHOLD], par[FP_FLOOR]
    n_hist = hist.shape[0]
    pairing = n_hist - 1
    s = int(state[FP_STEPS])
    row = s % n_hist
    if has_a:
        for i in range(3):
            hist[row, 3 + i] = a_tip_W[i]
    else:
        inv = par[FP_INV_DT]
        fresh = state[FP_HAS_V] == 0.0
        for i in range(3):
            pv = v_tip_W[i] if fresh else state[FP_V_PREV + i]
            state[FP_V_PREV + i] = v_tip_W[i]
            hist[row, 3 + i] = (v_tip_W[i] - pv) * inv
        state[FP_HAS_V] = 1.0
    for i in range(3):
        hist[row, i] = wrench_W[i]
        hist[row, 6 + i] = p_tip_W[i]
    s += 1
    state[FP_STEPS] = s
    for i in range(3, 6):
        out[i] = wrench_W[i]
    if s <= pairing:  # not yet a paired instant: the gate of the sample alone
        for i in range(3):
            f = wrench_W[i]
            out[i] = f + mp * hist[row, 3 + i] if abs(f) > floor else f
        return
    newest = s - 1
    r_f = (newest - (pairing - int(par[FP_DELAY]))) % n_hist
    r_a = (newest - (pairing - int(par[FP_AGE]))) % n_hist
    r_x = (newest - pairing) % n_hist
    n_noise = noise.shape[0]
    c = int(state[FP_PAIRED])
    slot = c % n_noise
    if c >= n_noise:
        for i in range(3):
            state[FP_NOISE_SUM + i] -= noise[slot, i]
    for i in range(3):
        noise[slot, i] = hist[r_f, i]
        state[FP_NOISE_SUM + i] += hist[r_f, i]
    floor_sum = floor * math.sqrt(min(c + 1, n_noise))
    window = win.shape[0]
    w_row = c % window
    for i in range(3):
        fo = hist[r_f, i]
        sensed = abs(fo) > floor or abs(state[FP_NOISE_SUM + i]) > floor_sum
        fc = fo + mp * hist[r_a, 3 + i] if sensed else fo
        win[w_row, i] = fc
        win[w_row, 3 + i] = fo
        win[w_row, 6 + i] = hist[r_x, 6 + i]
        out[i] = fc
    c += 1
    state[FP_PAIRED] = c
    if c < window:
        return
    gain = par[FP_GAIN]
    col = 0 if gain == 0.0 else 3  # F_c or F_m regressed
    for i in range(3):
        fc, fo, xo = win[w_row, i], win[w_row, 3 + i], win[w_row, 6 + i]
        k = 0.0
        if abs(fc) > th and abs(fo) > th:  # in contact: the measured force too
            fm = 0.0
            xm = 0.0
            for j in range(window):
                fm += win[(c + j) % window, col + i]
            for j in range(window):
                xm += win[(c + j) % window, 6 + i]
            fm /= window
            xm /= window
            sxx = 0.0
            sxf = 0.0
            for j in range(window):
                r = (c + j) % window
                d = win[r, 6 + i] - xm
                sxx += d * d
                sxf += d * (win[r, col + i] - fm)
            k = -sxf / (sxx + par[FP_EPS])
            if 0.0 > k:  # as max(k, 0.0): a contact never pulls (NaN kept)
                k = 0.0
            k *= 1.0 if gain == 0.0 else gain
        state[FP_K + i] = k
        out[i] = fc - k * (p_target_W[i] - xo)
        if par[FP_NO_PULL] != 0.0 and out[i] * fc < 0.0:  # a contact never pulls
            out[i] = 0.0


# ---------------------------------------------------------------------- safety

SAFETY_WRENCH = 0
SAFETY_JOINTS = 6
SAFETY_WS_MIN = 13
SAFETY_WS_MAX = 16
SAFETY_TIP_SPEED = 19
SAFETY_QD = 20
"""limits_hold parameters: |wrench_S| limits (6), joint stops (7), workspace box min (3)
and max (3), tip speed, joint velocity limits with their tolerance (7)."""
SAFETY_SIZE = 27


@njit(cache=True, error_model="numpy")
def limits_hold(
    wrench_S: np.ndarray,
    q: np.ndarray,
    p_flange_W: np.ndarray,
    tip_speed_m_s: float,
    qd_cmd: np.ndarray,
    lim: np.ndarray,
) -> bool:  # pragma: no cover - compiled
    """True when the array checks of app.control.safety.violation all hold (the wrench,
    joint, workspace, tip speed and joint velocity limits; a NaN or a wrong length
    fails): the reference then has no message of them to give."""
    if wrench_S.shape[0] != 6 or q.shape[0] != N_JOINTS:
        return False
    if p_flange_W.shape[0] != 3 or qd_cmd.shape[0] != N_JOINTS:
        return False
    for i in range(6):
        m = lim[SAFETY_WRENCH + i]
        if not -m <= wrench_S[i] <= m:
            return False
    for i in range(N_JOINTS):
        m = lim[SAFETY_JOINTS + i]
        if not -m <= q[i] <= m:
            return False
    for i in range(3):
        if not lim[SAFETY_WS_MIN + i] <= p_flange_W[i] <= lim[SAFETY_WS_MAX + i]:
            return False
    if not tip_speed_m_s <= lim[SAFETY_TIP_SPEED]:
        return False
    for i in range(N_JOINTS):
        m = lim[SAFETY_QD + i]
        if not -m <= qd_cmd[i] <= m:
            return False
    return True


_loaded = False


def load() -> None:
    """Load (or at the first start, compile) every kernel now, once per process, so that
    no control cycle pays for it (a real-time loop would miss its deadlines)."""
    global _loaded
    if _loaded:
        return
    q, raw = np.zeros(N_JOINTS), np.zeros(6)
    smoother_update(np.zeros((3, N_JOINTS)), np.zeros(3), np.zeros(SMOOTH_STATE), q, 0.0, 1.0,
                    0.1, np.zeros(N_JOINTS))  # fmt: skip
    geom, payload = np.zeros(GEOM_SIZE), np.zeros(PAYLOAD_SIZE)
    front = np.zeros(FRONT_SIZE)
    front_end(q, raw, geom, payload, front)
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    admittance_step(np.zeros((12, 18)), np.zeros(18), quat, quat.copy(), True, np.zeros(12),
                    np.zeros(3), 1e-3, 0.0, np.zeros(ADM_SIZE))  # fmt: skip
    params = np.zeros(IK_SIZE)
    params[IK_VEC * N_JOINTS + 6] = 1e-3  # dt
    track_ik(q, front, np.zeros(3), quat.copy(), raw, raw, params, np.zeros(TRACK_SIZE))
    passivity_step(raw, raw, np.zeros((2, 6)), np.zeros(PC_STATE), raw, 1e-3, 0.0, 0.5, 0.0,
                   np.zeros(6))  # fmt: skip
    v3 = np.zeros(3)
    ring = np.zeros((2, 9))
    force_predictor_step(raw, v3, v3, v3, v3, False, ring, ring.copy(), np.zeros((1, 3)),
                         np.zeros(FP_STATE), np.zeros(FP_PARAMS), raw.copy())  # fmt: skip
    lim = np.zeros(SAFETY_SIZE)
    for p_F in (np.zeros(3), front[FRONT_F:FRONT_S].reshape(3, 4)[:, 3]):  # both layouts
        limits_hold(raw, q, p_F, 0.0, q, lim)
    _loaded = True

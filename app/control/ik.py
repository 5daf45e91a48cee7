r"""Differential inverse kinematics of the PA10-7C with joint and velocity limits.

One call per control cycle maps the commanded end-tip twist to joint velocities:

1. Null-space pull: :math:`z = k_{ns} (q_{rest} - q)` [rad/s] (``nullspace_gain`` k_ns
   [1/s]; ``q_rest`` defaults to the joint-range centre). The arm is redundant (7 joints,
   6-D task), so z is projected into the Jacobian's null space:
   :math:`\dot q = z + J^{\#} (\nu - J z)`, which leaves the tip twist nu untouched.
2. Damped least squares :math:`J^{\#} = J^T (J J^T + \Lambda)^{-1}`, done with one
   eigendecomposition :math:`J J^T = U\,\mathrm{diag}(\sigma_i^2)\,U^T`. The damping grows
   per singular direction (Nakamura 1986 / Chiaverini 1997 adaptive damping, applied to each
   direction rather than only the smallest):
   :math:`\lambda_i^2 = \lambda_0^2 + \lambda_{max}^2 (1 - \sigma_i^2/\epsilon^2)` for
   :math:`\sigma_i < \epsilon`, else :math:`\lambda_0^2`. Far from singularities only the
   small base damping lambda_0 acts.
3. Joint-position limits: a joint inside ``limit_margin_rad`` of a limit whose solution
   moves it further toward that limit is *removed* (its Jacobian column and null-space entry
   zeroed, qd_i = 0 exactly) and the rest is re-solved; the other joints take over its share
   of the twist where they can. Removal repeats until no joint in a margin zone moves outward.
4. Joint-velocity limits: the whole qd is scaled uniformly so that |qd_i| <= qd_max_i
   (direction preserved; the factor is reported in ``scale``).
5. Position step: if q + qd dt would still cross a limit (only for dt large against the
   margin), qd is scaled uniformly again so it stops just short of the limit.

Non-finite inputs or a non-finite solution give qd = 0 with a reason; NaN never comes out.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from app.control import kernels as k
from app.errors import ControllerError
from app.maths.rotations import matrix_to_rotvec
from app.maths.se3 import SE3
from app.model.pa10 import N_JOINTS, ArmFrames, PA10Kinematics

if TYPE_CHECKING:
    from app.config import ArmConfig

_STEP_SAFETY = 1.0 - 1e-9  # stop this fraction of the way to a limit (rounding margin)


class IKResult(NamedTuple):
    """Outcome of one differential-IK solve (immutable; ``qd`` is read-only)."""

    qd: np.ndarray
    """(7,) joint velocity command [rad/s]."""
    scale: float
    """Uniform factor applied for velocity / position-step limits, in [0, 1] [-]."""
    limited: bool
    """True if anything made qd differ from the plain damped solution of the twist."""
    reason: str
    """'' or what limited / zeroed the command."""
    sigma_min: float
    """Smallest singular value of the (active) Jacobian [-] (0 for invalid input)."""
    in_workspace: bool
    """Flange origin inside the workspace box."""


def _vec(name: str, values: ArrayLike, n: int) -> np.ndarray:
    arr = np.array(values, dtype=float).reshape(-1)
    if arr.shape != (n,) or np.any(np.isnan(arr)):
        raise ControllerError(f"{name}: must be {n} numbers (no NaN), got {values!r}")
    arr.flags.writeable = False
    return arr


class DifferentialIK:
    """Damped-least-squares differential IK with limits (see the module docstring).

    Args:
        kin: Arm kinematics.
        q_min, q_max: (7,) joint position limits [rad].
        qd_max: (7,) joint velocity limits [rad/s].
        damping: Base DLS damping lambda_0 [-] (m-scale of the Jacobian).
        limit_margin_rad: Zone before each limit where outward motion is removed [rad].
        workspace_min_W, workspace_max_W: (3,) flange box in W [m]; None: unbounded.
        singular_threshold: epsilon, singular value below which damping grows [-].
        damping_max: lambda_max, extra damping reached at sigma = 0 [-].
        nullspace_gain: k_ns of the posture pull [1/s]; 0 disables it.
        q_rest: (7,) posture the null-space term pulls toward [rad]; None: range centre.
    """

    def __init__(
        self,
        kin: PA10Kinematics,
        q_min: ArrayLike,
        q_max: ArrayLike,
        qd_max: ArrayLike,
        damping: float = 0.02,
        limit_margin_rad: float = 0.087,
        *,
        workspace_min_W: ArrayLike | None = None,
        workspace_max_W: ArrayLike | None = None,
        singular_threshold: float = 0.05,
        damping_max: float = 0.05,
        nullspace_gain: float = 0.5,
        q_rest: ArrayLike | None = None,
    ) -> None:
        self.kin = kin
        self.q_min, self.q_max = _vec("q_min", q_min, N_JOINTS), _vec("q_max", q_max, N_JOINTS)
        self.qd_max = _vec("qd_max", qd_max, N_JOINTS)
        if np.any(self.q_min >= self.q_max):
            raise ControllerError(f"q_min must be < q_max, got {self.q_min}, {self.q_max}")
        if np.any(self.qd_max <= 0.0):
            raise ControllerError(f"qd_max must be > 0, got {self.qd_max.tolist()}")
        for name, v in (
            ("damping", damping),
            ("limit_margin_rad", limit_margin_rad),
            ("singular_threshold", singular_threshold),
            ("nullspace_gain", nullspace_gain),
        ):
            if not (math.isfinite(v) and v >= 0.0):
                raise ControllerError(f"{name}: must be finite and >= 0, got {v}")
        if not (math.isfinite(damping_max) and damping_max > 0.0):
            raise ControllerError(f"damping_max: must be finite and > 0, got {damping_max}")
        self.lam0_sq = float(damping) ** 2
        self.lam_max_sq = float(damping_max) ** 2
        self.eps_sq = float(singular_threshold) ** 2
        self.margin = float(limit_margin_rad)
        self._zone_hi = self.q_max - self.margin
        self._zone_lo = self.q_min + self.margin
        if np.any(self.q_max - self.q_min <= 2.0 * self.margin):
            raise ControllerError(
                f"limit_margin_rad={self.margin} leaves no free range between the limits"
            )
        self._centre = 0.5 * (self.q_max + self.q_min)
        self._half_free = 0.5 * (self.q_max - self.q_min) - self.margin
        self._qd_peak = float(np.max(self.qd_max))
        self._inv_qd_max = 1.0 / self.qd_max
        self.nullspace_gain = float(nullspace_gain)
        rest = 0.5 * (self.q_min + self.q_max) if q_rest is None else q_rest
        self.q_rest = _vec("q_rest", rest, N_JOINTS)
        lo = [-math.inf] * 3 if workspace_min_W is None else workspace_min_W
        hi = [math.inf] * 3 if workspace_max_W is None else workspace_max_W
        self._ws_lo = _vec("workspace_min_W", lo, 3).tolist()
        self._ws_hi = _vec("workspace_max_W", hi, 3).tolist()

    @classmethod
    def from_config(cls, arm_cfg: ArmConfig) -> DifferentialIK:
        """Build from the ``arm`` config section; the posture pull goes toward ``home_deg``."""
        kin = PA10Kinematics.from_config(arm_cfg)
        return cls(
            kin,
            kin.q_min,
            kin.q_max,
            kin.qd_max,
            damping=arm_cfg.ik.damping,
            limit_margin_rad=math.radians(arm_cfg.ik.limit_margin_deg),
            workspace_min_W=arm_cfg.workspace.min_m,
            workspace_max_W=arm_cfg.workspace.max_m,
            q_rest=np.deg2rad(arm_cfg.home_deg),
        )

    # ------------------------------------------------------------------ helpers

    def workspace_ok(self, p_W: ArrayLike) -> bool:
        """True if the flange position p_W (3,) [m] is finite and inside the workspace box."""
        x, y, z = np.asarray(p_W, dtype=float).reshape(3).tolist()
        return self._box_ok(x, y, z)

    def _box_ok(self, x: float, y: float, z: float) -> bool:
        lo, hi = self._ws_lo, self._ws_hi
        return lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1] and lo[2] <= z <= hi[2]

    def _dls(self, J: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, float]:
        """(J^# e (7,), sigma_min) with per-direction adaptive damping (module docstring)."""
        s, U = np.linalg.eigh(J @ J.T)  # ascending eigenvalues sigma_i^2
        s_min = float(s[0])
        if s_min >= self.eps_sq and s_min > 0.0:
            w = 1.0 / (s + self.lam0_sq)
        else:
            s = np.maximum(s, 0.0)  # rounding can give -1e-17 at a singularity
            s_min = max(s_min, 0.0)
            grow = np.maximum(1.0 - s / self.eps_sq, 0.0) if self.eps_sq > 0.0 else 0.0
            w = 1.0 / (s + self.lam0_sq + self.lam_max_sq * grow)
        return J.T @ (U @ (w * (U.T @ e))), math.sqrt(s_min)

    def _invalid(self, q: np.ndarray, twist: np.ndarray, p_tip: np.ndarray, dt: float) -> str:
        """Reason why the inputs gave no finite solution (slow path, only after a failure)."""
        bad = [
            name
            for name, v in (("q", q), ("twist_tip_W", twist), ("p_tip_F", p_tip))
            if not np.all(np.isfinite(v))
        ]
        if not (math.isfinite(dt) and dt > 0.0):
            bad.append(f"dt={dt}")
        return "non-finite input: " + ", ".join(bad) if bad else ""

    @staticmethod
    def _zero(reason: str) -> IKResult:
        qd = np.zeros(N_JOINTS)
        qd.flags.writeable = False
        return IKResult(qd, 0.0, True, reason, 0.0, False)

    # ------------------------------------------------------------------ per-cycle solve

    def _solve_active(
        self, q: np.ndarray, J: np.ndarray, twist: np.ndarray
    ) -> tuple[np.ndarray, float, list[int]]:
        """Steps 1-3: null-space pull, DLS, removal of joints moving out of a margin zone."""
        z = self.nullspace_gain * (self.q_rest - q)
        in_zone = float((np.abs(q - self._centre) - self._half_free).max()) >= 0.0
        upper, lower = q >= self._zone_hi, q <= self._zone_lo
        removed: list[int] = []
        Jm = J
        for _ in range(N_JOINTS + 1):  # each pass removes >= 1 joint or returns
            dq, sigma_min = self._dls(Jm, twist - Jm @ z)
            qd = z + dq
            if not in_zone:
                return qd, sigma_min, removed
            outward = (upper & (qd > 0.0)) | (lower & (qd < 0.0))
            if not outward.any():
                return qd, sigma_min, removed
            idx = np.flatnonzero(outward)
            removed.extend(idx.tolist())
            z = z.copy()
            z[idx] = 0.0
            Jm = Jm.copy()
            Jm[:, idx] = 0.0
        return np.zeros(N_JOINTS), 0.0, removed  # not reached: with all 7 removed qd = 0

    def _step_scale(self, q: np.ndarray, qd: np.ndarray, dt: float) -> float:
        """Step 5: largest factor <= 1 keeping q + factor * qd * dt within the limits."""
        if dt * self._qd_peak < self.margin:
            return 1.0  # |qd_i| dt < margin: joints outside a zone cannot reach a limit
        step = qd * dt
        q_next = q + step
        over = (step > 0.0) & (q_next > self.q_max)
        under = (step < 0.0) & (q_next < self.q_min)
        if not (over.any() or under.any()):
            return 1.0
        room = np.where(over, self.q_max - q, self.q_min - q)
        hit = over | under
        frac = float(np.min(room[hit] / step[hit]))
        return min(max(frac, 0.0), 1.0) * _STEP_SAFETY

    def solve(
        self,
        q: ArrayLike,
        twist_tip_W: ArrayLike,
        p_tip_F: ArrayLike,
        dt: float,
        chain: ArmFrames | None = None,
    ) -> IKResult:
        """Joint velocities realising a tip twist, within the limits (module docstring).

        Args:
            q: (7,) measured joint angles [rad].
            twist_tip_W: (6,) commanded twist of the tip point, in W [m/s, rad/s].
            p_tip_F: (3,) tip point rigidly attached to the flange, in F [m].
            dt: Control period [s] (for the position-limit step check).
            chain: ``kin.chain(q)`` if the caller already has it (saves one FK pass).
        """
        q = np.asarray(q, dtype=float)
        twist = np.asarray(twist_tip_W, dtype=float)
        p_tip = np.asarray(p_tip_F, dtype=float)
        if q.shape != (N_JOINTS,) or twist.shape != (6,) or p_tip.shape != (3,):
            raise ValueError(
                f"shapes: q (7,), twist (6,), p_tip_F (3,); got "
                f"{q.shape}, {twist.shape}, {p_tip.shape}"
            )
        dt = float(dt)
        tx, ty, tz = p_tip.tolist()
        total = sum(q.tolist()) + sum(twist.tolist()) + tx + ty + tz + dt
        if not (math.isfinite(total) and dt > 0.0):
            return self._zero(self._invalid(q, twist, p_tip, dt) or "input magnitude overflows")
        ch = chain if chain is not None else self.kin.chain(q)
        T_W_F = ch.T_W_F
        J = self.kin.jacobian_from_chain(ch, T_W_F.apply(p_tip))
        try:
            qd, sigma_min, removed = self._solve_active(q, J, twist)
        except np.linalg.LinAlgError as exc:
            return self._zero(self._invalid(q, twist, p_tip, dt) or f"singular solve: {exc}")
        if not math.isfinite(float(qd @ qd)):
            reason = self._invalid(q, twist, p_tip, dt)
            return self._zero(reason or "singular solve: non-finite joint velocities")
        in_ws = self._box_ok(*T_W_F.p.tolist())
        reasons: list[str] = []
        if removed:
            reasons.append(
                "joints " + ",".join(str(i + 1) for i in sorted(removed)) + " held at limit margin"
            )
        if sigma_min * sigma_min < self.eps_sq:
            reasons.append(f"near singularity (sigma_min={sigma_min:.3g})")
        qd, scale = self._scale_to_limits(q, qd, dt, reasons)
        qd.flags.writeable = False
        return IKResult(qd, scale, bool(reasons), "; ".join(reasons), sigma_min, in_ws)

    def kernel_params(self, dt: float, k_track_1_s: float, lead_s: float) -> np.ndarray:
        """This solver's constants in :func:`app.control.kernels.track_ik`'s layout, with the
        tracking gain [1/s] and lead [s] and the control period dt [s]."""
        vecs = (
            self.q_rest,
            self._centre,
            self._half_free,
            self._zone_hi,
            self._zone_lo,
            self.q_min,
            self.q_max,
            self._inv_qd_max,
            np.array([*self._ws_lo, *self._ws_hi, 0.0]),
        )
        scalars = (
            0.0,
            self.lam0_sq,
            self.lam_max_sq,
            self.eps_sq,
            self.margin,
            self._qd_peak,
            float(dt),
            float(k_track_1_s),
            float(lead_s),
            self.nullspace_gain,
        )
        return np.concatenate([*vecs, np.array(scalars)])

    def result_of_kernel(
        self, q: np.ndarray, twist: np.ndarray, p_tip_F: np.ndarray, dt: float, out: np.ndarray
    ) -> IKResult:
        """The IKResult of a :func:`app.control.kernels.track_ik` output block, with the
        same reasons as :meth:`solve` (their text is built here, only when limited)."""
        info = out[k.TRACK_INFO : k.TRACK_SIZE].tolist()
        status = info[0]
        if status == k.STATUS_BAD_INPUT:
            return self._zero(self._invalid(q, twist, p_tip_F, dt) or "input magnitude overflows")
        if status == k.STATUS_BAD_SOLUTION:
            reason = self._invalid(q, twist, p_tip_F, dt)
            return self._zero(reason or "singular solve: non-finite joint velocities")
        sigma_min, scale, vel_scale, flags, removed, in_ws = info[1:7]
        qd = out[k.TRACK_QD : k.TRACK_INFO]
        qd.flags.writeable = False
        if not removed and not flags and sigma_min * sigma_min >= self.eps_sq:
            return IKResult(qd, scale, False, "", sigma_min, in_ws == 1.0)
        bits = int(removed)
        reasons: list[str] = []
        if bits:
            joints = ",".join(str(i + 1) for i in range(N_JOINTS) if bits >> i & 1)
            reasons.append("joints " + joints + " held at limit margin")
        if sigma_min * sigma_min < self.eps_sq:
            reasons.append(f"near singularity (sigma_min={sigma_min:.3g})")
        if int(flags) & k.FLAG_VELOCITY:
            reasons.append(f"velocity limit (scale {vel_scale:.3g})")
        if int(flags) & k.FLAG_POSITION:
            reasons.append("position limit within one step")
        return IKResult(qd, scale, bool(reasons), "; ".join(reasons), sigma_min, in_ws == 1.0)

    def _scale_to_limits(
        self, q: np.ndarray, qd: np.ndarray, dt: float, reasons: list[str]
    ) -> tuple[np.ndarray, float]:
        """Steps 4-5: (qd scaled uniformly into the velocity and position limits, factor);
        appends why to reasons."""
        ratio = float(abs(qd * self._inv_qd_max).max())
        scale = 1.0
        if ratio > 1.0:
            scale = 1.0 / ratio
            qd = qd * scale
            reasons.append(f"velocity limit (scale {scale:.3g})")
        step_scale = self._step_scale(q, qd, dt)
        if step_scale < 1.0:
            qd = qd * step_scale
            scale *= step_scale
            reasons.append("position limit within one step")
        return qd, scale

    # ------------------------------------------------------------------ start poses

    def position_ik(
        self,
        q0: ArrayLike,
        T_W_tip: SE3,
        T_F_tip: SE3,
        iters: int = 200,
        tol: float = 1e-10,
        max_step_rad: float = 0.2,
    ) -> np.ndarray:
        """Joint angles [rad] placing the tip frame (T_F_tip, fixed on the flange) at T_W_tip.

        Iterative DLS (Gauss-Newton steps J^# e, step norm capped at ``max_step_rad``,
        clipped to the joint limits) from q0. The error e stacks the tip position error [m]
        and the rotation vector of R_W_tip_target R_W_tip^T [rad], both in W.

        Raises:
            ControllerError: not converged to |e| < tol within ``iters``; gives the residual.
        """
        q = np.clip(np.asarray(q0, dtype=float), self.q_min, self.q_max)
        e = np.full(6, np.nan)
        for _ in range(iters):
            ch = self.kin.chain(q)
            T_W_t = ch.T_W_F @ T_F_tip
            e = np.concatenate((T_W_tip.p - T_W_t.p, matrix_to_rotvec(T_W_tip.R @ T_W_t.R.T)))
            if float(np.linalg.norm(e)) < tol:
                return q
            dq, _ = self._dls(self.kin.jacobian_from_chain(ch, T_W_t.p), e)
            n = float(np.linalg.norm(dq))
            if not math.isfinite(n):
                break
            if n > max_step_rad:
                dq *= max_step_rad / n
            q = np.clip(q + dq, self.q_min, self.q_max)
        raise ControllerError(
            f"position_ik did not converge in {iters} iterations: residual "
            f"|dp|={np.linalg.norm(e[:3]):.3g} m, |dR|={np.linalg.norm(e[3:]):.3g} rad "
            f"(target p_W={T_W_tip.p.tolist()}); the target may be out of reach or beyond the "
            "joint limits: move it or start from another q0"
        )

r"""Virtual dynamics of the admittance controller, eq. (1)-(3) of the paper.

Per axis i of (x, y, z, rx, ry, rz), decoupled:

    m_i dv_i/dt = q_i - K_i dx_i - C_i v_i                                     (1)

with q the total input wrench at the virtual body's origin in W (contact wrench plus the
emulated gravity, added by the caller), dx the displacement from the reference pose
[m, rad rotation vector] and v the twist in W [m/s, rad/s].

Two discretizations with step dt [s], both written as the per-axis linear map
(dx_n, v_n) = Phi (dx_{n-1}, v_{n-1}) + Gamma q_{n-1}:

* ``exact``: zero-order hold of the continuous system, Phi = e^{A dt},
  Gamma = int_0^dt e^{A s} ds B with A = [[0, 1], [-K/m, -C/m]], B = [0, 1/m]. Its
  eigenvalues are e^{lambda dt} with Re(lambda) <= 0: stable for any m > 0, K, C >= 0.
* ``explicit``: the paper's eq. (3),

      v_n = dt/m (q_{n-1} - K dx_{n-1}) + (1 - dt C/m) v_{n-1}                 (3)

  completed by the semi-implicit position update dx_n = dx_{n-1} + dt v_n (the paper
  does not print its position update; using the new velocity makes the undamped
  oscillator marginally stable instead of unstable). Parameters whose update matrix has
  spectral radius >= 1 are refused (for K = 0 only the velocity mode counts: the
  position integrator's eigenvalue 1 is the free-float mode). C = 0 is such a case,
  which is why the paper's footnote 4 used C = 0.1.

Rotation: the linear rotational state gives the rotation-vector increment of a step; it
is applied to the orientation quaternion as a world-frame (left) exponential, then the
rotational dx is reset to log(quat * quat0^-1), so large rotations stay exact (no Euler
angle addition). Energy monotonicity is exact for the linear axes; for the rotations it
is exact when the rotational K is 0 or the rotation stays about one axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from scipy.linalg import expm

from app.control import kernels
from app.errors import ControllerError
from app.maths.rotations import quat_conj, quat_exp, quat_log, quat_mul, quat_normalize

Discretization = Literal["exact", "explicit"]
AXES = ("x", "y", "z", "rx", "ry", "rz")
_N_LIN = 3  # translational axes come first


def _as_axis_array(name: str, values: object, strict: bool) -> np.ndarray:
    try:
        arr = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ControllerError(f"{name} must be 6 numbers (x y z rx ry rz): {exc}") from exc
    if arr.shape != (6,):
        raise ControllerError(f"{name} must have 6 entries (x y z rx ry rz), got {arr.shape}")
    for i, val in enumerate(arr.tolist()):
        if not math.isfinite(val):
            raise ControllerError(f"{name}[{i}] must be finite, got {val}")
        if strict and val <= 0.0:
            raise ControllerError(f"{name}[{i}] must be > 0, got {val:g}")
        if not strict and val < 0.0:
            raise ControllerError(f"{name}[{i}] must be >= 0, got {val:g}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class AdmittanceParams:
    """Per-axis virtual parameters of eq. (1), axes (x, y, z, rx, ry, rz)."""

    m: np.ndarray
    """(6,) virtual mass / inertia > 0 [kg, kg m^2]."""
    K: np.ndarray
    """(6,) virtual stiffness >= 0 [N/m, N m/rad]."""
    C: np.ndarray
    """(6,) virtual damping >= 0 [N s/m, N m s/rad]."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "m", _as_axis_array("m", self.m, strict=True))
        object.__setattr__(self, "K", _as_axis_array("K", self.K, strict=False))
        object.__setattr__(self, "C", _as_axis_array("C", self.C, strict=False))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, AdmittanceParams):
            return NotImplemented
        return all(np.array_equal(getattr(self, n), getattr(other, n)) for n in ("m", "K", "C"))

    __hash__ = None  # type: ignore[assignment]


def ramp_params(a: AdmittanceParams, b: AdmittanceParams, s: float) -> AdmittanceParams:
    """Linear blend (1 - s) a + s b of every parameter, s in [0, 1]."""
    if not 0.0 <= s <= 1.0:
        raise ControllerError(f"ramp fraction s must be in [0, 1], got {s}")
    return AdmittanceParams(
        m=(1.0 - s) * a.m + s * b.m, K=(1.0 - s) * a.K + s * b.K, C=(1.0 - s) * a.C + s * b.C
    )


def _check_dt(dt: float) -> float:
    if not (math.isfinite(dt) and dt > 0.0):
        raise ControllerError(f"dt must be a finite time step > 0 [s], got {dt}")
    return float(dt)


def _check_discretization(discretization: str) -> None:
    if discretization not in ("exact", "explicit"):
        raise ControllerError(
            f"discretization must be 'exact' or 'explicit', got {discretization!r}"
        )


_EXPM_KEPT: dict[tuple[bytes, bytes, bytes, float], np.ndarray] = {}
"""exp of each axis' augmented matrix (6, 3, 3), by (m, K, C, dt) (:func:`update_matrices`).
Kept because scipy's expm solves through OpenBLAS's threaded getrs, whatever the size: each
call wakes a BLAS thread that then spins for tens of ms (measured: 45-110 ms of CPU per
session built, a tenth of a 10 s plan's emulation preview on two cores); the sessions,
previews and executions of one configuration share one."""
_EXPM_KEEP = 256
"""How many parameter sets _EXPM_KEPT holds (a live ramp adds one per re-discretization)."""


def update_matrices(
    params: AdmittanceParams, dt: float, discretization: Discretization
) -> tuple[np.ndarray, np.ndarray]:
    r"""Per-axis Phi (6, 2, 2) and Gamma (6, 2): (dx, v)_n = Phi (dx, v)_{n-1} + Gamma q."""
    dt = _check_dt(dt)
    _check_discretization(discretization)
    m, K, C = params.m, params.K, params.C
    if discretization == "explicit":
        phi = np.empty((6, 2, 2))
        phi[:, 1, 0] = -dt * K / m
        phi[:, 1, 1] = 1.0 - dt * C / m
        phi[:, 0, 0] = 1.0 + dt * phi[:, 1, 0]
        phi[:, 0, 1] = dt * phi[:, 1, 1]
        gamma = np.stack([dt * dt / m, dt / m], axis=1)
        return phi, gamma
    key = (np.asarray(m, float).tobytes(), np.asarray(K, float).tobytes(),
           np.asarray(C, float).tobytes(), dt)  # fmt: skip
    e = _EXPM_KEPT.get(key)
    if e is None:
        aug = np.zeros((6, 3, 3))
        aug[:, 0, 1] = dt
        aug[:, 1, 0] = -dt * K / m
        aug[:, 1, 1] = -dt * C / m
        aug[:, 1, 2] = dt / m
        e = expm(aug)
        if len(_EXPM_KEPT) >= _EXPM_KEEP:
            _EXPM_KEPT.clear()
        _EXPM_KEPT[key] = e
    phi, gamma = e[:, :2, :2].copy(), e[:, :2, 2].copy()
    free = K == 0.0  # exact structural values (momentum conservation to the last bit)
    phi[free, 0, 0], phi[free, 1, 0] = 1.0, 0.0
    ballistic = free & (C == 0.0)
    phi[ballistic, 0, 1], phi[ballistic, 1, 1] = dt, 1.0
    gamma[ballistic, 0], gamma[ballistic, 1] = dt * dt / (2.0 * m[ballistic]), dt / m[ballistic]
    return phi, gamma


def spectral_radius(
    params: AdmittanceParams, dt: float, discretization: Discretization
) -> np.ndarray:
    """(6,) spectral radius of each axis' update matrix (velocity mode only where K = 0)."""
    dt = _check_dt(dt)
    _check_discretization(discretization)
    m, K, C = params.m, params.K, params.C
    if discretization == "exact":
        disc = C * C - 4.0 * K * m
        root = np.sqrt(np.maximum(disc, 0.0))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            lam_over = np.where(K > 0.0, -2.0 * K / (C + root), 0.0)  # (-C + root)/(2m)
        lam = np.where(K == 0.0, -C / m, np.where(disc < 0.0, -C / (2.0 * m), lam_over))
        return np.exp(lam * dt)
    a, b = dt * dt * K / m, dt * C / m
    det, tr = 1.0 - b, 2.0 - a - b
    disc = (a + b) ** 2 - 4.0 * a  # = tr^2 - 4 det, without cancelling 4 against 4
    root = np.sqrt(np.maximum(disc, 0.0))
    real = np.maximum(np.abs(tr + root), np.abs(tr - root)) / 2.0
    complex_ = np.sqrt(np.maximum(det, 0.0))
    return np.where(K == 0.0, np.abs(det), np.where(disc < 0.0, complex_, real))


def _why_unstable(i: int, params: AdmittanceParams, dt: float) -> str:
    m, K, C = float(params.m[i]), float(params.K[i]), float(params.C[i])
    if C == 0.0:
        return "C = 0 leaves eq. (3) undamped, so its eigenvalues sit on the unit circle"
    if dt * C / m >= 2.0:
        return f"the damping is too large for the step (dt C/m = {dt * C / m:.3g} >= 2)"
    return f"the stiffness is too large for the step (dt^2 K/m = {dt * dt * K / m:.3g})"


def check_stable(
    params: AdmittanceParams, dt: float, discretization: Discretization, rotation: bool = True
) -> None:
    """Raise ControllerError if an axis in use has spectral radius >= 1 (explicit only)."""
    radius = spectral_radius(params, dt, discretization)
    if discretization == "exact":
        return
    n_axes = 6 if rotation else _N_LIN
    for i in range(n_axes):
        if radius[i] >= 1.0:
            raise ControllerError(
                f"explicit eq. (3) is unstable on axis {i} ({AXES[i]}): spectral radius "
                f"{radius[i]:.9g} >= 1 with m={params.m[i]:g}, K={params.K[i]:g}, "
                f"C={params.C[i]:g}, dt={dt:g} s; {_why_unstable(i, params, dt)}. Use "
                "`controller.discretization: exact` (stable for any m > 0, K, C >= 0)."
            )


class AdmittanceState(NamedTuple):
    """State of the virtual body after a step (a snapshot; later steps never modify it).

    Its arrays are not copied for speed: treat them as read-only.
    """

    p_W: np.ndarray
    """(3,) position of the virtual body's origin in W [m]."""
    quat_W: np.ndarray
    """(4,) orientation in W (w, x, y, z)."""
    v_W: np.ndarray
    """(6,) twist in W [m/s, rad/s]."""
    dx: np.ndarray
    """(6,) displacement from the reference [m] and rotation vector log(q q0^-1) [rad]."""
    t_steps: int
    """Steps taken since reset."""
    accel_W: np.ndarray
    """(6,) acceleration over the step that led here, (v_n - v_{n-1}) / dt [m/s^2,
    rad/s^2] (zero after a reset)."""


class AdmittanceController:
    r"""Integrates eq. (1) one fixed step dt [s] at a time; pure math, no clock.

    ``step(q_W)`` holds q over the step. The per-axis maps are stacked into one matrix
    M (12, 18) at parameter-set time so that a step is one matrix-vector product:
    [dx_n, v_n] = M [dx_{n-1}, v_{n-1}, q_{n-1}].
    """

    def __init__(
        self,
        params: AdmittanceParams,
        dt: float,
        discretization: Discretization = "exact",
        rotation: bool = True,
        compiled: bool = False,
    ) -> None:
        """compiled: step with :func:`app.control.kernels.admittance_step` (the same maths,
        compiled) instead of the numpy reference below."""
        self._compiled = bool(compiled)
        self._dt = _check_dt(dt)
        _check_discretization(discretization)
        self._discretization: Discretization = discretization
        self._rotation = bool(rotation)
        self._M = self._build_matrix(params)
        self._velocity_rows = self._rows_of(self._M)
        self._params = params
        self._mK = np.concatenate([params.m, params.K])
        self._u = np.zeros(18)  # [dx (6), v (6), q (6)]
        self._u_state, self._u_q = self._u[:12], self._u[12:]
        self.reset(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(6))

    def _build_matrix(self, params: AdmittanceParams) -> np.ndarray:
        if not isinstance(params, AdmittanceParams):
            raise ControllerError(f"params must be AdmittanceParams, got {type(params).__name__}")
        check_stable(params, self._dt, self._discretization, self._rotation)
        phi, gamma = update_matrices(params, self._dt, self._discretization)
        M = np.zeros((12, 18))
        idx = np.arange(6)
        M[idx, idx] = phi[:, 0, 0]
        M[idx, 6 + idx] = phi[:, 0, 1]
        M[idx, 12 + idx] = gamma[:, 0]
        M[6 + idx, idx] = phi[:, 1, 0]
        M[6 + idx, 6 + idx] = phi[:, 1, 1]
        M[6 + idx, 12 + idx] = gamma[:, 1]
        if not self._rotation:  # rotational state held at zero, torques ignored
            M[3:6, :] = 0.0
            M[9:12, :] = 0.0
        return M

    def reset(self, p0_W: np.ndarray, quat0_W: np.ndarray, twist0_W: np.ndarray) -> None:
        """Reference pose = (p0_W [m], quat0_W (w x y z)), dx = 0, v = twist0_W [m/s, rad/s].

        The landing velocity enters through twist0_W. With rotation=False its angular part
        is ignored.
        """
        p0 = np.array(p0_W, dtype=float).reshape(3)
        quat0 = np.array(quat0_W, dtype=float).reshape(4)
        twist0 = np.array(twist0_W, dtype=float).reshape(6)
        norm = float(np.linalg.norm(quat0))
        if not (np.all(np.isfinite(p0)) and np.all(np.isfinite(twist0)) and norm > 1e-9):
            raise ControllerError(
                f"reset needs a finite p0_W, twist0_W and a non-zero quat0_W, got "
                f"p0={p0}, quat0={quat0}, twist0={twist0}"
            )
        self._p0 = p0
        self._quat0 = quat_normalize(quat0)
        self._quat0_inv = quat_conj(self._quat0)
        self._quat = self._quat0
        if not self._rotation:
            twist0[3:] = 0.0
        self._u[:] = 0.0
        self._u[6:12] = twist0
        self._t_steps = 0
        self._energy_J: float | None = None
        self._state = AdmittanceState(
            p_W=p0.copy(),
            quat_W=self._quat.copy(),
            v_W=twist0,
            dx=np.zeros(6),
            t_steps=0,
            accel_W=np.zeros(6),
        )

    def step(self, q_W: np.ndarray, own_inertia_kg: float = 0.0) -> AdmittanceState:
        """Advance one dt with the total input wrench q_W (6,) [N, N m] at the origin, in W;
        own_inertia_kg > 0: with :meth:`with_own_inertia`'s input instead (the compiled
        step computes it in its kernel)."""
        if own_inertia_kg > 0.0 and not self._compiled:
            q_W = self.with_own_inertia(q_W, own_inertia_kg)
        q = self._u_q
        q[:] = q_W
        if not math.isfinite(q.dot(q)):
            raise ControllerError(
                f"input wrench q_W is not finite: {q.tolist()}; the step was not taken"
            )
        if self._compiled:
            out = np.empty(kernels.ADM_SIZE)
            self._quat = self._quat.copy()  # earlier states keep theirs
            self._energy_J = kernels.admittance_step(
                self._M, self._u, self._quat, self._quat0_inv, self._rotation, self._mK,
                self._p0, self._dt, own_inertia_kg, out,
            )  # fmt: skip
            self._t_steps += 1
            self._state = AdmittanceState(
                out[kernels.ADM_P :], self._quat, out[kernels.ADM_V : kernels.ADM_ACCEL],
                out[: kernels.ADM_V], self._t_steps, out[kernels.ADM_ACCEL : kernels.ADM_P],
            )  # fmt: skip
            return self._state
        v_before = self._u[6:12].copy()
        out = self._M @ self._u  # [dx_n (6), v_n (6)], a fresh array the state may share
        if self._rotation:  # out[3:6] - dx[3:6]: this step's rotation-vector increment
            delta = quat_exp(out[3:6] - self._u_state[3:6])
            self._quat = quat_normalize(quat_mul(delta, self._quat))
            out[3:6] = quat_log(quat_mul(self._quat, self._quat0_inv))
        self._u_state[:] = out
        self._t_steps += 1
        accel = (out[6:] - v_before) / self._dt
        self._state = AdmittanceState(
            self._p0 + out[:3], self._quat, out[6:], out[:6], self._t_steps, accel
        )
        return self._state

    def with_own_inertia(self, q_W: np.ndarray, m_extra_kg: float) -> np.ndarray:
        r"""(6,) input that, held over the next step, equals ``q_W`` minus ``m_extra_kg``
        times the step's own acceleration on the translational axes [N]: the implicit
        solution of :math:`q = q_W - m_e (v_n - v_{n-1})/\Delta t` with
        :math:`v_n = \Phi_{10} dx + \Phi_{11} v + \Gamma_1 q` (the step's rows),

        .. math:: q = \frac{q_W - m_e (\Phi_{10}\,dx + (\Phi_{11} - 1)\,v)/\Delta t}
                        {1 + m_e \Gamma_1 / \Delta t}

        (with K = C = 0: :math:`q = q_W\, m/(m + m_e)`). The body then moves as one of mass
        :math:`m + m_e` driven by ``q_W``, with no lag on the added inertia."""
        q = np.asarray(q_W, dtype=float).tolist()  # floats: the same IEEE maths, faster
        u, dt = self._u.tolist(), self._dt
        for i, (phi_10, phi_11_1, gamma_1) in enumerate(self._velocity_rows):
            free = phi_10 * u[i] + phi_11_1 * u[6 + i]
            q[i] = (q[i] - m_extra_kg * free / dt) / (1.0 + m_extra_kg * gamma_1 / dt)
        return np.array(q)

    @staticmethod
    def _rows_of(M: np.ndarray) -> tuple[tuple[float, float, float], ...]:
        """(Phi_10, Phi_11 - 1, Gamma_1) of each translational axis' velocity row of M
        (:meth:`with_own_inertia`'s constants, as floats)."""
        return tuple(
            (float(M[6 + i, i]), float(M[6 + i, 6 + i] - 1.0), float(M[6 + i, 12 + i]))
            for i in range(_N_LIN)
        )

    def set_params(self, params: AdmittanceParams) -> None:
        """Swap parameters; validated and stability-checked first (a refusal changes nothing).

        The state (dx, v, orientation) carries over unchanged. Ramp live changes with
        ``ramp_params`` over several steps; this method applies a change at once.
        """
        M = self._build_matrix(params)
        self._M = M
        self._velocity_rows = self._rows_of(M)
        self._params = params
        self._mK = np.concatenate([params.m, params.K])
        self._energy_J = None

    def energy(self) -> float:
        r"""Virtual energy 1/2 sum m v^2 + 1/2 sum K dx^2 [J]."""
        if self._energy_J is not None:  # the compiled step's, of the same state
            return self._energy_J
        p = self._params
        dx, v = self._u[:6], self._u[6:12]
        return 0.5 * float(np.dot(p.m, v * v) + np.dot(p.K, dx * dx))

    @property
    def params(self) -> AdmittanceParams:
        return self._params

    @property
    def discretization(self) -> Discretization:
        return self._discretization

    @property
    def dt(self) -> float:
        """Time step [s]."""
        return self._dt

    @property
    def rotation(self) -> bool:
        return self._rotation

    @property
    def state(self) -> AdmittanceState:
        return self._state

r"""Contact events and the impact ledger, from per-cycle foot forces and CoM velocity.

Pure numpy. Conventions:

- ``foot_force_W`` (n, k, 3): force of the surface on each of the k feet, in W [N].
- ``vcom_W`` (n, 3): centre-of-mass velocity in W [m/s].
- ``normal_W``: outward unit normal of the surface (pointing away from it, into free space).
  The *approach* velocity is the normal speed toward the surface just before contact
  (positive when approaching); the *rebound* velocity is the normal speed away from it when
  contact ends (positive when leaving).

An event runs from the first foot touching until every foot is off; gaps shorter than
``merge_gap_s`` are merged. Samples ``i_start .. i_end - 1`` are in contact (a slice), so
``i_end`` is the first sample after the event (``n`` when contact never ended).
Start and end times are interpolated at the threshold crossings of the largest foot force.

The mass-spring contact model of the paper (eq. 18-20) says that an elastic impact takes
:math:`\Delta t = \pi\sqrt{m/K}` and exchanges :math:`2 m v`; the ledger measures both.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from app.errors import EmulatorError
from app.types.results import ImpactMetrics

ArrayLike = np.ndarray


@dataclass(frozen=True)
class ContactEvent:
    """One contact: from the first foot touching until all feet are off."""

    i_start: int
    """Index of the first sample in contact."""
    i_end: int
    """Index of the first sample after contact (n if contact never ended)."""
    t_start_s: float
    """Interpolated start time [s]."""
    t_end_s: float
    """Interpolated end time [s] (last sample time if not ended)."""
    feet: tuple[int, ...]
    """Indices of the feet that touched during the event."""
    ended: bool
    """False when the run ended while still in contact."""

    @property
    def duration_s(self) -> float:
        """Contact duration [s]."""
        return self.t_end_s - self.t_start_s


@dataclass(frozen=True)
class ImpactRow:
    """One line of the impact ledger."""

    index: int
    t_start_s: float
    t_end_s: float
    duration_s: float
    ended: bool
    feet: tuple[int, ...]
    approach_normal_m_s: float
    """Normal speed toward the surface before contact [m/s] (positive approaching)."""
    approach_tangential_m_s: float
    """Tangential speed before contact [m/s]."""
    rebound_normal_m_s: float
    """Normal speed away from the surface after contact [m/s] (positive leaving)."""
    rebound_tangential_m_s: float
    """Tangential speed after contact [m/s]."""
    restitution: float
    """rebound_normal / approach_normal [-]."""
    impulse_Ns: float
    """Normal impulse of the contact forces, integral of F.n dt [N s]."""
    momentum_change_Ns: float
    """m * Delta v . n [N s] (NaN when the mass is unknown)."""
    impulse_error: float
    """(impulse - m Delta v) / (m Delta v) [-] (NaN when the mass is unknown)."""
    ke_before_J: float
    """Kinetic energy before contact [J] (NaN when the mass is unknown)."""
    ke_after_J: float
    """Kinetic energy after contact [J] (NaN when the mass is unknown)."""
    energy_absorbed_J: float
    """ke_before - ke_after [J]."""
    peak_force_N: float
    """Maximum norm of the summed foot forces [N]."""
    tangential_normal_ratio: float = math.nan
    """Largest over the feet of |tangential impulse| / normal impulse [-]: the friction the
    contact used (feet hold while it stays below mu). NaN with no normal impulse."""

    def as_dict(self) -> dict[str, object]:
        """The row as a flat dict (feet as a comma-separated string)."""
        d = asdict(self)
        d["feet"] = ",".join(str(f) for f in self.feet)
        return d


def _unit(normal_W: ArrayLike | tuple[float, float, float]) -> np.ndarray:
    n = np.asarray(normal_W, dtype=float).reshape(3)
    norm = float(np.linalg.norm(n))
    if not math.isfinite(norm) or norm <= 0.0:
        raise EmulatorError(f"normal_W must be a non-zero 3-vector, got {normal_W!r}")
    return n / norm


def _check_shapes(t_s: np.ndarray, foot_force_W: np.ndarray) -> None:
    if foot_force_W.ndim != 3 or foot_force_W.shape[2] != 3:
        raise EmulatorError(f"foot_force_W must have shape (n, k, 3), got {foot_force_W.shape}")
    if t_s.shape != (foot_force_W.shape[0],):
        raise EmulatorError(
            f"t_s must have shape ({foot_force_W.shape[0]},) to match foot_force_W, got {t_s.shape}"
        )


def _crossing(t_s: np.ndarray, f: np.ndarray, i0: int, i1: int, threshold: float) -> float:
    """Time where f crosses the threshold between samples i0 and i1 (linear interpolation)."""
    f0, f1 = float(f[i0]), float(f[i1])
    if f1 == f0:
        return float(t_s[i1])
    a = min(max((threshold - f0) / (f1 - f0), 0.0), 1.0)
    return float(t_s[i0] + a * (t_s[i1] - t_s[i0]))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) slices of the True runs in a boolean mask."""
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    d = np.diff(padded)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def detect_contacts(
    t_s: ArrayLike,
    foot_force_W: ArrayLike,
    threshold_N: float = 0.05,
    merge_gap_s: float = 0.01,
) -> list[ContactEvent]:
    """Contact events in a run.

    t_s: (n,) sample times [s]. foot_force_W: (n, k, 3) foot forces in W [N].
    threshold_N: a foot touches when its force norm exceeds this [N].
    merge_gap_s: contact gaps shorter than this are merged into one event [s].
    """
    t = np.asarray(t_s, dtype=float)
    F = np.asarray(foot_force_W, dtype=float)
    _check_shapes(t, F)
    n = t.shape[0]
    norms = np.linalg.norm(F, axis=2)  # (n, k)
    touching = norms > threshold_N
    fmax = norms.max(axis=1) if norms.shape[1] else np.zeros(n)
    merged: list[list[int]] = []
    for a, b in _runs(touching.any(axis=1)):
        if merged and t[a] - t[merged[-1][1] - 1] <= merge_gap_s:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    events = []
    for a, b in merged:
        t0 = _crossing(t, fmax, a - 1, a, threshold_N) if a > 0 else float(t[a])
        ended = b < n
        t1 = _crossing(t, fmax, b - 1, b, threshold_N) if ended else float(t[-1])
        feet = tuple(np.flatnonzero(touching[a:b].any(axis=0)).tolist())
        events.append(ContactEvent(a, b, t0, t1, feet, ended))
    return events


def _impulse(t: np.ndarray, fn: np.ndarray, ev: ContactEvent) -> float:
    """Integral of the normal force over the event, including the samples around it [N s]."""
    a = max(ev.i_start - 1, 0)
    b = min(ev.i_end + 1, t.shape[0])
    return float(np.trapezoid(fn[a:b], t[a:b]))


def _before_after(v: np.ndarray, ev: ContactEvent) -> tuple[np.ndarray, np.ndarray]:
    """CoM velocity just before contact and when it ends (or at the end of the run)."""
    before = v[max(ev.i_start - 1, 0)]
    after = v[ev.i_end] if ev.ended else v[-1]
    return before, after


def summarize_impact(
    t_s: ArrayLike,
    foot_force_W: ArrayLike,
    vcom_W: ArrayLike,
    normal_W: ArrayLike | tuple[float, float, float] = (0.0, 0.0, 1.0),
    mass_kg: float | None = None,
    threshold_N: float = 0.05,
    merge_gap_s: float = 0.01,
) -> ImpactMetrics | None:
    """Metrics of the first contact event, or None when nothing touched.

    vcom_W: (n, 3) centre-of-mass velocity [m/s]. normal_W: surface normal (unit-scaled here).
    mass_kg: the moving mass [kg]; gives ``momentum_change_Ns`` = m (v_after - v_before).n.
    """
    t = np.asarray(t_s, dtype=float)
    F = np.asarray(foot_force_W, dtype=float)
    events = detect_contacts(t, F, threshold_N, merge_gap_s)
    if not events:
        return None
    ev = events[0]
    n = _unit(normal_W)
    v = np.asarray(vcom_W, dtype=float).reshape(-1, 3)
    before, after = _before_after(v, ev)
    approach = -float(before @ n)
    rebound = float(after @ n)
    F_sum = F.sum(axis=1)  # (n, 3)
    peak = float(np.linalg.norm(F_sum[ev.i_start : ev.i_end], axis=1).max())
    dp = None if mass_kg is None else float(mass_kg) * (rebound + approach)
    return ImpactMetrics(
        approach_velocity=approach,
        rebound_velocity=rebound,
        restitution=rebound / approach if approach > 0.0 else math.nan,
        peak_force=peak,
        contact_duration=ev.duration_s,
        impact_time=ev.t_start_s,
        impulse_Ns=_impulse(t, F_sum @ n, ev),
        momentum_change_Ns=dp,
        ended=ev.ended,
    )


def _kinetic(
    v: np.ndarray, w: np.ndarray | None, mass_kg: float | None, inertia_W: np.ndarray | None
) -> float:
    """Translational (+ rotational when omega and inertia are given) kinetic energy [J]."""
    if mass_kg is None:
        return math.nan
    ke = 0.5 * float(mass_kg) * float(v @ v)
    if w is not None and inertia_W is not None:
        ke += 0.5 * float(w @ inertia_W @ w)
    return ke


def _split(v: np.ndarray, n: np.ndarray) -> tuple[float, float]:
    """Normal component and tangential speed of a velocity."""
    vn = float(v @ n)
    return vn, float(np.linalg.norm(v - vn * n))


def tangential_normal_ratio(
    t_s: np.ndarray, foot_force_W: np.ndarray, normal_W: np.ndarray, ev: ContactEvent
) -> float:
    """Largest over the feet of |integral of F_t| / integral of F_n over one event [-]."""
    sl = slice(max(ev.i_start - 1, 0), min(ev.i_end + 1, t_s.shape[0]))
    F, t = foot_force_W[sl], t_s[sl]
    fn = F @ normal_W  # (m, k)
    ft = F - fn[..., None] * normal_W  # (m, k, 3)
    jn = np.trapezoid(fn, t, axis=0)  # (k,)
    jt = np.linalg.norm(np.trapezoid(ft, t, axis=0), axis=1)
    touched = jn > 1e-9
    return float((jt[touched] / jn[touched]).max()) if touched.any() else math.nan


def ledger(
    t_s: ArrayLike,
    foot_force_W: ArrayLike,
    vcom_W: ArrayLike,
    normal_W: ArrayLike | tuple[float, float, float] = (0.0, 0.0, 1.0),
    mass_kg: float | None = None,
    omega_W: ArrayLike | None = None,
    inertia_W: ArrayLike | None = None,
    threshold_N: float = 0.05,
    merge_gap_s: float = 0.01,
) -> list[ImpactRow]:
    """The impact ledger: one row per contact event.

    omega_W: (n, 3) body angular velocity [rad/s] and inertia_W: (3, 3) inertia about the
    CoM in W [kg m^2]; when both are given the kinetic energy includes 1/2 w^T I w (the
    inertia is taken as constant: small rotations during an impact).
    """
    t = np.asarray(t_s, dtype=float)
    F = np.asarray(foot_force_W, dtype=float)
    n = _unit(normal_W)
    v = np.asarray(vcom_W, dtype=float).reshape(-1, 3)
    w = None if omega_W is None else np.asarray(omega_W, dtype=float).reshape(-1, 3)
    I_W = None if inertia_W is None else np.asarray(inertia_W, dtype=float).reshape(3, 3)
    F_sum = F.sum(axis=1)
    fn = F_sum @ n
    rows = []
    for idx, ev in enumerate(detect_contacts(t, F, threshold_N, merge_gap_s)):
        before, after = _before_after(v, ev)
        vn0, vt0 = _split(before, n)
        vn1, vt1 = _split(after, n)
        w0, w1 = (None, None) if w is None else _before_after(w, ev)
        ke0 = _kinetic(before, w0, mass_kg, I_W)
        ke1 = _kinetic(after, w1, mass_kg, I_W)
        impulse = _impulse(t, fn, ev)
        dp = math.nan if mass_kg is None else float(mass_kg) * (vn1 - vn0)
        rows.append(
            ImpactRow(
                index=idx,
                t_start_s=ev.t_start_s,
                t_end_s=ev.t_end_s,
                duration_s=ev.duration_s,
                ended=ev.ended,
                feet=ev.feet,
                approach_normal_m_s=-vn0,
                approach_tangential_m_s=vt0,
                rebound_normal_m_s=vn1,
                rebound_tangential_m_s=vt1,
                restitution=vn1 / -vn0 if vn0 < 0.0 else math.nan,
                impulse_Ns=impulse,
                momentum_change_Ns=dp,
                impulse_error=(impulse - dp) / dp if dp and math.isfinite(dp) else math.nan,
                ke_before_J=ke0,
                ke_after_J=ke1,
                energy_absorbed_J=ke0 - ke1,
                peak_force_N=float(np.linalg.norm(F_sum[ev.i_start : ev.i_end], axis=1).max()),
                tangential_normal_ratio=tangential_normal_ratio(t, F, n, ev),
            )
        )
    return rows

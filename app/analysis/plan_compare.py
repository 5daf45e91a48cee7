r"""Predicted against executed: how far a plan's run went from its preview (issue 13).

Both motions are given as :class:`Track` arrays on plan time (0 at the plan's start); the
executed one is interpolated onto the predicted samples over the time both cover. Errors
are executed minus predicted:

- base position :math:`|p_e - p_p|` [m], attitude :math:`2\,\mathrm{atan2}(|v|, |w|)` of
  :math:`q_p^{-1} q_e = (w, v)` [rad], linear velocity :math:`|v_e - v_p|` [m/s] and angular
  velocity :math:`|\omega_e - \omega_p|` [rad/s], each as RMS and max;
- event times: touchdown and lift-off, executed - predicted [s] (None where either run has
  no such event);
- the base velocity after touchdown: at lift-off when the run lifts off, else at the end of
  the run (the same rule for both), with its relative error
  :math:`|v_e - v_p| / |v_p|` [-].
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import msgspec
import numpy as np

from app.analysis.fidelity import rms_max
from app.errors import EmulatorError


class Track(NamedTuple):
    """A base motion on plan time (rows: samples, t strictly increasing)."""

    t_s: np.ndarray
    """(n,) plan time [s]."""
    p_B_W: np.ndarray
    """(n, 3) position of B in W [m]."""
    quat_W_B: np.ndarray
    """(n, 4) attitude (w, x, y, z)."""
    v_B_W: np.ndarray
    """(n, 3) velocity of B's origin in W [m/s]."""
    w_B_W: np.ndarray
    """(n, 3) angular velocity in W [rad/s]."""

    @classmethod
    def of(cls, traj: Any) -> Track:
        """From anything with these five fields (e.g. a preview's Trajectory of lists)."""
        f = [np.asarray(getattr(traj, k), dtype=float) for k in cls._fields]
        return cls(
            f[0], f[1].reshape(-1, 3), f[2].reshape(-1, 4), f[3].reshape(-1, 3), f[4].reshape(-1, 3)
        )


class ErrorStats(msgspec.Struct, frozen=True):
    """RMS and largest value of an error over time (NaN: no common samples)."""

    rms: float
    max: float


class EventError(msgspec.Struct, frozen=True):
    """One event's time in both runs [s] and executed - predicted [s] (None: missing)."""

    predicted_s: float | None
    executed_s: float | None
    error_s: float | None


class VelocityAfterTouchdown(msgspec.Struct, frozen=True):
    """The base velocity after touchdown in both runs (None: a run did not touch down)."""

    rule: str
    """Where it is read: 'at lift-off' or 'at the end' (of the predicted run's events)."""
    predicted_m_s: list[float] | None
    """(3,) [m/s]"""
    executed_m_s: list[float] | None
    """(3,) [m/s]"""
    speed_predicted_m_s: float | None
    speed_executed_m_s: float | None
    relative_error: float | None
    """|v_e - v_p| / |v_p| [-]."""


class PlanComparison(msgspec.Struct, frozen=True):
    """Executed against predicted, over the plan time both runs cover."""

    world: str
    """The predicted world compared with ('emulation' or 'reference')."""
    t_common_s: tuple[float, float]
    """Plan time span compared [s]."""
    samples: int
    position_m: ErrorStats
    attitude_rad: ErrorStats
    velocity_m_s: ErrorStats
    angular_velocity_rad_s: ErrorStats
    touchdown: EventError
    liftoff: EventError
    velocity_after_touchdown: VelocityAfterTouchdown


def attitude_error_rad(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    r"""Rotation angle of :math:`q_a^{-1} q_b` per row, in [0, pi] [rad] ((n, 4) each)."""
    a = q_a / np.linalg.norm(q_a, axis=1, keepdims=True)
    b = q_b / np.linalg.norm(q_b, axis=1, keepdims=True)
    w = np.sum(a * b, axis=1)
    v = a[:, :1] * b[:, 1:] - b[:, :1] * a[:, 1:] - np.cross(a[:, 1:], b[:, 1:])
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=1), np.abs(w))


def _interp(t: np.ndarray, tr: Track) -> Track:
    """``tr`` linearly interpolated at times ``t`` (quaternions renormalized, sign-aligned)."""

    def col(x: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(t, tr.t_s, x[:, i]) for i in range(x.shape[1])], axis=1)

    q = tr.quat_W_B.copy()
    flip = np.sum(q[1:] * q[:-1], axis=1) < 0.0  # keep neighbours in one hemisphere
    sign = np.concatenate(([1.0], np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)))
    q = col(q * sign[:, None])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return Track(t, col(tr.p_B_W), q, col(tr.v_B_W), col(tr.w_B_W))


def error_series(pred: Track, exe: Track) -> tuple[Track, dict[str, np.ndarray]]:
    """The predicted samples within the common span, and the four error series on them
    ('position_m', 'attitude_rad', 'velocity_m_s', 'angular_velocity_rad_s')."""
    for name, tr in (("predicted", pred), ("executed", exe)):
        if len(tr.t_s) < 2 or np.any(np.diff(tr.t_s) <= 0):
            raise EmulatorError(f"the {name} motion needs 2+ samples in increasing time")
    lo, hi = max(pred.t_s[0], exe.t_s[0]), min(pred.t_s[-1], exe.t_s[-1])
    keep = (pred.t_s >= lo) & (pred.t_s <= hi)
    p = Track(*(x[keep] for x in pred))
    e = _interp(p.t_s, exe)
    errors = {
        "position_m": np.linalg.norm(e.p_B_W - p.p_B_W, axis=1),
        "attitude_rad": attitude_error_rad(p.quat_W_B, e.quat_W_B),
        "velocity_m_s": np.linalg.norm(e.v_B_W - p.v_B_W, axis=1),
        "angular_velocity_rad_s": np.linalg.norm(e.w_B_W - p.w_B_W, axis=1),
    }
    return p, errors


def errors_at(
    pred: Track,
    t_s: float,
    p_B_W: np.ndarray,
    quat_W_B: np.ndarray,
    v_B_W: np.ndarray,
    w_B_W: np.ndarray,
) -> tuple[float, float, float, float]:
    """The four errors of one executed sample at plan time ``t_s`` against the prediction
    there: (position [m], attitude [rad], velocity [m/s], angular velocity [rad/s])."""
    p = _interp(np.array([t_s]), pred)
    e = Track(p.t_s, p_B_W[None], quat_W_B[None], v_B_W[None], w_B_W[None])
    return (
        float(np.linalg.norm(e.p_B_W - p.p_B_W)),
        float(attitude_error_rad(p.quat_W_B, e.quat_W_B)[0]),
        float(np.linalg.norm(e.v_B_W - p.v_B_W)),
        float(np.linalg.norm(e.w_B_W - p.w_B_W)),
    )


def _event(pred_s: float | None, exe_s: float | None) -> EventError:
    err = None if pred_s is None or exe_s is None else exe_s - pred_s
    return EventError(pred_s, exe_s, err)


def _velocity_at(tr: Track, t_s: float) -> np.ndarray:
    return np.array([np.interp(t_s, tr.t_s, tr.v_B_W[:, i]) for i in range(3)])


def velocity_after_touchdown(
    pred: Track,
    exe: Track,
    pred_events: tuple[float | None, float | None],
    exe_events: tuple[float | None, float | None],
) -> VelocityAfterTouchdown:
    """The base velocity after touchdown: at each run's own lift-off if the predicted run
    lifts off, else at the end of the common span. Events are (touchdown_s, liftoff_s)."""
    (td_p, lo_p), (td_e, lo_e) = pred_events, exe_events
    if td_p is None or td_e is None:
        return VelocityAfterTouchdown("no touchdown", None, None, None, None, None)
    if lo_p is not None and lo_e is not None:
        rule, tp, te = "at lift-off", lo_p, lo_e
    else:
        rule = "at the end"
        tp = te = min(pred.t_s[-1], exe.t_s[-1])
    vp, ve = _velocity_at(pred, tp), _velocity_at(exe, te)
    sp, se = float(np.linalg.norm(vp)), float(np.linalg.norm(ve))
    rel = float(np.linalg.norm(ve - vp) / sp) if sp > 0.0 else None
    return VelocityAfterTouchdown(rule, vp.tolist(), ve.tolist(), sp, se, rel)


def compare(
    pred: Track,
    exe: Track,
    pred_events: tuple[float | None, float | None],
    exe_events: tuple[float | None, float | None],
    world: str = "emulation",
) -> PlanComparison:
    """Executed against predicted. Events are (touchdown_s, liftoff_s) in plan time [s]."""
    p, errors = error_series(pred, exe)
    stats = {k: ErrorStats(*rms_max(v)) for k, v in errors.items()}
    span = (float(p.t_s[0]), float(p.t_s[-1])) if len(p.t_s) else (math.nan, math.nan)
    return PlanComparison(
        world=world,
        t_common_s=span,
        samples=len(p.t_s),
        position_m=stats["position_m"],
        attitude_rad=stats["attitude_rad"],
        velocity_m_s=stats["velocity_m_s"],
        angular_velocity_rad_s=stats["angular_velocity_rad_s"],
        touchdown=_event(pred_events[0], exe_events[0]),
        liftoff=_event(pred_events[1], exe_events[1]),
        velocity_after_touchdown=velocity_after_touchdown(pred, exe, pred_events, exe_events),
    )

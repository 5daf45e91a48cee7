r"""Limb joint targets of a plan at a time (pure maths, no clock).

A step ramps from the targets the previous step left, :math:`q_a`, to its own, :math:`q_b`,
with :math:`s = (t - t_0) / T` clipped to [0, 1]:

.. math::
   q(t) = q_a + (q_b - q_a)\,\sigma(s), \qquad
   \sigma_{linear}(s) = s, \quad \sigma_{cubic}(s) = 3 s^2 - 2 s^3

(the cubic has zero rate at both ends). 'hold' jumps to :math:`q_b` at :math:`t_0`. Before
the first step the targets are the rest posture; after a step, its :math:`q_b` is held.
Peak target rates: :math:`|q_b - q_a| / T` (linear), :math:`1.5\,|q_b - q_a| / T` (cubic).
"""

from __future__ import annotations

import numpy as np

from app.types.plan import Plan, PlanStep

CUBIC_PEAK_RATE = 1.5
"""Peak of d sigma / ds for the cubic ramp [-]."""


def blend(interpolation: str, s: np.ndarray | float) -> np.ndarray:
    """sigma(s) of a ramp, s clipped to [0, 1] [-] (elementwise)."""
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    if interpolation == "linear":
        return s
    if interpolation == "cubic":
        return s * s * (3.0 - 2.0 * s)
    return np.ones_like(s)  # hold: at the target from the step's start


def step_starts_rad(plan: Plan, rest_rad: np.ndarray) -> list[np.ndarray]:
    """Targets each step starts from [rad]: rest for the first, then the previous end."""
    q = np.asarray(rest_rad, dtype=float)
    out = []
    for step in plan.steps:
        out.append(q)
        q = np.asarray(step.targets_rad, dtype=float)
    return out


def limb_target_series(plan: Plan, t_s: np.ndarray, rest_rad: np.ndarray) -> np.ndarray:
    """Joint targets at each plan time of t_s (n,) [s] -> (n, 3 n_limbs) [rad].

    rest_rad: (3 n_limbs,) the rest posture, held before the first step.
    """
    t = np.asarray(t_s, dtype=float).reshape(-1)
    rest = np.asarray(rest_rad, dtype=float)
    q = np.tile(rest, (t.size, 1))
    for step, q_a in zip(plan.steps, step_starts_rad(plan, rest), strict=True):
        on = t >= step.t_start_s
        if not on.any():
            break
        q_b = np.asarray(step.targets_rad, dtype=float)
        if step.duration_s > 0:
            s = (t[on] - step.t_start_s) / step.duration_s
        else:
            s = np.ones(int(on.sum()))
        q[on] = q_a + np.outer(blend(step.interpolation, s), q_b - q_a)
    return q


def limb_targets_rad(plan: Plan, t_s: float, rest_rad: np.ndarray) -> np.ndarray:
    """Joint targets of every limb joint at plan time t_s [s] -> (3 n_limbs,) [rad]
    (:func:`limb_target_series` at one time)."""
    return limb_target_series(plan, np.array([t_s]), rest_rad)[0]


def peak_rate_rad_s(step: PlanStep, q_start_rad: np.ndarray) -> np.ndarray:
    """Largest target rate of each joint during a ramp [rad/s] (inf for 'hold' with a jump)."""
    dq = np.abs(np.asarray(step.targets_rad, dtype=float) - q_start_rad)
    if step.interpolation == "hold":
        return np.where(dq > 0, np.inf, 0.0)
    factor = CUBIC_PEAK_RATE if step.interpolation == "cubic" else 1.0
    return factor * dq / step.duration_s

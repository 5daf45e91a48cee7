r"""Damping ratio and period of a mass-spring-damper, measured and in closed form.

The virtual dynamics of eq. (1), :math:`m\ddot x + C\dot x + Kx = q`, per axis, have

.. math::
    \omega_n = \sqrt{K/m}, \quad \zeta = \frac{C}{2\sqrt{mK}}, \quad
    \omega_d = \omega_n\sqrt{1-\zeta^2}, \quad T_d = 2\pi/\omega_d .

The measurement works on a free (unforced) response. Underdamped: the extrema of a damped
sinusoid are exactly :math:`T_d/2` apart and successive peak-to-trough swings shrink by
:math:`e^{-\delta/2}` with the log decrement :math:`\delta = 2\pi\zeta/\sqrt{1-\zeta^2}`;
swings (not values) make the estimate independent of a constant offset. Overdamped (or
fewer than four extrema): a least-squares linear-prediction (Prony) fit of the two poles.

What a window can resolve (:func:`window_needed_s`): a pole slower than the window looks
like an offset or a drift. Measured on the exact admittance response of impedance case 3
(slow pole 29.8 s) with 10 um of position noise: a window of 0.2 / 0.5 / 1 / 2 slow time
constants gives zeta -80 / -37 / -1.1 / 0.0 % off the closed form (case 4, 292 s: +109 % at
0.2, -1 % at 0.5, +0.2 % at 1). So a fit is *resolved* when the free window lasts at least
the slowest time constant :math:`1/\min|\mathrm{Re}\,s|`, or, oscillating, at least
:data:`RESOLVE_PERIODS` damped periods (the log decrement then has its swings).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from app.errors import EmulatorError


class ResponseMetrics(NamedTuple):
    damping_ratio: float
    """zeta [-] (NaN when it cannot be measured)."""
    period_s: float | None
    """Damped period T_d [s]; None when the response does not oscillate."""


def closed_form_metrics(m: float, K: float, C: float) -> ResponseMetrics:
    r"""zeta = C / (2 sqrt(m K)) and T_d = 2 pi / omega_d; period None when zeta >= 1.

    m: mass [kg] (> 0). K: stiffness [N/m] (K = 0: zeta inf, no period). C: damping [N s/m].
    """
    if m <= 0.0 or K < 0.0 or C < 0.0:
        raise EmulatorError(f"need m > 0, K >= 0, C >= 0; got m={m}, K={K}, C={C}")
    if K == 0.0:
        return ResponseMetrics(math.inf, None)
    wn = math.sqrt(K / m)
    zeta = C / (2.0 * math.sqrt(m * K))
    if zeta >= 1.0:
        return ResponseMetrics(zeta, None)
    return ResponseMetrics(zeta, 2.0 * math.pi / (wn * math.sqrt(1.0 - zeta * zeta)))


RESOLVE_PERIODS = 2.0
"""Damped periods a window needs for the log decrement of an oscillating response [-]."""


def window_needed_s(m: float, K: float, C: float) -> float:
    r"""Shortest free-response window that resolves the poles of :math:`m s^2 + C s + K`
    [s]: the slowest time constant, or :data:`RESOLVE_PERIODS` damped periods when it
    oscillates, whichever is shorter; inf when a pole is at 0 (K = 0 or C = K = 0: a drift
    has no damping ratio to fit)."""
    if m <= 0.0 or K < 0.0 or C < 0.0:
        raise EmulatorError(f"need m > 0, K >= 0, C >= 0; got m={m}, K={K}, C={C}")
    if K == 0.0:
        return math.inf
    s = np.roots([m, C, K]).astype(complex)
    slowest = float(np.abs(s.real).min())
    tau = math.inf if slowest == 0.0 else 1.0 / slowest
    wd = float(np.abs(s.imag).max())
    return min(tau, RESOLVE_PERIODS * 2.0 * math.pi / wd) if wd > 0.0 else tau


def _extrema(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Times and values of the local extrema, refined by parabolic interpolation."""
    d = np.diff(x)
    sign = np.sign(d)
    # Carry the last non-zero sign over flat stretches so plateaus are not counted twice.
    nz = np.flatnonzero(sign)
    if nz.size < 2:
        return np.empty(0), np.empty(0)
    sign = sign[nz]
    turns = nz[np.flatnonzero(sign[1:] != sign[:-1]) + 1]  # index i of d[i]: x[i] is extremum
    ts, xs = [], []
    for i in turns:
        if i <= 0 or i >= x.size - 1:
            continue
        y0, y1, y2 = x[i - 1], x[i], x[i + 1]
        den = y0 - 2.0 * y1 + y2
        a = 0.5 * (y0 - y2) / den if den != 0.0 else 0.0
        a = min(max(a, -0.5), 0.5)
        h = t[i + 1] - t[i]
        ts.append(t[i] + a * h)
        xs.append(y1 - 0.25 * (y0 - y2) * a)
    return np.asarray(ts), np.asarray(xs)


def _log_decrement(te: np.ndarray, xe: np.ndarray, rel_floor: float) -> ResponseMetrics | None:
    """zeta and T_d from successive swings between extrema; None when too few are usable."""
    swings = np.abs(np.diff(xe))
    keep = swings > rel_floor * swings.max() if swings.size else swings.astype(bool)
    # Use the leading run of swings above the floor (noise takes over after it).
    n = int(np.argmin(keep)) if not keep.all() else keep.size
    if n < 3:
        return None
    sw = swings[:n]
    half_dec = np.log(sw[:-1] / sw[1:])  # delta / 2 per half period
    delta = 2.0 * float(np.mean(half_dec))
    zeta = delta / math.sqrt(4.0 * math.pi**2 + delta**2)
    period = 2.0 * float(np.mean(np.diff(te[: n + 1])))
    return ResponseMetrics(zeta, period)


def _prony(t: np.ndarray, x: np.ndarray) -> ResponseMetrics:
    """Two-pole linear-prediction fit x[k+2] = a1 x[k+1] + a2 x[k] + c (least squares)."""
    step = max(1, x.size // 400)
    xs, h = x[::step], float(t[step] - t[0])
    if xs.size < 6:
        return ResponseMetrics(math.nan, None)
    A = np.column_stack([xs[1:-1], xs[:-2], np.ones(xs.size - 2)])
    (a1, a2, _), *_ = np.linalg.lstsq(A, xs[2:], rcond=None)
    z = np.roots([1.0, -a1, -a2]).astype(complex)
    if np.any(np.abs(z) <= 0.0):
        return ResponseMetrics(math.nan, None)
    s = np.log(z) / h
    wn = math.sqrt(abs(float(np.real(s[0] * s[1]))))
    if wn == 0.0:
        return ResponseMetrics(math.nan, None)
    zeta = -float(np.real(s[0] + s[1])) / (2.0 * wn)
    wd = abs(float(np.imag(s[0])))
    return ResponseMetrics(zeta, 2.0 * math.pi / wd if wd > 1e-9 * wn else None)


def damped_response_metrics(
    t: np.ndarray, x: np.ndarray, rel_floor: float = 0.02
) -> ResponseMetrics:
    """Measured (damping_ratio, period_s) of a free decaying response.

    t: (n,) times [s], uniformly sampled. x: (n,) position or velocity of the free response
    (after any input has ended) [any unit]. rel_floor: swings smaller than this fraction of
    the largest are ignored as noise [-].
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.ndim != 1 or t.shape != x.shape or t.size < 8:
        raise EmulatorError(f"t and x must be equal 1-D arrays of >= 8 samples, got {x.shape}")
    te, xe = _extrema(t, x)
    if te.size >= 4:
        r = _log_decrement(te, xe, rel_floor)
        if r is not None:
            return r
    return _prony(t, x)

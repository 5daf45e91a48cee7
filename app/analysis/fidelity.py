r"""Fidelity of an emulated run against the reference world (the robot truly in µg).

Both bodies are given as arrays over the same cycles (rows where one is absent are NaN and
are skipped): base position and velocity error over time, and per contact event the error
in restitution, contact time, impact time and absorbed energy. Errors are emulation minus
reference.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from app.analysis.impacts import ImpactRow, ledger
from app.types.results import Fidelity


class BodyArrays(Protocol):
    """What fidelity needs of a body's recorded truth (e.g. recording's BodySeries), read-only."""

    @property
    def p_B_W(self) -> np.ndarray: ...
    @property
    def twist_B_W(self) -> np.ndarray: ...
    @property
    def foot_force_W(self) -> np.ndarray: ...
    @property
    def vcom_W(self) -> np.ndarray: ...


def error_series(emul: BodyArrays, ref: BodyArrays) -> tuple[np.ndarray, np.ndarray]:
    """(|p_emul - p_ref| (n,) [m], |v_emul - v_ref| (n,) [m/s]) of the base over time."""
    n = min(len(emul.p_B_W), len(ref.p_B_W))
    dp = np.linalg.norm(emul.p_B_W[:n] - ref.p_B_W[:n], axis=1)
    dv = np.linalg.norm(emul.twist_B_W[:n, :3] - ref.twist_B_W[:n, :3], axis=1)
    return dp, dv


def rms_max(x: np.ndarray) -> tuple[float, float]:
    """(RMS, max) of the finite entries of ``x`` ((NaN, NaN) when none)."""
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan
    return float(np.sqrt(np.mean(x * x))), float(x.max())


def _valid(t: np.ndarray, body: BodyArrays) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows where the body's force and velocity are finite."""
    n = min(len(t), len(body.vcom_W), len(body.foot_force_W))
    F, v = body.foot_force_W[:n], body.vcom_W[:n]
    ok = np.isfinite(v).all(axis=1) & np.isfinite(F.reshape(n, -1)).all(axis=1)
    return t[:n][ok], F[ok], v[ok]


def body_ledger(
    t_s: np.ndarray, body: BodyArrays, normal_W: np.ndarray, mass_kg: float | None
) -> list[ImpactRow]:
    """The impact ledger of one recorded body (NaN rows dropped)."""
    t, F, v = _valid(np.asarray(t_s, dtype=float), body)
    if t.size < 2 or F.shape[1] == 0:
        return []
    return ledger(t, F, v, normal_W, mass_kg)


def fidelity(
    t_s: np.ndarray,
    emul: BodyArrays,
    ref: BodyArrays,
    normal_W: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0),
    mass_kg: float | None = None,
) -> Fidelity:
    """Compare the emulated body with the reference body over one run."""
    n_W = np.asarray(normal_W, dtype=float)
    dp, dv = error_series(emul, ref)
    p_rms, p_max = rms_max(dp)
    v_rms, v_max = rms_max(dv)
    le, lr = body_ledger(t_s, emul, n_W, mass_kg), body_ledger(t_s, ref, n_W, mass_kg)
    nan = math.nan
    e_err = t_err = ti_err = nan
    if le and lr:
        e_err = le[0].restitution - lr[0].restitution
        t_err = le[0].duration_s - lr[0].duration_s
        ti_err = le[0].t_start_s - lr[0].t_start_s
    energy = tuple(a.energy_absorbed_J - b.energy_absorbed_J for a, b in zip(le, lr, strict=False))
    return Fidelity(p_rms, p_max, v_rms, v_max, e_err, t_err, ti_err, energy, (len(le), len(lr)))

r"""Tables of the session report: headline numbers (emulation, reference, paper), the
eq. (17)-(28) predictions beside the measurements, the impact ledger, the passivity verdict.

Rows are dicts (header = keys of the first row) rendered by ``report.html_table``. The run
view is ``app.analysis.report._Run``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from app.analysis.impacts import ImpactRow
from app.analysis.predictions import predict_from_config
from app.analysis.report_figures import rotation_deg
from app.analysis.response import closed_form_metrics, damped_response_metrics, window_needed_s

NAN = math.nan


def _first(rows: list[ImpactRow]) -> ImpactRow | None:
    return rows[0] if rows else None


def max_rotation_deg(run: Any, body: Any) -> float:
    """Largest base rotation angle since emulation start [deg] (NaN without a body)."""
    if body is None or getattr(body, "quat_W_B", None) is None:
        return NAN
    r = rotation_deg(body.quat_W_B, run.i_emul)
    a = np.linalg.norm(r, axis=1)
    return float(np.nanmax(a)) if np.isfinite(a).any() else NAN


def headline(run: Any, paper: dict[str, Any], e_net_end_J: float) -> list[dict[str, Any]]:
    """The numbers a lab user checks first: first impact, rotation, energy, E_net."""
    e, r = _first(run.ledger_emu), _first(run.ledger_ref)
    spec = (
        ("impact time [s]", "t_start_s"),
        ("approach velocity [m/s]", "approach_normal_m_s"),
        ("rebound velocity [m/s]", "rebound_normal_m_s"),
        ("restitution [-]", "restitution"),
        ("contact duration [s]", "duration_s"),
        ("peak force [N]", "peak_force_N"),
        ("energy absorbed by the limbs [J]", "energy_absorbed_J"),
    )
    rows = [
        {
            "quantity": q,
            "emulation": getattr(e, k, NAN),
            "reference": getattr(r, k, NAN),
            "paper": paper.get(q, ""),
        }
        for q, k in spec
    ]
    rows.append(
        {
            "quantity": "base rotation after impact [deg]",
            "emulation": max_rotation_deg(run, run.truth),
            "reference": max_rotation_deg(run, run.ref),
            "paper": paper.get("base rotation after impact [deg]", ""),
        }
    )
    rows.append(
        {
            "quantity": "passivity: E_net at end [J]",
            "emulation": e_net_end_J,
            "reference": 0.0,
            "paper": "",
        }
    )
    if e is not None and r is not None and r.restitution:
        err = 100.0 * (e.restitution - r.restitution) / r.restitution
        rows.append(
            {"quantity": "restitution error [%]", "emulation": err, "reference": 0.0, "paper": ""}
        )
    return rows


def passivity_verdict(e_net: np.ndarray, t_s: np.ndarray, tolerance_J: float) -> str:
    """One sentence: did the run gain energy (E_net > tolerance at the end)?"""
    if e_net.size == 0:
        return "No emulated cycles: nothing to observe."
    end, i_max = float(e_net[-1]), int(np.argmax(e_net))
    peak = f"peak {e_net[i_max] * 1e3:.2f} mJ at t = {t_s[i_max]:.3f} s"
    if end > tolerance_J:
        return (
            f"This run GAINED ENERGY: the emulator created {end * 1e3:.2f} mJ ({peak}); "
            "the rebound is faster than the contact alone would give (loop delay)."
        )
    return f"Passive: E_net at the end is {end * 1e3:.2f} mJ ({peak})."


def predictions(run: Any) -> list[dict[str, Any]]:
    """eq. (17)-(28) predictions beside the first impact, emulation and reference."""
    first, ref = _first(run.ledger_emu), _first(run.ledger_ref)
    try:
        ratio = first.tangential_normal_ratio if first else math.nan
        measured = ratio if math.isfinite(ratio) else None
        p = predict_from_config(run.cfg, first.approach_normal_m_s if first else None, measured)
    except Exception:  # noqa: BLE001 - predictions need the robot model; report anyway
        return response_rows(run)

    def mean_force(r: ImpactRow | None) -> float:
        return r.impulse_Ns / r.duration_s if r and r.duration_s else NAN

    def k_implied(r: ImpactRow | None) -> float:
        return p.mass_kg * (math.pi / r.duration_s) ** 2 if r and r.duration_s else NAN

    rows = [
        {
            "quantity": "emulated mass M [kg]",
            "predicted": p.mass_kg,
            "emulation": NAN,
            "reference": NAN,
        },
        {
            "quantity": f"contact stiffness K [N/m] (eq. 17, {p.foot_regime} feet, + surface; "
            "measured: M (π/Δt)²)",
            "predicted": p.stiffness_N_m,
            "emulation": k_implied(first),
            "reference": k_implied(ref),
        },
        {
            "quantity": "contact duration Δt [s] (eq. 20)",
            "predicted": p.contact_duration_s,
            "emulation": getattr(first, "duration_s", NAN),
            "reference": getattr(ref, "duration_s", NAN),
        },
        {
            "quantity": "mean force [N] (eq. 21: 2Mv/Δt)",
            "predicted": p.contact_force_mean_N,
            "emulation": mean_force(first),
            "reference": mean_force(ref),
        },
        {
            "quantity": "peak force [N] (half-sine: √(MK) v)",
            "predicted": p.contact_force_peak_N,
            "emulation": getattr(first, "peak_force_N", NAN),
            "reference": getattr(ref, "peak_force_N", NAN),
        },
        {
            "quantity": "momentum exchanged [N s] (impulse ∫F·n dt)",
            "predicted": p.mass_kg * (first.approach_normal_m_s if first else NAN),
            "emulation": getattr(first, "impulse_Ns", NAN),
            "reference": getattr(ref, "impulse_Ns", NAN),
        },
        {
            "quantity": "feet: held if tangential/normal force ratio ≤ μ, else sliding",
            "predicted": f"{p.foot_regime} (ratio {p.tangential_normal_ratio:.2f} "
            f"{p.ratio_source}, μ = {p.friction:g})",
            "emulation": getattr(first, "tangential_normal_ratio", NAN),
            "reference": getattr(ref, "tangential_normal_ratio", NAN),
        },
        {
            "quantity": "limb normal stiffness [N/m], held / sliding foot (eq. 17)",
            "predicted": (p.limb_stiffness_held_N_m, p.limb_stiffness_sliding_N_m),
            "emulation": NAN,
            "reference": NAN,
        },
        {
            "quantity": "no slip: μ ≥ tan θ",
            "predicted": f"{'holds' if p.no_slip else 'slips'} (μ = {p.friction:g}, "
            f"tan θ = {p.friction_needed:.3g})",
            "emulation": NAN,
            "reference": NAN,
        },
        {
            "quantity": "eq. (28) as printed [s/kg: dimensionally wrong], vs approach [m/s]",
            "predicted": p.approach_velocity_bound_as_printed,
            "emulation": getattr(first, "approach_normal_m_s", NAN),
            "reference": getattr(ref, "approach_normal_m_s", NAN),
        },
    ]
    return rows + response_rows(run)


def _free_response(run: Any, body: Any, axis: int, t_free: float) -> tuple[float, float]:
    if body is None:
        return NAN, NAN
    sel = (run.t >= t_free) & np.isfinite(body.p_B_W[:, axis])
    if np.count_nonzero(sel) < 8:
        return NAN, NAN
    try:
        z, period = damped_response_metrics(run.t[sel], body.p_B_W[sel, axis])
    except Exception:  # noqa: BLE001 - an overdamped or flat response has no period
        return NAN, NAN
    return z, period or NAN


def response_rows(run: Any) -> list[dict[str, Any]]:
    """Impedance cases: damping ratio and period after the force pulse beside eq. (1)'s
    closed form for the emulated mass M, virtual K and C."""
    pulse = run.cfg.experiment.pulse
    if pulse is None:
        return []
    axis = int(np.argmax(np.abs(np.asarray(pulse.wrench_W[:3], dtype=float))))
    c = run.cfg.controller
    t_free = pulse.start_s + pulse.duration_s
    cf = closed_form_metrics(run.mass or c.m[axis], c.K[axis], c.C[axis])
    ze, pe = _free_response(run, run.truth, axis, t_free)
    zr, pr = _free_response(run, run.ref, axis, t_free)
    ax = "xyz"[axis]
    window = float(run.t[-1] - t_free) if len(run.t) else 0.0
    needed = window_needed_s(run.mass or c.m[axis], c.K[axis], c.C[axis])
    fit = "resolved" if window >= needed else "UNRESOLVED: not a measurement"
    return [
        {
            "quantity": f"free window [s] ({ax}), needed to resolve the poles",
            "predicted": needed,
            "emulation": window,
            "reference": fit,
        },
        {
            "quantity": f"damping ratio ζ [-] ({ax})",
            "predicted": cf.damping_ratio,
            "emulation": ze,
            "reference": zr,
        },
        {
            "quantity": f"period [s] ({ax})",
            "predicted": cf.period_s or NAN,
            "emulation": pe,
            "reference": pr,
        },
    ]


LEDGER_COLUMNS = (
    ("#", "index"),
    ("start [s]", "t_start_s"),
    ("duration [s]", "duration_s"),
    ("feet", "feet"),
    ("v_in normal [m/s]", "approach_normal_m_s"),
    ("v_in tang. [m/s]", "approach_tangential_m_s"),
    ("v_out normal [m/s]", "rebound_normal_m_s"),
    ("v_out tang. [m/s]", "rebound_tangential_m_s"),
    ("e [-]", "restitution"),
    ("impulse [N s]", "impulse_Ns"),
    ("M Δv [N s]", "momentum_change_Ns"),
    ("KE before [J]", "ke_before_J"),
    ("KE after [J]", "ke_after_J"),
    ("absorbed [J]", "energy_absorbed_J"),
    ("peak force [N]", "peak_force_N"),
    ("ended", "ended"),
)


def ledger_rows(rows: list[ImpactRow]) -> list[dict[str, Any]]:
    """The impact ledger with unit-bearing column labels (feet numbered from 1)."""
    out = []
    for r in rows:
        d = r.as_dict()
        d["feet"] = ",".join(str(f + 1) for f in r.feet)
        out.append({label: d[k] for label, k in LEDGER_COLUMNS})
    return out

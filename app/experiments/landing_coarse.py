"""The coarse stage of the landing finder: batches of candidates landed in the
reference world (:func:`app.sim.rollout.roll_landings`) and judged, one row each.

A row says how the landing ended (``kind``), whether it attaches
(:func:`app.experiments.attachment.judge`; still on the surface when the window closes:
'undecided'), whether all feet touched together and the hull did not (*safe* with
attached), the peak contact force, and whether the testbed could emulate it: the
predicted F/T reading within ``safety.force_limit_fraction`` of the sensor range, the
flange inside the workspace, slower than ``safety.max_tip_speed_m_s`` and turning slower
than the wrist joints can.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.config import Config
from app.experiments import distributed as dist
from app.experiments.attachment import Gravity, judge
from app.experiments.landing_candidates import (
    config_keys,
    gravity_config,
    landing_case,
    world_config,
)
from app.sim.landing_world import LandingCase, LandingWorld, landing_world, surface_normal_W
from app.sim.rollout import LandingOutcomes, roll_landings

WINDOW_S = 8.0
"""Time a landing gets after touch-down to leave the surface or come to rest [s]: a
landing on one foot rocks for ~0.07-0.14 m / v_n before it leaves (0.02 m/s at 15 deg:
~7 s); one still on the surface then is 'undecided' (not attached)."""


@dataclass(frozen=True)
class CoarseBatch:
    """One coarse task: candidates sharing a reference world."""

    cfg: Config
    """The world's configuration (posture and config keys applied)."""
    cases: tuple[LandingCase, ...]
    gravity: tuple[str, ...]
    rest_limit_s: float
    threads: int = 1
    """MuJoCo threads of the rollout: the usable cores when the batch runs in the only
    process, 1 in each of several worker processes."""


def coarse_batch(batch: CoarseBatch) -> list[dist.Row]:
    """Worker: land a batch in the reference world and judge each landing -> rows."""
    cpu0 = time.process_time()
    world = landing_world(batch.cfg)
    out = roll_landings(world, list(batch.cases), threads=batch.threads, window_s=WINDOW_S)
    rows = landing_rows(world, batch, out)
    cpu = (time.process_time() - cpu0) / len(rows)
    steps = out.case_steps.tolist()
    return [r | {"cpu_s": cpu, "physics_steps": n} for r, n in zip(rows, steps, strict=True)]


def _fit_S(world: LandingWorld, out: LandingOutcomes) -> tuple[np.ndarray, np.ndarray]:
    """(n,) largest |wrench| / limit over the axes, and the axis it is on."""
    cfg = world.cfg
    limit = cfg.safety.force_limit_fraction * np.asarray(cfg.sensor.range, dtype=float)
    frac = out.peak_wrench_S / limit
    return frac.max(axis=1), frac.argmax(axis=1)


def _arm(world: LandingWorld, out: LandingOutcomes) -> list[str]:
    """Why the arm could not carry each landing ('' if it could)."""
    cfg = world.cfg
    lo, hi = np.asarray(cfg.arm.workspace.min_m), np.asarray(cfg.arm.workspace.max_m)
    wrist = float(np.min(cfg.arm.joint_velocity_limits_rad_s[4:]))
    reasons = []
    for i in range(len(out.kind)):
        r = []
        if np.any(out.flange_min_W[i] < lo) or np.any(out.flange_max_W[i] > hi):
            r.append("flange leaves the workspace")
        if out.peak_flange_speed_m_s[i] > cfg.safety.max_tip_speed_m_s:
            r.append(f"tip speed {out.peak_flange_speed_m_s[i]:.2f} m/s")
        if out.peak_rate_rad_s[i] > wrist:
            r.append(f"turn rate {out.peak_rate_rad_s[i]:.2f} rad/s")
        reasons.append("; ".join(r))
    return reasons


AXES_S = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")


def landing_rows(world: LandingWorld, batch: CoarseBatch, out: LandingOutcomes) -> list[dist.Row]:
    """One row per case: what the reference world did and the verdicts."""
    cases = batch.cases
    n = len(cases)
    normals = np.array([surface_normal_W(c.tilt_deg) for c in cases])
    v_out_n = np.einsum("ij,ij->i", out.v_out_W, normals)
    landing = np.nan_to_num(out.t_end_s - out.t_touch_s, nan=0.0)
    ft_frac, ft_axis = _fit_S(world, out)
    arm = _arm(world, out)
    attached = np.zeros(n, bool)
    reason = np.empty(n, dtype=object)
    margin, t_rest, v_esc = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    for g in sorted(set(batch.gravity)):
        k = np.array([x == g for x in batch.gravity])
        grav = Gravity.of(gravity_config(world.cfg, g).controller.gravity)
        v = judge(
            out.contact[k],
            out.v_out_W[k],
            out.restitution[k],
            landing[k],
            np.array([c.friction for c, kk in zip(cases, k, strict=True) if kk]),
            np.array([c.tilt_deg for c, kk in zip(cases, k, strict=True) if kk]),
            grav,
            batch.rest_limit_s,
        )
        attached[k], reason[k], margin[k], t_rest[k] = (
            v.attached,
            v.reason,
            v.escape_margin,
            v.time_to_rest_s,
        )
        v_esc[k] = v.escape_velocity_m_s
    undecided = (out.kind == "window") & attached
    attached[undecided], reason[undecided] = False, "undecided"
    rows = []
    for i in range(n):
        all_feet = bool(out.feet_max[i] == world.n_feet)
        safe = bool(attached[i] and all_feet and not out.hull_contact[i])
        ft_ok = bool(ft_frac[i] <= 1.0)
        rows.append(
            {
                "kind": str(out.kind[i]),
                "t_touch_s": _f(out.t_touch_s[i]),
                "landing_s": _f(landing[i]),
                "v_in_n_m_s": _f(-out.v_in_W[i] @ normals[i]),
                "v_out_n_m_s": _f(v_out_n[i]),
                "v_out_m_s": _f(np.linalg.norm(out.v_out_W[i])),
                "restitution": _f(out.restitution[i]),
                "escape_velocity_m_s": _f(v_esc[i]),
                "escape_margin": _f(margin[i]),
                "time_to_rest_s": _f(t_rest[i]),
                "attached": bool(attached[i]),
                "reason": str(reason[i]),
                "feet_max": int(out.feet_max[i]),
                "all_feet": all_feet,
                "hull_contact": bool(out.hull_contact[i]),
                "safe": safe,
                "peak_force_N": _f(out.peak_force_N[i]),
                "peak_foot_force_N": _f(out.peak_foot_force_N[i]),
                "ft_fraction": _f(ft_frac[i]),
                "ft_axis": AXES_S[int(ft_axis[i])],
                "ft_ok": ft_ok,
                "arm_limits": arm[i],
                "emulable": ft_ok and not arm[i],
            }
        )
    return rows


def _f(x: Any) -> float | None:
    v = float(x)
    return v if math.isfinite(v) else None


def coarse_tasks(
    cfg: Config,
    cands: list[dict[str, Any]],
    ids: list[str],
    batch: int,
    rest_limit_s: float,
    threads: int = 1,
) -> list[dist.Task]:
    """Batches of up to ``batch`` candidates that share a reference world (posture, config
    keys), each rolled out on ``threads`` MuJoCo threads."""
    groups: dict[str, list[int]] = {}
    worlds: dict[str, Config] = {}
    for i, c in enumerate(cands):
        key = json.dumps([c["posture"], config_keys(c)], sort_keys=True, default=str)
        if key not in worlds:
            worlds[key] = world_config(cfg, c)
        groups.setdefault(key, []).append(i)
    tasks = []
    for key, idx in groups.items():
        wcfg = worlds[key]
        for s in range(0, len(idx), batch):
            part = idx[s : s + batch]
            job = CoarseBatch(
                wcfg,
                tuple(landing_case(wcfg, cands[i]) for i in part),
                tuple(str(cands[i]["gravity"]) for i in part),
                rest_limit_s,
                threads,
            )
            ids_part = tuple(ids[i] for i in part)
            tasks.append(dist.Task(coarse_batch, job, ids_part, tuple(cands[i] for i in part)))
    return tasks

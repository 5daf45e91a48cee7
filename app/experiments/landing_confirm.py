"""Confirmation of landing candidates in the full emulation.

The candidate runs on the simulated testbed (arm, F/T sensor, admittance control) with
the arm holding the robot at the candidate's attitude
(:class:`app.experiments.tilted_start.AttitudeStartRig`), beside the reference world
(:func:`app.experiments.runner.run_experiment`). How each world's landing ended is read
from the run's history (:func:`world_outcome`) and judged like the coarse stage, with the
emulation vs reference errors, so a lab knows which parts of the map its testbed shows.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.config import Config, validate
from app.errors import EmulatorError
from app.experiments import distributed as dist
from app.experiments.attachment import Gravity, judge
from app.experiments.landing_candidates import gravity_config, landing_case, world_config
from app.experiments.multi_sweep import summary_dict
from app.experiments.sweep import apply_value
from app.sim.landing_world import surface_normal_W

CONFIRM_FLIGHT_S = 0.25
"""Flight time before touch-down in a confirmation run [s]."""


@dataclass(frozen=True)
class ConfirmJob:
    cfg: Config
    cand: dict[str, Any]
    coarse: dict[str, Any]
    rest_limit_s: float


def emulation_config(cfg: Config, cand: dict[str, Any], coarse: dict[str, Any]) -> Config:
    """The full emulation of a candidate: its world, surface, gravity and velocity, a
    short flight, and time for the landing the reference world took plus 0.4 s."""
    case = landing_case(world_config(cfg, cand), cand)
    c = world_config(cfg, cand)
    c = gravity_config(c, cand["gravity"])
    c = apply_value(c, "surface.tilt_deg", case.tilt_deg)
    c = apply_value(c, "surface.friction", case.friction)
    v_n = case.approach_velocity_m_s
    if v_n <= 0:
        raise EmulatorError("a candidate that does not approach the surface is not run")
    height = max(0.005, v_n * CONFIRM_FLIGHT_S)
    duration = height / v_n + float(coarse.get("landing_s") or 0.5) + 0.4
    data = c.model_dump(mode="json")
    data["rig"] = "sim"
    data["loop"]["pacing"] = "free"
    ex = data["experiment"]
    ex |= {
        "name": f"find_landing_{cand['posture']}",
        "landing_velocity_m_s": 0.0,
        "initial_twist_W": [float(x) for x in case.twist_W()],
        "start_height_m": height,
        "duration_s": min(duration, 10.0),
        "reference": True,
        "pulse": None,
    }
    return validate(data)


def world_outcome(
    t_s: np.ndarray, truths: list[Any], body: Any, normal_W: np.ndarray, v_in_n: float
) -> dict[str, Any]:
    """How one world's landing ended, from its per-cycle truth: the emulated body's centre
    of mass velocity at the end (after the last contact), restitution against the approach
    speed, the time from first to last contact, most feet at once and the peak force."""
    from app.model.emulated import emulated_com_velocity

    if not truths:
        return {"contact": False}
    n = min(len(t_s), len(truths))
    t = np.asarray(t_s)[-n:]
    force = np.stack([b.foot_force_W for b in truths[-n:]])  # (n, feet, 3)
    on = np.linalg.norm(force, axis=-1) > 0.0
    touching = on.any(axis=1)
    last = truths[-1]
    v_end = emulated_com_velocity(body, last.vcom_W, last.twist_B_W[:3])
    if not touching.any():
        return {"contact": False, "v_out_W": v_end}
    first, final = np.flatnonzero(touching)[[0, -1]]
    return {
        "contact": True,
        "v_out_W": v_end,
        "restitution": float(v_end @ normal_W) / v_in_n,
        "landing_s": float(t[final] - t[first]),
        "still_touching": bool(touching[-1]),
        "feet_max": int(on.sum(axis=1).max()),
        "peak_force_N": float(np.linalg.norm(force.sum(axis=1), axis=-1).max()),
    }


def confirm_one(job: ConfirmJob) -> list[dist.Row]:
    """Worker: one candidate in the full emulation -> a row of errors and verdicts."""
    from app.experiments.runner import run_experiment
    from app.experiments.tilted_start import attitude_rig
    from app.model.emulated import emulated_body

    cfg = emulation_config(job.cfg, job.cand, job.coarse)
    case = landing_case(world_config(job.cfg, job.cand), job.cand)
    t0 = time.perf_counter()
    result = run_experiment(cfg, rig=attitude_rig(cfg, case.attitude_W_B()))
    summary = summary_dict(result.summary)
    faults = [f"{f.reason} at {f.t_s:.3f} s" for f in result.summary.safety.faults]
    grav = Gravity.of(cfg.controller.gravity)
    normal = surface_normal_W(case.tilt_deg)
    body = emulated_body(cfg)
    h = result.history
    row: dist.Row = {
        "wall_s": time.perf_counter() - t0,
        "fault": "; ".join(faults),
        "valid": result.summary.valid,
    }
    for tag, truths in (("emu", h.truth), ("ref", h.reference)):
        o = world_outcome(np.asarray(h.t_s), truths, body, normal, case.approach_velocity_m_s)
        v = judge(
            np.array([o["contact"]]),
            np.asarray(o.get("v_out_W", np.zeros(3)), dtype=float)[None, :],
            np.array([o.get("restitution", np.nan)]),
            np.array([o.get("landing_s", 0.0)]),
            np.array([case.friction]),
            np.array([case.tilt_deg]),
            grav,
            job.rest_limit_s,
        )
        fault = tag == "emu" and bool(faults)
        v_out = o.get("v_out_W")
        row |= {
            f"e_{tag}": o.get("restitution"),
            f"v_out_{tag}_m_s": None if v_out is None else float(np.linalg.norm(v_out)),
            f"peak_force_{tag}_N": o.get("peak_force_N"),
            f"feet_max_{tag}": o.get("feet_max"),
            f"still_touching_{tag}": o.get("still_touching"),
            f"attached_{tag}": bool(v.attached[0]) and not fault,
            f"reason_{tag}": "testbed fault" if fault else str(v.reason[0]),
        }
    fid = summary.get("fidelity") or {}
    row |= {
        "e_coarse": job.coarse.get("restitution"),
        "attached_coarse": job.coarse.get("attached"),
        "e_error": _diff(row["e_emu"], row["e_ref"]),
        "v_out_error_m_s": _diff(row["v_out_emu_m_s"], row["v_out_ref_m_s"]),
        "peak_force_error_pct": _pct(row["peak_force_emu_N"], row["peak_force_ref_N"]),
        "position_error_rms_m": fid.get("position_error_rms_m"),
        "velocity_error_rms_m_s": fid.get("velocity_error_rms_m_s"),
        "e_ref_minus_coarse": _diff(row["e_ref"], job.coarse.get("restitution")),
    }
    row["confirmed"] = bool(not faults and row["attached_emu"] == bool(job.coarse.get("attached")))
    return [row]


def _diff(a: Any, b: Any) -> float | None:
    return None if a is None or b is None else float(a) - float(b)


def _pct(a: Any, b: Any) -> float | None:
    return None if a is None or not b else 100.0 * (float(a) - float(b)) / float(b)

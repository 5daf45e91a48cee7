r"""``mgemu find-landing``: how should ASTRO approach and hold its limbs to stay on?

1. **Coarse search** (:mod:`.landing_coarse`): every candidate of the search space
   (approach velocity, attitude, posture, surface, gravity preset, any config key;
   :mod:`.landing_candidates`) lands in the reference world, many at once, in batches on
   the distributed engine (:mod:`.distributed`): attached or not, all feet, hull, peak
   force, and whether the testbed could emulate it.
2. **Confirmation** (:mod:`.landing_confirm`): the best candidate and the closest
   attached / not attached pairs at the boundary (:mod:`.landing_selection`) run in the
   full emulation, each with the emulation vs reference error.
3. **Outputs** (:mod:`.landing_report`): candidates.csv, safe_region.csv, map.png,
   result.json, report.html.

*Safe* = attached, all feet on the surface together during the landing, and the hull
never touching it. The *best strategy* is the safe candidate the testbed can emulate with
the largest margin to escape, 1 - |v_out| / v_escape (ties: lower peak force).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from app.config import Config
from app.cpu import usable_cpus
from app.errors import EmulatorError
from app.experiments import distributed as dist
from app.experiments.landing_candidates import LANDING_KEYS, candidate_id, candidate_of
from app.experiments.landing_coarse import coarse_tasks
from app.experiments.landing_confirm import ConfirmJob, confirm_one
from app.experiments.landing_selection import (
    best_index,
    boundary_causes,
    group_summary,
    select_confirmations,
)
from app.experiments.search_space import SearchSpace
from app.experiments.sweep import apply_value


@dataclass(frozen=True)
class Settings:
    rest_limit_s: float = 3600.0
    """Time limit to come to rest on the surface after touch-down [s]."""
    batch: int = 12
    """Candidates per coarse task."""
    confirm: int = 6
    """Confirmation runs in the full emulation (best + boundary cases)."""
    timeout_s: float | None = 600.0
    """Time limit of one task [s]."""


@dataclass
class FindLandingResult:
    experiment: str
    space: dict[str, Any]
    settings: dict[str, Any]
    engine: str
    n_candidates: int
    coarse_wall_s: float
    coarse_ran: int
    coarse_skipped: int
    coarse_failed: int
    best: dict[str, Any] | None
    confirmations: list[dict[str, Any]] = field(default_factory=list)
    groups: list[dict[str, Any]] = field(default_factory=list)
    boundary_causes: dict[str, int] = field(default_factory=dict)
    confirm_wall_s: float = 0.0
    coarse_cpu_s: float = 0.0
    """CPU time of the coarse candidates, summed over the workers [s]."""
    physics_steps: int = 0
    """Reference-world physics steps of the coarse stage."""
    coarse_load_avg: float = math.nan
    """The machine's 1-minute load average when the coarse stage ended (how many
    runnable processes shared its cores) [-]."""

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1, default=str)


def space_dict(space: SearchSpace) -> dict[str, Any]:
    return {
        "method": space.method,
        "samples": space.samples,
        "seed": space.seed,
        "axes": [
            {"key": a.key, "values": list(a.values)}
            if a.values
            else {"key": a.key, "lo": a.lo, "hi": a.hi, "n": a.n}
            for a in space.axes
        ],
        "fixed": space.fixed,
    }


def find_landing(
    cfg: Config,
    space: SearchSpace,
    out_dir: Path,
    settings: Settings = Settings(),
    engine: dist.Engine = "local",
    processes: int | None = None,
    address: str | None = None,
    progress: bool = True,
) -> FindLandingResult:
    """The coarse search, the confirmations and every output file in out_dir."""
    from app.experiments.landing_report import write_outputs

    for key in space.keys():
        if key not in LANDING_KEYS:
            apply_value(cfg, key, space.fixed.get(key, _first(space, key)))  # a bad key fails here
    points = space.points()
    cands = [candidate_of(cfg, p) for p in points]
    ids = [candidate_id(cfg, c, settings.rest_limit_s) for c in cands]
    if len(set(ids)) != len(ids):
        keep = dict(zip(ids, cands, strict=True))
        ids, cands = list(keep), list(keep.values())
    out_dir.mkdir(parents=True, exist_ok=True)
    inline = engine == "local" and processes == 1  # one process: MuJoCo threads instead
    threads = usable_cpus() if inline else 1
    tasks = coarse_tasks(cfg, cands, ids, settings.batch, settings.rest_limit_s, threads)
    coarse = dist.run_tasks(
        tasks,
        engine,
        processes,
        address,
        settings.timeout_s,
        out_dir / "candidates.csv",
        progress,
        desc="coarse (reference world)",
    )
    rows = coarse.rows
    load_avg = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    picks = select_confirmations(rows, space, settings.confirm)
    jobs = []
    for i, role in picks:
        cand = {k: rows[i][k] for k in cands[0]}
        jobs.append(
            dist.Task(
                confirm_one,
                ConfirmJob(cfg, cand, rows[i], settings.rest_limit_s),
                (rows[i]["id"],),
                (cand | {"role": role},),
            )
        )
    t0 = time.perf_counter()
    conf = dist.run_tasks(
        jobs,
        engine,
        processes,
        address,
        settings.timeout_s,
        out_dir / "confirmations.csv",
        progress,
        desc="confirm (full emulation)",
    )
    best = best_index(rows)
    result = FindLandingResult(
        experiment=cfg.experiment.name,
        space=space_dict(space),
        settings=asdict(settings),
        engine=engine,
        n_candidates=len(rows),
        coarse_wall_s=coarse.wall_s,
        coarse_ran=coarse.ran,
        coarse_skipped=coarse.skipped,
        coarse_failed=coarse.failed,
        best=rows[best] if best is not None else None,
        confirmations=conf.rows,
        groups=group_summary(rows, space),
        boundary_causes=boundary_causes(rows, space),
        confirm_wall_s=time.perf_counter() - t0,
        coarse_cpu_s=sum(float(r.get("cpu_s") or 0.0) for r in rows),
        physics_steps=sum(int(r.get("physics_steps") or 0) for r in rows),
        coarse_load_avg=load_avg,
    )
    write_outputs(result, rows, space, out_dir)
    return result


def _first(space: SearchSpace, key: str) -> Any:
    for a in space.axes:
        if a.key == key:
            return a.values[0] if a.values else a.lo
    raise EmulatorError(f"no axis {key!r}")


def summary_text(result: FindLandingResult, out_dir: Path) -> str:
    """What the command prints: the figures, the best strategy, the boundary, the runs."""
    wall = result.coarse_wall_s
    rate = result.coarse_ran / wall if wall > 0 else math.nan
    cores = result.coarse_cpu_s / wall if wall > 0 and not result.coarse_skipped else math.nan
    lines = [
        f"coarse stage: {result.n_candidates} candidates ({result.coarse_ran} run, "
        f"{result.coarse_skipped} already done, {result.coarse_failed} failed) in "
        f"{wall:.1f} s wall ({rate:.1f} candidates/s, {result.engine} engine); "
        f"{result.coarse_cpu_s:.1f} s CPU ({cores:.2f} CPU cores used, load average "
        f"{result.coarse_load_avg:.1f}) for {result.physics_steps} physics steps "
        f"({1e6 * result.coarse_cpu_s / max(result.physics_steps, 1):.0f} us per step)",
    ]
    b = result.best
    if b:
        lines.append(
            f"best strategy (largest escape margin, safe and emulable): posture {b['posture']}, "
            f"{b['gravity']}, approach {b['approach_velocity']:.3g} m/s, pitch "
            f"{b['pitch_deg']:.3g} deg, roll {b['roll_deg']:.3g} deg: rebound "
            f"{b['v_out_m_s']:.3g} m/s vs escape {b['escape_velocity_m_s']:.3g} m/s "
            f"(margin {b['escape_margin']:.0%}), at rest after {b['time_to_rest_s']:.0f} s"
        )
    else:
        lines.append("best strategy: none: no candidate is safe")
    causes = ", ".join(f"{k} ({v})" for k, v in result.boundary_causes.items()) or "-"
    lines.append(f"boundary decided by: {causes}")
    lines.append("per posture and gravity (safe / candidates, safe and emulable):")
    for g in result.groups:
        head = " ".join(str(g[k]) for k in ("gravity", "posture") if k in g)
        lines.append(
            f"  {head:24s} {g['safe']:4d} / {g['candidates']:<4d} {g['safe and emulable']:4d}"
            f"   unsafe: {g['unsafe because'] or '-'}"
        )
    lines.append(f"confirmation in the full emulation ({result.confirm_wall_s:.1f} s):")
    for c in result.confirmations:
        if c.get("status") != "ok":
            lines.append(f"  {c.get('role')}: failed: {c.get('error')}")
            continue
        lines.append(
            f"  {c['role']:22s} {c['posture']:7s} v={c['approach_velocity']:.3f} "
            f"pitch={c['pitch_deg']:6.2f}: attached coarse/ref/emu "
            f"{_yn(c['attached_coarse'])}/{_yn(c['attached_ref'])}/{_yn(c['attached_emu'])}, "
            f"e ref {_g(c['e_ref'])} emu {_g(c['e_emu'])} (error {_g(c['e_error'])}), "
            f"v_out error {_g(c['v_out_error_m_s'])} m/s"
            + (f", FAULT: {c['fault']}" if c.get("fault") else "")
        )
    lines.append(f"report: {out_dir / 'report.html'}")
    return "\n".join(lines)


def _yn(v: Any) -> str:
    return "yes" if v else "no"


def _g(v: Any) -> str:
    return "-" if v is None else f"{float(v):.3g}"

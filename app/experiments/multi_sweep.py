"""Sweeps over several config keys (grid or Latin hypercube) on the distributed engine.

Beside :func:`app.experiments.sweep.run_sweep` (one key, local pool): every point of a
:class:`~app.experiments.search_space.SearchSpace` is one task that sets the point's keys
(:func:`app.experiments.sweep.apply_value`, aliases included) and runs the experiment;
its summary becomes one flat CSV row (``emulation.restitution``, ``fidelity.…``), streamed
as it arrives, resumable, with failures recorded (:func:`app.experiments.distributed.run_tasks`).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec

from app.config import Config
from app.experiments import distributed as dist
from app.experiments.search_space import SearchSpace
from app.experiments.sweep import Runner, apply_value
from app.types.results import RunSummary, SweepRow, to_builtins


@dataclass(frozen=True)
class SweepJob:
    cfg: Config
    point: dict[str, Any]
    runner: Runner | None


def summary_dict(summary: Any) -> dict[str, Any]:
    """A run summary (a typed :class:`~app.types.results.RunSummary`, or a dict from a
    custom runner) as plain dicts."""
    return summary if isinstance(summary, dict) else to_builtins(summary)


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts -> one level with dotted keys (lists stay values)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out |= flatten(v, key + ".")
        else:
            out[key] = v
    return out


def unflatten(row: dict[str, Any]) -> dict[str, Any]:
    """Dotted keys -> nested dicts (the inverse of :func:`flatten`)."""
    out: dict[str, Any] = {}
    for k, v in row.items():
        node = out
        *parents, last = k.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = v
    return out


def _default_runner(cfg: Config) -> Any:
    from app.experiments.runner import run_summary

    return run_summary(cfg)


def sweep_point(job: SweepJob) -> list[dist.Row]:
    """Worker: the experiment at one point -> one flat row of its summary."""
    cfg = job.cfg
    for k, v in job.point.items():
        cfg = apply_value(cfg, k, v)
    summary = (job.runner or _default_runner)(cfg)
    return [flatten(summary_dict(summary))]


def point_id(cfg: Config, point: dict[str, Any]) -> str:
    text = json.dumps([cfg.model_dump(mode="json"), point], sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def run_space_sweep(
    cfg: Config,
    space: SearchSpace,
    runner: Runner | None = None,
    engine: dist.Engine = "local",
    processes: int | None = None,
    address: str | None = None,
    timeout_s: float | None = None,
    out_csv: Path | None = None,
    progress: Any = True,
) -> dist.RunReport:
    """One run per point of the space; rows {id, status, error, KEY..., summary...}."""
    points = space.points()
    for p in points[:1]:
        for k, v in p.items():
            apply_value(cfg, k, v)  # a bad key fails here, before any worker starts
    tasks = [
        dist.Task(sweep_point, SweepJob(cfg, p, runner), (point_id(cfg, p),), (p,)) for p in points
    ]
    return dist.run_tasks(tasks, engine, processes, address, timeout_s, out_csv, progress, "sweep")


def legacy_rows(rows: list[dist.Row], key: str) -> list[SweepRow]:
    """Flat rows of a one-key sweep as :class:`~app.types.results.SweepRow`, for
    :func:`app.experiments.sweep.sweep_table` and :func:`~app.experiments.sweep.plot_sweep`."""
    out = []
    for r in rows:
        summary = None
        if r.get("status") == "ok":
            nested = unflatten(
                {k: v for k, v in r.items() if k not in (key, "id", "status", "error")}
            )
            summary = msgspec.convert(nested, RunSummary)
        out.append(SweepRow(key=key, value=r.get(key), summary=summary, error=r.get("error")))
    return out


SPACE_COLUMNS = (
    ("e emu", "emulation.restitution"),
    ("e ref", "reference.restitution"),
    ("F_pk [N]", "emulation.peak_force"),
    ("p rms [m]", "fidelity.position_error_rms_m"),
)


def space_table(rows: list[dist.Row], keys: list[str]) -> str:
    """A fixed-width table: the keys, restitution emulation/reference, their error."""
    head = [k.split(".")[-1] for k in keys] + [h for h, _ in SPACE_COLUMNS]
    head += ["e err [%]", "valid"]
    lines = ["  ".join(f"{h:>12}" for h in head)]
    for r in rows:
        lead = "  ".join(f"{_short(r.get(k)):>12}" for k in keys)
        if r.get("status") != "ok":
            lines.append(f"{lead}  failed: {r.get('error')}")
            continue
        vals = [_num(r.get(c)) for _, c in SPACE_COLUMNS]
        e, ref = vals[0], vals[1]
        vals.append(100.0 * (e - ref) / ref if ref else math.nan)
        cells = "  ".join(f"{v:12.4g}" for v in vals)
        lines.append(f"{lead}  {cells}  {_validity(r):>12}")
    return "\n".join(lines)


def _validity(r: dist.Row) -> str:
    """'yes', 'fault' or 'no' from a flat row ('?' for a custom runner's row without it)."""
    if "valid" not in r:
        return "?"
    return "yes" if r["valid"] else "fault" if r.get("safety.faults") else "no"


def _num(v: Any) -> float:
    return math.nan if v is None or isinstance(v, (list, dict, str)) else float(v)


def _short(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def space_sweep_main(
    experiment: str,
    space: SearchSpace,
    overrides: list[str] | None = None,
    engine: dist.Engine = "local",
    processes: int | None = None,
    address: str | None = None,
    timeout_s: float | None = None,
    out_dir: Path | None = None,
    progress: bool = True,
) -> dist.RunReport:
    """``mgemu sweep --vary ...`` / ``--engine``: run, print the table; with out_dir write
    DIR/sweep.csv (streamed, resumable) and, for one numeric key, the sweep plot."""
    from app.config import load
    from app.experiments.sweep import plot_sweep

    cfg = load(experiment, overrides)
    out_csv = out_dir / "sweep.csv" if out_dir is not None else None
    report = run_space_sweep(
        cfg, space, None, engine, processes, address, timeout_s, out_csv, progress
    )
    keys = space.keys()
    print(space_table(report.rows, keys))
    print(
        f"{len(report.rows)} runs ({report.ran} now, {report.skipped} already done, "
        f"{report.failed} failed) in {report.wall_s:.1f} s on the {engine} engine"
    )
    if out_dir is not None and len(keys) == 1:
        rows = legacy_rows(report.rows, keys[0])
        if all(isinstance(r.value, (int, float)) for r in rows):
            png = out_dir / f"sweep_{keys[0].replace('.', '_')}.png"
            plot_sweep(rows, png, keys[0])
            print(png)
    if out_csv is not None:
        print(out_csv)
    return report

r"""Parameter sweeps: one experiment per value, in parallel worker processes.

``run_sweep`` sets one configuration key to each value, runs the experiment through a
runner (default :func:`app.experiments.runner.run_summary`, imported lazily in the
workers) and returns one row per value, in the order of ``values``. Workers use the
``spawn`` start method (no forked MuJoCo or thread state). Keys are dotted config paths
(``sensor.delay_s``) or one of :data:`ALIASES`; a scalar given for a 6-vector sets its
three translational entries.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from typing import Any

from app.config import Config, apply_override, validate
from app.errors import EmulatorError
from app.types.results import RunSummary, SweepRow, to_builtins

Runner = Callable[[Config], RunSummary]
Progress = Callable[[int, int], None]

ALIASES: dict[str, str] = {
    "delay_s": "sensor.delay_s",
    "command_latency_s": "controller.command_latency_s",
    "approach_velocity": "experiment.landing_velocity_m_s",
    "tilt_deg": "surface.tilt_deg",
    "mass_ratio": "controller.m",
}
"""Short sweep keys. ``mass_ratio``: virtual mass (controller.m) = ratio x the real payload
mass; the body emulated is that mass with ``controller.compensation.inertial``, that mass plus
the payload's without it (the table's ``M [kg]`` column)."""


def _payload_mass(cfg: Config) -> float:
    from app.model.astro import payload_properties

    return float(payload_properties(cfg.robot).mass_kg)


def apply_value(cfg: Config, key: str, value: Any) -> Config:
    """A copy of ``cfg`` with ``key`` set to ``value`` (validated; ConfigError if bad)."""
    path = ALIASES.get(key, key)
    data = cfg.model_dump(mode="json")
    node: Any = data
    for k in path.split("."):
        if not isinstance(node, dict) or k not in node:
            raise EmulatorError(f"sweep key {key!r}: no config field {path!r}")
        node = node[k]
    if key == "mass_ratio":
        value = float(value) * _payload_mass(cfg)
    if isinstance(node, list) and not isinstance(value, list):
        value = [float(value)] * 3 + list(node[3:])
    return validate(apply_override(data, path.split("."), value))


def _default_runner(cfg: Config) -> RunSummary:
    from app.experiments.runner import run_summary

    return run_summary(cfg)


Job = tuple[int, str, Any, Config, "Runner | None", tuple[str, Any] | None]
"""(index, key, value, base config, runner, (compare key, compare value) or None)."""


def _run_one(job: Job) -> tuple[int, SweepRow]:
    """Worker: one sweep point -> (index, row). Errors become the row's 'error'."""
    i, key, value, cfg, runner, compare = job
    ck, cv = compare if compare is not None else (None, None)
    try:
        summary = (runner or _default_runner)(apply_value(cfg, key, value))
    except EmulatorError as exc:
        return i, SweepRow(key, value, None, str(exc), ck, cv)
    return i, SweepRow(key, value, summary, None, ck, cv)


def _run_jobs(jobs: list[Job], processes: int | None, progress: Progress | None) -> list[SweepRow]:
    """Run the jobs on ``processes`` spawn workers (1: inline); rows in job order."""
    n_proc = max(1, min(processes or os.cpu_count() or 1, len(jobs)))
    rows: list[SweepRow | None] = [None] * len(jobs)
    done = 0
    if n_proc == 1:
        results: Any = map(_run_one, jobs)
        pool = None
    else:
        pool = mp.get_context("spawn").Pool(n_proc)
        results = pool.imap_unordered(_run_one, jobs)
    try:
        for i, row in results:
            rows[i] = row
            done += 1
            if progress is not None:
                progress(done, len(jobs))
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return [r for r in rows if r is not None]


def run_sweep(
    base_cfg: Config,
    key: str,
    values: Sequence[Any],
    runner: Runner | None = None,
    processes: int | None = None,
    progress: Progress | None = None,
) -> list[SweepRow]:
    """Run one experiment per value; one row per value with its summary or error.

    runner: picklable (module-level) callable Config -> RunSummary; default the engine's
    run_summary. processes: worker count (default every core; 1 runs in this process).
    progress: called as progress(done, total) after each finished point.
    """
    for v in values[:1]:
        apply_value(base_cfg, key, v)  # fail early on a bad key, in the caller's process
    jobs: list[Job] = [(i, key, v, base_cfg, runner, None) for i, v in enumerate(values)]
    return _run_jobs(jobs, processes, progress)


def run_compare(
    base_cfg: Config,
    key: str,
    values: Sequence[Any],
    compare_key: str,
    compare_values: Sequence[Any],
    runner: Runner | None = None,
    processes: int | None = None,
    progress: Progress | None = None,
) -> list[SweepRow]:
    """The sweep of ``key`` once per value of ``compare_key``, all points in one pool.

    Rows as :func:`run_sweep` with compare_key and compare_value set; ordered by compare
    value, then by swept value (e.g. delay compensation off, then on).
    """
    variants = [apply_value(base_cfg, compare_key, cv) for cv in compare_values]
    for v in values[:1]:
        apply_value(base_cfg, key, v)
    jobs: list[Job] = []
    for cv, cfg in zip(compare_values, variants, strict=True):
        label = (compare_key, cv)
        jobs += [(len(jobs) + i, key, v, cfg, runner, label) for i, v in enumerate(values)]
    return _run_jobs(jobs, processes, progress)


def _num(v: float | None) -> float:
    return math.nan if v is None else float(v)


COLUMNS: tuple[tuple[str, Callable[[RunSummary], float | None]], ...] = (
    ("M [kg]", lambda s: s.emulated_mass_kg),
    ("e emu", lambda s: s.emulation.restitution),
    ("e ref", lambda s: s.reference.restitution),
    ("v_in [m/s]", lambda s: s.emulation.approach_velocity),
    ("v_out [m/s]", lambda s: s.emulation.rebound_velocity),
    ("dt emu [s]", lambda s: s.emulation.contact_duration),
    ("dt ref [s]", lambda s: s.reference.contact_duration),
    ("F_pk [N]", lambda s: s.emulation.peak_force),
    ("p rms [m]", lambda s: s.fidelity.position_error_rms_m if s.fidelity else None),
    ("v rms [m/s]", lambda s: s.fidelity.velocity_error_rms_m_s if s.fidelity else None),
)
"""(header, value of a summary) of the sweep table; None shows as nan. ``M``: the emulated
body's mass, which ``mass_ratio`` (controller.m) sets only with inertial compensation;
without it the body is m plus the robot's own mass (:func:`app.model.emulated.emulated_body`)."""


def _restitutions(row: SweepRow) -> tuple[float, float]:
    """(e emulation, e reference) of a row [-]; NaN where it does not apply."""
    s = row.summary
    if s is None:
        return math.nan, math.nan
    return _num(s.emulation.restitution), _num(s.reference.restitution)


def _approach(row: SweepRow) -> float:
    return math.nan if row.summary is None else _num(row.summary.emulation.approach_velocity)


def restitution_error(row: SweepRow) -> tuple[float, float]:
    """(e_emu - e_ref [-], the same relative to e_ref [%]) of one sweep row."""
    e, r = _restitutions(row)
    return e - r, 100.0 * (e - r) / r if r else math.nan


def sweep_table(rows: list[SweepRow]) -> str:
    """A fixed-width text table of a sweep (restitution error = e emu - e ref)."""
    key = rows[0].key if rows else "value"
    ck = rows[0].compare_key if rows else None
    head = [key] + ([ck.split(".")[-1]] if ck else []) + [c[0] for c in COLUMNS]
    head += ["e err", "e err [%]", "valid"]
    lines = ["  ".join(f"{h:>12}" for h in head)]
    for r in rows:
        lead = f"{r.value!s:>12}  " + (f"{r.compare_value!s:>12}  " if ck else "")
        if r.error or r.summary is None:
            lines.append(f"{lead}error: {r.error}")
            continue
        s = r.summary
        vals = [_num(get(s)) for _, get in COLUMNS]
        vals += list(restitution_error(r))
        lines.append(lead + "  ".join(f"{v:12.4g}" for v in vals) + f"  {validity(s):>12}")
    return "\n".join(lines)


def validity(s: RunSummary) -> str:
    """'yes', 'fault' (the run faulted) or 'no' (a metric does not apply) for a table."""
    return "yes" if s.valid else "fault" if s.safety.faulted else "no"


def sweep_records(rows: list[SweepRow]) -> list[dict[str, Any]]:
    """The rows as the sweep's JSON file holds them: one flat object per point,
    {"key", "value", ["compare_key", "compare_value",] "error", **the run's summary}."""
    out = []
    for r in rows:
        rec: dict[str, Any] = {"key": r.key, "value": r.value}
        if r.compare_key is not None:
            rec |= {"compare_key": r.compare_key, "compare_value": r.compare_value}
        rec["error"] = r.error
        if r.summary is not None:
            rec |= to_builtins(r.summary)
        out.append(rec)
    return out


def _groups(rows: list[SweepRow]) -> dict[str, list[SweepRow]]:
    """Rows without an error, by compare value ("" when the sweep has no comparison)."""
    out: dict[str, list[SweepRow]] = {}
    for r in rows:
        if not r.error and r.summary is not None:
            cv = "" if r.compare_key is None else str(r.compare_value)
            out.setdefault(cv, []).append(r)
    return out


def plot_sweep(
    rows: list[SweepRow],
    out_png: str | os.PathLike[str],
    xlabel: str | None = None,
    bound: Callable[[float], float] | None = None,
) -> None:
    """Restitution (emulation, reference) and its error against the swept value.

    Compared sweeps (rows with "compare_value") draw one emulation line per value.
    bound: the paper's eq. (28) as printed, as a function of the swept value (its units
    are s/kg: dimensionally wrong, drawn beside the approach speed for comparison); drawn
    on a second axis with the approach velocities (tilt and velocity sweeps).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = _groups(rows)
    ck = (rows[0].compare_key or "") if rows else ""
    fig, (a0, a1) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    first = True
    for gi, (cv, ok) in enumerate(groups.items()):
        x = [float(r.value) for r in ok]
        tag = f" ({ck.split('.')[-1]}={cv})" if cv else ""
        a0.plot(
            x,
            [_restitutions(r)[0] for r in ok],
            "o-",
            color=f"C{gi}",
            label="emulation" + tag,
        )
        if first:
            e_ref = [_restitutions(r)[1] for r in ok]
            a0.plot(x, e_ref, "s--", color="k", label="reference (µg)")
        a1.plot(
            x, [restitution_error(r)[1] for r in ok], "o-", color=f"C{gi}", label="emulation" + tag
        )
        first = False
    a0.set_ylabel("restitution e [-]")
    a0.legend(loc="upper left", fontsize=8)
    a0.grid(alpha=0.3)
    a1.axhline(0.0, color="0.5", lw=0.8)
    for lim in (-2.0, 2.0):
        a1.axhline(lim, color="C3", lw=0.8, ls=":")
    a1.set_ylabel("e error (emu − ref) / ref [%]")
    a1.set_xlabel(xlabel or (rows[0].key if rows else "value"))
    a1.grid(alpha=0.3)
    a1.legend(loc="best", fontsize=8)
    ok_all = [r for g in groups.values() for r in g]
    if bound is not None and ok_all:
        xs = sorted({float(r.value) for r in ok_all})
        b = a0.twinx()
        yb = [bound(v) for v in xs]
        b.plot(
            xs,
            [y if math.isfinite(y) else math.nan for y in yb],
            "k:",
            label="eq. (28) as printed (s/kg)",
        )
        b.plot(
            [float(r.value) for r in ok_all],
            [_approach(r) for r in ok_all],
            "^",
            color="C2",
            label="approach velocity",
        )
        b.set_ylabel("velocity [m/s]")
        b.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)

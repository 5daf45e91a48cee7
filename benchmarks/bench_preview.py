"""Plan preview speed: the reference world (mujoco.rollout, one physics step per control
cycle while the robot is clear of the table) and the emulation (the simulated testbed and
the controller, stepped in Python), beside real time and the aims.

Previews a plan (default ``soft_landing``, 10 s) ``--repeat`` times per world and prints the
median wall and CPU time of each, the plan's duration (its real time) over that time, the
ratio to a same-run baseline (the reference world's steps taken one ``mj_step`` at a time
from Python, ReferenceWorld.step) and the aim of issue 13: a 10 s plan in <= 0.5 s in the
reference world, <= 2 s in emulation (scaled to the plan's duration), judged on CPU time
because this machine is shared. The reference world is built once per configuration and
kept (app.sim.landing_world.landing_world): its build is a row of its own, the previews
reuse it. The reference world is timed twice: in the world's own 0.5 ms steps throughout,
and as the preview runs it (app.sim.cycle_rollout: one 1 ms step per cycle clear of the
table; the share of such cycles is printed). The last row is what ``mgemu preview PLAN``
spends: both worlds one after the other, then the checks.

    python benchmarks/bench_preview.py --plan soft_landing
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from app.config import Config, load
from app.experiments.plans import load_plan
from app.experiments.preview import (
    plan_config,
    predict_emulation,
    predict_reference,
    preview_plan,
)
from app.model.emulated import emulated_body
from app.sim.landing_world import LandingWorld, landing_world
from app.sim.reference import ReferenceWorld
from app.types.plan import Plan

AIM_S_PER_10_S = {"reference": 0.5, "emulation": 2.0}
"""Issue 13's aims: preview time of a 10 s plan [s], per world."""


def _median_times(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Median wall and CPU time of ``repeat`` calls [s]."""
    walls, cpus = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus)


def _python_steps(cfg: Config, duration_s: float) -> None:
    """The baseline: the reference world stepped from Python for duration_s [s]."""
    body = emulated_body(cfg)
    ref = ReferenceWorld(cfg, body.extra_mass_kg, body.extra_inertia_diag)
    ref.reset(np.array([0.65, 0.0, 0.3]), np.array([1.0, 0, 0, 0]), np.zeros(6))
    ref.step(duration_s)


Row = tuple[Callable[[], object], str]


def _rows(plan: Plan, cfg: Config, emulation: bool) -> dict[str, Row]:
    """Label -> (what to time, the world whose aim applies, 'baseline', 'build', 'steps'
    or 'whole'); cfg: the configuration the plan is previewed in."""
    cfg_p = plan_config(plan, cfg)
    rows: dict[str, Row] = {
        "reference, mj_step loop in Python (baseline)": (
            lambda: _python_steps(cfg_p, plan.duration_s),
            "baseline",
        ),
        "reference world: build (once per config)": (lambda: LandingWorld(cfg_p), "build"),
        "reference world, its own steps throughout": (
            lambda: predict_reference(plan, cfg_p, coarse_steps=False),
            "steps",
        ),
        "reference world preview (mujoco.rollout)": (
            lambda: predict_reference(plan, cfg_p),
            "reference",
        ),
    }
    if emulation:
        rows["emulation preview (testbed + controller)"] = (
            lambda: predict_emulation(plan, cfg_p),
            "emulation",
        )
        rows["mgemu preview: both worlds and the checks"] = (
            lambda: preview_plan(plan, cfg),
            "whole",
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plan", default="soft_landing", help="plan name or YAML file")
    ap.add_argument("--repeat", type=int, default=3, help="runs per row (the median is printed)")
    ap.add_argument("--no-emulation", action="store_true", help="time the reference world only")
    args = ap.parse_args()
    cfg = load()
    plan = load_plan(args.plan, cfg)
    cfg_p = plan_config(plan, cfg)
    real = plan.duration_s
    landing_world(cfg_p)  # the previews reuse the kept world, as the console's do
    one_step = predict_reference(plan, cfg_p).one_step_cycles
    assert one_step is not None
    print(
        f"plan {plan.name}: {real:g} s of plan time (its real time); median of {args.repeat} "
        f"runs; aims on CPU time; reference world: {100 * one_step.mean():.0f} % of the "
        "cycles in one physics step"
    )
    base = None
    for label, (fn, world) in _rows(plan, cfg, not args.no_emulation).items():
        wall, cpu = _median_times(fn, args.repeat)
        base = base or cpu
        line = f"  {label:45s} wall {wall:6.3f} s  cpu {cpu:6.3f} s  {cpu / base:5.2f}x baseline"
        if world != "build":
            line += f"  {real / cpu:6.1f}x real time"
        if world in AIM_S_PER_10_S:
            limit = AIM_S_PER_10_S[world] * real / 10.0
            line += f"  aim <= {limit:g} s: {'met' if cpu <= limit else 'MISSED'}"
        print(line)


if __name__ == "__main__":
    main()

"""Plan preview speed: the reference world (one mujoco.rollout) and the emulation (the
simulated testbed and the controller, stepped in Python), beside real time.

Previews a plan (default ``soft_landing``, 10 s) and prints, for each world, wall and CPU
time and the ratio to real time (the plan's duration), plus a same-run baseline: the same
reference-world steps taken one ``mj_step`` at a time from Python (ReferenceWorld.step).
The aim (issue 13): a 10 s plan in <= 0.5 s (reference) and <= 2 s (emulation). CPU time
is printed beside wall time because this machine is shared.

    python benchmarks/bench_preview.py --plan soft_landing
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from app.config import load
from app.experiments.plans import load_plan
from app.experiments.preview import plan_config, predict_emulation, predict_reference
from app.model.emulated import emulated_body
from app.sim.reference import ReferenceWorld


def _timed(fn, *args) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    w0, c0 = time.perf_counter(), time.process_time()
    fn(*args)
    return time.perf_counter() - w0, time.process_time() - c0


def _python_steps(cfg, duration_s: float) -> None:  # type: ignore[no-untyped-def]
    body = emulated_body(cfg)
    ref = ReferenceWorld(cfg, body.extra_mass_kg, body.extra_inertia_diag)
    ref.reset(np.array([0.65, 0.0, 0.3]), np.array([1.0, 0, 0, 0]), np.zeros(6))
    ref.step(duration_s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plan", default="soft_landing", help="plan name or YAML file")
    ap.add_argument("--repeat", type=int, default=3, help="runs per world (best is printed)")
    ap.add_argument("--no-emulation", action="store_true")
    args = ap.parse_args()
    cfg = load()
    plan = load_plan(args.plan, cfg)
    cfg_p = plan_config(plan, cfg)
    real = plan.duration_s
    rows = {
        "reference, python mj_step loop (baseline)": _python_steps,
        "reference, mujoco.rollout (preview)": predict_reference,
    }
    if not args.no_emulation:
        rows["emulation, testbed + controller"] = predict_emulation
    print(f"plan {plan.name}: {real:g} s of plan time (real time); best of {args.repeat}")
    base = None
    for label, fn in rows.items():
        arg = real if fn is _python_steps else plan
        times = [_timed(fn, cfg_p, arg) if fn is _python_steps else _timed(fn, arg, cfg_p)
                 for _ in range(args.repeat)]  # fmt: skip
        wall, cpu = min(times)
        base = base or wall
        print(
            f"  {label:42s} wall {wall:7.3f} s  cpu {cpu:7.3f} s  "
            f"{real / wall:6.1f}x real time  {base / wall:5.2f}x baseline"
        )


if __name__ == "__main__":
    main()

"""Batched landings: mujoco.rollout in the landing world vs stepping ReferenceWorld in Python.

Lands ``--cases`` level and pitched ASTRO landings (0.05-0.25 m/s, pitch 0-15 deg) on
Itokawa five ways: :func:`app.sim.rollout.roll_landings` with one and with two MuJoCo
threads (flights clear of the table in 1 ms steps), with two threads in the world's own
0.5 ms steps throughout, then two baselines for the simulated time each case took:
stepping :class:`app.sim.reference.ReferenceWorld` one ``mj_step`` at a time, and a bare
``mujoco.rollout`` of the same model (one call per case, no read-out, no decisions: the
floor roll_landings' segmenting and tracking add to). Prints wall and CPU time per
simulated world step (0.5 ms: a 1 ms step counts as two) and the ratios to both baselines
from this same run.

    python benchmarks/bench_landing_rollout.py --cases 24
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from mujoco import rollout

from app.config import load
from app.maths.rotations import matrix_to_quat
from app.sim.landing_world import LandingCase, LandingWorld
from app.sim.reference import ReferenceWorld
from app.sim.rollout import roll_landings


def _cases(n: int) -> list[LandingCase]:
    rng = np.random.default_rng(0)
    return [
        LandingCase(float(v), 0.0, 0.0, float(p), 0.0, 0.0, 0.6, 8.7e-5)
        for v, p in zip(rng.uniform(0.05, 0.25, n), rng.uniform(0.0, 15.0, n), strict=True)
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=24)
    args = ap.parse_args()
    cfg = load("astro_landing", ["controller.gravity.preset=itokawa"])
    world = LandingWorld(cfg)
    cases = _cases(args.cases)
    h = world.model.opt.timestep
    results = {}
    for threads, coarse in ((1, True), (2, True), (2, False)):
        w0, c0 = time.perf_counter(), time.process_time()
        out = roll_landings(world, cases, threads=threads, window_s=8.0, coarse_steps=coarse)
        name = f"rollout, {threads} thread(s){'' if coarse else ', world steps'}"
        results[name] = (
            time.perf_counter() - w0,
            time.process_time() - c0,
            int(np.round(out.t_rolled_s / h).sum()),
        )
    steps = np.round(out.t_rolled_s / h).astype(int)  # the world's steps of the last run
    body = world.body
    ref = ReferenceWorld(cfg, body.extra_mass_kg, body.extra_inertia_diag)
    w0, c0 = time.perf_counter(), time.process_time()
    for case, n in zip(cases, steps, strict=True):
        p, rot = world.start_pose(case)
        ref.reset(p, matrix_to_quat(rot), case.twist_W())
        ref.step(int(n) * h)
    base = (time.perf_counter() - w0, time.process_time() - c0, int(steps.sum()))
    bare = _bare_rollout(world, cases, steps)
    print(f"{args.cases} landings, {base[2]} world steps simulated each way")
    head = f"{'':32s}{'wall us/step':>14s}{'cpu us/step':>14s}"
    print(f"{head}{'vs step':>10s}{'vs bare':>10s}   (wall ratios: > 1 is faster)")
    rows = {"ReferenceWorld.step (baseline)": base, "bare mujoco.rollout (floor)": bare}
    for name, (wall, cpu, n) in (rows | results).items():
        print(
            f"{name:32s}{1e6 * wall / n:14.1f}{1e6 * cpu / n:14.1f}"
            f"{base[0] / wall:10.2f}{bare[0] / wall:10.2f}"
        )


def _bare_rollout(
    world: LandingWorld, cases: list[LandingCase], steps: np.ndarray
) -> tuple[float, float, int]:
    """(wall [s], CPU [s], steps): each case's start state rolled out for its steps by
    one mujoco.rollout call, one thread, preallocated outputs."""
    models = [world.variant(c.tilt_deg, c.friction, c.gravity_m_s2) for c in cases]
    states = [world.initial_state(c) for c in cases]
    data = mujoco.MjData(world.model)
    nstate = states[0].size
    w0, c0 = time.perf_counter(), time.process_time()
    with rollout.Rollout(nthread=0) as pool:
        for m, s0, n in zip(models, states, steps, strict=True):
            st = np.empty((1, int(n), nstate))
            se = np.empty((1, int(n), world.model.nsensordata))
            pool.rollout([m], [data], s0[None], nstep=int(n), state=st, sensordata=se)
    return time.perf_counter() - w0, time.process_time() - c0, int(steps.sum())


if __name__ == "__main__":
    main()

r"""Preview a teleoperation plan before it runs: predict it, then go or no-go (issue 13).

Two predictions, neither touching a running rig (each in a world of its own):

- **reference**: the robot truly free-floating in the asteroid's gravity (the landing
  finder's reference world, :class:`app.sim.landing_world.LandingWorld`, built once per
  configuration and kept: :func:`app.sim.landing_world.landing_world`), the plan's limb
  targets as open-loop servo controls, rolled out at C speed in one physics step per
  control cycle while the robot is clear of the table (:mod:`app.sim.cycle_rollout`);
- **emulation**: the simulated testbed (PA10 + F/T sensor + admittance controller, a fresh
  :class:`app.sim.testbed.SimRig` whatever ``cfg.rig`` says) stepped free-running, the
  targets applied each control cycle.

Limb targets change once per control cycle in both (zero-order hold). Every check has its
value, limit, unit and a reason (:func:`app.experiments.preview_checks.world_checks`); the
verdict is 'go' when all pass.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from app.config import Config, with_values
from app.control.plan_schedule import limb_target_series
from app.control.safety import SafetyState
from app.engine.session import Session
from app.experiments.preview_checks import WorldRun, events_of, metrics_of, world_checks
from app.maths.rotations import matrix_to_quat, rot_x, rot_y, rot_z
from app.model.astro import rest_posture_rad
from app.model.emulated import emulated_com_velocity
from app.model.start_pose import default_start
from app.sim.cycle_rollout import cycle_models, roll_cycles
from app.sim.landing_world import LandingWorld, landing_world, start_position_W
from app.sim.testbed import SimRig
from app.sim.truth import TruthTape
from app.types.plan import Plan
from app.types.preview import Check, PreviewResult, Trajectory, Verdict, WorldPrediction
from app.types.telemetry import BodyTruth

TRAJECTORY_DT_S = 0.01
"""Sample period of the predicted trajectories in a result [s] (the checks use every cycle)."""


def plan_config(plan: Plan, cfg: Config) -> Config:
    """The configuration a plan runs in: its asteroid's gravity, its horizon, its approach
    (start clearance, initial twist), its delay compensation (when it names one),
    free-running, on the simulated testbed."""
    a = plan.approach
    own = {} if plan.delay_compensation is None else {
        "controller.delay_compensation.mode": plan.delay_compensation
    }  # fmt: skip
    return with_values(
        cfg,
        {
            **own,
            "rig": "sim",
            "loop.pacing": "free",
            "controller.gravity.preset": plan.asteroid,
            "experiment.duration_s": plan.duration_s,
            "experiment.start_height_m": a.clearance_m,
            "experiment.landing_velocity_m_s": 0.0,
            "experiment.initial_twist_W": [*a.velocity_m_s, *a.angular_velocity_rad_s],
            "experiment.pulse": None,
            "experiment.reference": False,
        },
    )


def rest_targets_rad(cfg: Config) -> np.ndarray:
    """The rest posture of every limb joint (3 n_limbs,) [rad]."""
    return rest_posture_rad(cfg.robot)


def attitude_W_B(plan: Plan) -> np.ndarray:
    """R_W_B of the approach: roll, pitch, yaw about W's fixed x, y, z -> (3, 3)."""
    r, p, y = np.radians(plan.approach.attitude_rpy_deg)
    return rot_z(y) @ rot_y(p) @ rot_x(r)


# --------------------------------------------------------------------------- reference


class ReferenceInputs(NamedTuple):
    """What the reference world rolls out for a plan."""

    world: LandingWorld
    state0: np.ndarray
    """Full physics state at plan time 0 (app.sim.landing_world.STATE_SPEC)."""
    ctrl: np.ndarray
    """(n, nu) the world's controls, one row per control cycle."""
    targets_rad: np.ndarray
    """(n, 3 n_limbs) the limb servo targets of each cycle [rad]."""
    t_s: np.ndarray
    """(n,) plan time at the start of each cycle [s]."""


def reference_inputs(plan: Plan, cfg: Config) -> ReferenceInputs:
    """The plan's start state and per-cycle controls in the reference world (built once per
    configuration and kept)."""
    world = landing_world(cfg)
    m, ids = world.model, world.placer.ids
    rot = attitude_W_B(plan)
    p0 = start_position_W(cfg, rot, cfg.surface.tilt_deg, plan.approach.clearance_m)
    twist = np.r_[plan.approach.velocity_m_s, plan.approach.angular_velocity_rad_s]
    state0 = world.state_at(p0, matrix_to_quat(rot), twist)
    t_cycles = np.arange(int(round(plan.duration_s / cfg.loop.dt))) * cfg.loop.dt
    targets = limb_target_series(plan, t_cycles, rest_targets_rad(cfg))
    ctrl = np.zeros((len(t_cycles), m.nu))
    ctrl[:, ids.limb_servos] = ids.limb_controls(m, targets)
    return ReferenceInputs(world, state0, ctrl, targets, t_cycles)


def predict_reference(plan: Plan, cfg: Config, *, coarse_steps: bool = True) -> WorldRun:
    """The plan in the free-floating reference world, sampled every control cycle: in one
    physics step per cycle while the robot is clear of the table, in the world's own steps
    near and on it (app.sim.cycle_rollout; coarse_steps=False: the world's steps
    throughout)."""
    world, state0, ctrl, targets, t_cycles = reference_inputs(plan, cfg)
    m, dt = world.model, cfg.loop.dt
    models = cycle_models(world, cfg.loop.physics_substeps)
    rolled = roll_cycles(models, state0, ctrl, coarse_steps=coarse_steps)
    st, se = rolled.states, rolled.sensors
    vals = world.read(st, se)
    nq = m.nq
    free_q, free_v = 1 + int(m.jnt_qposadr[m.joint("astro_free").id]), 1 + nq
    ids = world.placer.ids
    return WorldRun(
        world="reference",
        t_s=t_cycles + dt,
        p_B_W=st[:, free_q : free_q + 3],
        quat_W_B=st[:, free_q + 3 : free_q + 7],
        v_B_W=st[:, free_v : free_v + 3],
        w_B_W=vals["w_W"],
        q_limbs_rad=st[:, 1 + ids.limb_qpos],
        qd_limbs_rad_s=st[:, 1 + nq + ids.limb_dofs],
        targets_rad=targets,
        vcom_W=vals["vcom_W"],
        contact_force_W=vals["foot_force_W"].sum(axis=1) + vals["hull_force_W"],
        in_contact=(np.linalg.norm(vals["foot_force_W"], axis=-1) > 0).any(axis=-1)
        | (np.linalg.norm(vals["hull_force_W"], axis=-1) > 0),
        wrench_S=vals["wrench_S"],
        one_step_cycles=rolled.coarse,
    )


# --------------------------------------------------------------------------- emulation


def sagged_clearance_m(rig: SimRig, cfg: Config) -> float:
    """Gap between the lowest foot and the table top along its normal once the testbed has
    placed B at the configured start and the limbs hang in its 1 g [m] (the start height is
    measured on the rest posture; the limbs sag below it by the gravity their servos leave
    them, app.model.limb_gravity: micrometres with the compensation, millimetres without)."""
    rig.reset(default_start(cfg))
    normal = rot_y(np.radians(cfg.surface.tilt_deg))[:, 2]
    s = cfg.surface
    top = np.array([s.center_m[0], s.center_m[1], s.height_m])
    feet = rig.truth().p_feet_W
    return float(((feet - top) @ normal).min() - cfg.robot.limbs.foot_radius_m)


def emulation_config(plan: Plan, cfg: Config) -> Config:
    """The plan's config with the start height corrected for the limbs' sag, so the
    feet start at the plan's clearance (resting: touching, unloaded, when the sensor is
    tared) on the testbed as in the reference world."""
    if cfg.robot.payload != "astro":
        return cfg
    sag = plan.approach.clearance_m - sagged_clearance_m(SimRig(cfg), cfg)
    return with_values(cfg, {"experiment.start_height_m": plan.approach.clearance_m + sag})


def cycle_targets(plan: Plan, session: Session, rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plan's limb targets at every control cycle of a session, (n, 3 n_limbs) [rad]
    (rest before plan time 0), and (n,) whether cycle i must apply them: the first cycle at
    plan time >= 0 and every cycle whose targets differ from the previous one's (the servos
    and the controller hold a target until changed). One vectorized evaluation at the
    session's own cycle times, t_begin + i dt (:meth:`Session.step`)."""
    sch = session.schedule
    n = int(np.ceil((sch.duration_s - sch.t_begin) / session.dt)) + 2
    t = sch.t_begin + np.arange(n) * session.dt
    targets = limb_target_series(plan, np.maximum(t, 0.0), rest)
    on = t >= 0.0
    changed = on.copy()
    changed[1:] &= ~on[:-1] | (targets[1:] != targets[:-1]).any(axis=1)
    return targets, changed


class EmulatedCycles(NamedTuple):
    """What an emulation gives at the end of each of its n cycles from plan time 0."""

    t_s: np.ndarray
    """(n,) cycle start times [s] (the state is the one dt later)."""
    truth: BodyTruth
    """The robot's ground truth, (n, ...) arrays."""
    qd_limbs_rad_s: np.ndarray
    """(n, 3 n_limbs) limb joint velocities [rad/s]."""
    q_arm_rad: np.ndarray
    """(n, 7) true arm joint angles [rad]."""
    wrench_S: np.ndarray
    """(n, 6) raw F/T readings [N, N m]."""


def predict_emulation(plan: Plan, cfg: Config) -> WorldRun:
    """The plan on a fresh simulated testbed with the emulation controller, free-running;
    the testbed's state taped at the end of every cycle from plan time 0, its ground truth
    derived after the run (:class:`app.sim.truth.TruthTape`)."""
    cfg = emulation_config(plan, cfg)
    rig = SimRig(cfg)
    session = Session(cfg, rig=rig, keep_history=False, truth_every_cycle=False)
    rest = rest_targets_rad(cfg)
    targets, changed = cycle_targets(plan, session, rest)
    tape = TruthTape(rig.model, rig.ids, len(targets))
    t_s, wrench_S = np.zeros(len(targets)), np.zeros((len(targets), 6))
    sup, data, apply_at = session.controller.safety, rig.data, changed.tolist()
    try:
        session.start()
        while not session.done:
            c = session.cycle
            if apply_at[c]:
                q = targets[c]
                rig.set_limb_targets(q)
                session.controller.set_limb_posture(q)
            t, raw_S = session.step_unrecorded()
            if t >= 0.0:
                t_s[tape.n], wrench_S[tape.n] = t, raw_S
                tape.record(data)
            if sup.state is SafetyState.FAULT:
                break
    finally:
        session.finish()
        rig.close()
    fault = sup.reason if sup.state is SafetyState.FAULT else None
    n = tape.n
    cycles = EmulatedCycles(
        t_s=t_s[:n],
        truth=tape.truth(),
        qd_limbs_rad_s=tape.qvel[:n, rig.ids.limb_dofs],
        q_arm_rad=tape.qpos[:n, rig.arm_qpos],
        wrench_S=wrench_S[:n],
    )
    return _emulation_run(plan, cfg, session, cycles, rest, fault)


def _emulation_run(
    plan: Plan,
    cfg: Config,
    session: Session,
    cycles: EmulatedCycles,
    rest: np.ndarray,
    fault: str | None,
) -> WorldRun:
    """The WorldRun of an emulation's cycles (the preview's tape, or an execution's
    records: app.experiments.execute)."""
    dt = cfg.loop.dt
    t = cycles.t_s + dt  # the state at the end of the cycle
    truth, q_arm = cycles.truth, cycles.q_arm_rad
    twist, feet = truth.twist_B_W, truth.foot_force_W
    flange = np.array(
        [session.controller.kin.fk(q).p for q in q_arm[:: max(1, int(0.01 / dt))]]
    ).reshape(-1, 3)
    return WorldRun(
        world="emulation",
        t_s=t,
        p_B_W=truth.p_B_W,
        quat_W_B=truth.quat_W_B,
        v_B_W=twist[:, :3],
        w_B_W=twist[:, 3:],
        q_limbs_rad=truth.q_limbs_rad,
        qd_limbs_rad_s=cycles.qd_limbs_rad_s,
        targets_rad=limb_target_series(plan, t - dt, rest),
        vcom_W=emulated_com_velocity(session.body, truth.vcom_W, twist[:, :3]),
        contact_force_W=feet.sum(axis=1),
        in_contact=(np.linalg.norm(feet, axis=-1) > 0).any(axis=-1),
        wrench_S=cycles.wrench_S,
        q_arm_rad=q_arm,
        p_flange_W=flange,
        fault=fault,
    )


# --------------------------------------------------------------------------- result


def trajectory_of(run: WorldRun) -> Trajectory:
    """The run sampled every TRAJECTORY_DT_S."""
    dt = float(run.t_s[1] - run.t_s[0]) if len(run.t_s) > 1 else TRAJECTORY_DT_S
    k = slice(None, None, max(1, int(round(TRAJECTORY_DT_S / dt))))
    return Trajectory(
        t_s=run.t_s[k].tolist(),
        p_B_W=run.p_B_W[k].tolist(),
        quat_W_B=run.quat_W_B[k].tolist(),
        v_B_W=run.v_B_W[k].tolist(),
        w_B_W=run.w_B_W[k].tolist(),
        q_limbs_rad=run.q_limbs_rad[k].tolist(),
    )


def _prediction(run: WorldRun, plan: Plan, wall_s: float) -> WorldPrediction:
    events = events_of(run)
    return WorldPrediction(
        world=run.world,
        trajectory=trajectory_of(run),
        events=events,
        metrics=metrics_of(run, plan, events),
        wall_s=wall_s,
    )


def preview_plan(plan: Plan, cfg: Config, *, emulation: bool = True) -> PreviewResult:
    """Predict the plan in the reference world and (``emulation``) on the simulated testbed;
    check every prediction; 'go' when every check passes."""
    cfg_p = plan_config(plan, cfg)
    predicted: dict[str, WorldPrediction] = {}
    checks: list[Check] = []
    worlds = [predict_reference] + ([predict_emulation] if emulation else [])
    for predict in worlds:
        t0 = time.perf_counter()
        run = predict(plan, cfg_p)
        wall = time.perf_counter() - t0
        pred = _prediction(run, plan, wall)
        predicted[run.world] = pred
        checks += world_checks(run, plan, cfg_p, pred.events)
    verdict: Verdict = "go" if all(c.passed for c in checks) else "no-go"
    return PreviewResult(
        plan=plan.name,
        verdict=verdict,
        checks=checks,
        predicted=predicted,
        duration_s=plan.duration_s,
    )


def format_preview(result: PreviewResult) -> str:
    """The verdict as a checklist with units, then each world's events and wall time."""
    lines = [f"plan {result.plan}: {result.verdict.upper()} ({result.duration_s:g} s previewed)"]
    for c in result.checks:
        mark = "ok  " if c.passed else "FAIL"
        value = "n/a" if c.value is None else f"{c.value:.4g}"
        limit = "" if c.limit is None else f" (limit {c.limit:.4g} {c.unit})"
        lines.append(f"  [{mark}] {c.world:9s} {c.name}: {value} {c.unit}{limit}: {c.reason}")
    for name, w in result.predicted.items():
        ev = w.events
        td = "none" if ev.touchdown_s is None else f"{ev.touchdown_s:.3f} s"
        lo = "none" if ev.liftoff_s is None else f"{ev.liftoff_s:.3f} s"
        lines.append(
            f"  {name}: touchdown {td}, lift-off {lo}, predicted in {w.wall_s:.2f} s "
            f"({result.duration_s / w.wall_s:.1f}x real time)"
        )
    return "\n".join(lines)

r"""The go/no-go checks of a plan preview, on one world's predicted run (issue 13).

Every check gives its value, limit, unit and a reason. The escape and target-area checks
extrapolate a robot still in flight at the horizon ballistically in the asteroid's uniform
surface gravity g: it comes back to the height of its first contact after the positive root
t of :math:`z + v_z t - g t^2 / 2 = z_c`, at :math:`x + v_x t, y + v_y t` (a flat,
non-rotating asteroid; its own escape velocity is the real limit of a departure).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.config import ESCAPE_VELOCITY_M_S, Config
from app.control.safety import SafetyLimits
from app.types.plan import Plan
from app.types.preview import Check, Events

JOINT_LIMIT_TOL_DEG = 1.0
"""How far past a limb joint limit the soft joint-limit constraint may be pushed before the
check fails [deg] (MuJoCo's limits are stiff springs, not walls)."""
JOINTS = ("yaw", "pitch", "knee")


@dataclass(frozen=True)
class WorldRun:
    """One world's predicted run, one row per control cycle (state at the cycle's end)."""

    world: str
    t_s: np.ndarray
    """(n,) plan time [s]."""
    p_B_W: np.ndarray
    quat_W_B: np.ndarray
    v_B_W: np.ndarray
    w_B_W: np.ndarray
    q_limbs_rad: np.ndarray
    """(n, 3 n_limbs) [rad]"""
    qd_limbs_rad_s: np.ndarray
    targets_rad: np.ndarray
    """(n, 3 n_limbs) the servo targets during the cycle [rad]."""
    vcom_W: np.ndarray
    """(n, 3) velocity of the emulated body's centre of mass [m/s]."""
    contact_force_W: np.ndarray
    """(n, 3) total table force on the robot [N]."""
    in_contact: np.ndarray
    """(n,) any foot or the hull touches the table."""
    wrench_S: np.ndarray
    """(n, 6) the F/T sensor's raw reading (reference: what it would carry) [N, N m]."""
    q_arm_rad: np.ndarray | None = None
    """(n, 7) emulation only."""
    p_flange_W: np.ndarray | None = None
    """(k, 3) emulation only, every 10 ms."""
    fault: str | None = None
    """Emulation: the safety supervisor's fault, None when it never stopped the run."""
    one_step_cycles: np.ndarray | None = None
    """(n,) bool, reference only: the cycle was one physics step, the robot clear of the
    table (app.sim.cycle_rollout)."""


def events_of(run: WorldRun) -> Events:
    """First contact, and the last lift-off when the robot is in flight at the end."""
    c = run.in_contact
    if not c.any():
        return Events(None, None)
    first = int(np.argmax(c))
    touchdown = 0.0 if first == 0 else float(run.t_s[first])
    liftoff = None
    if not c[-1]:
        last = len(c) - 1 - int(np.argmax(c[::-1]))
        liftoff = float(run.t_s[last])
    return Events(touchdown, liftoff)


def _tilt_deg(quat: np.ndarray) -> np.ndarray:
    """Angle between z_B now and at the start [deg] -> (n,)."""
    w, x, y, z = quat.T
    zb = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)
    return np.degrees(np.arccos(np.clip(zb @ zb[0], -1.0, 1.0)))


def _return_time_s(dz_m: float, vz_m_s: float, g: float) -> float | None:
    """Time to come down by dz_m (>0 above) starting at vz_m_s in gravity g; None: never."""
    if g <= 0.0:
        return None if vz_m_s >= 0.0 or dz_m < 0 else dz_m / -vz_m_s
    disc = vz_m_s**2 + 2.0 * g * dz_m
    return None if disc < 0 else (vz_m_s + math.sqrt(disc)) / g


def landing_drift_m(run: WorldRun, events: Events, g: float) -> tuple[float | None, str]:
    """Horizontal distance of B from its start where it rests or lands next [m], and how
    it was found; None when it never comes back."""
    p0 = run.p_B_W[0]
    if run.in_contact[-1] or events.touchdown_s is None:
        how = "at the end, on the table" if run.in_contact[-1] else "at the end, never touched"
        return float(np.linalg.norm(run.p_B_W[-1, :2] - p0[:2])), how
    k = int(np.argmax(run.in_contact))
    t = _return_time_s(float(run.p_B_W[-1, 2] - run.p_B_W[k, 2]), float(run.vcom_W[-1, 2]), g)
    if t is None:
        return None, "in flight at the end, never comes back"
    p = run.p_B_W[-1, :2] + run.vcom_W[-1, :2] * t
    return float(np.linalg.norm(p - p0[:2])), f"lands {t:.0f} s after the horizon"


def metrics_of(run: WorldRun, plan: Plan, events: Events) -> dict[str, float | None]:
    """Summary numbers (units in the keys)."""
    speed = np.linalg.norm(run.vcom_W, axis=-1)
    force = np.linalg.norm(run.contact_force_W, axis=-1)
    return {
        "touchdown_s": events.touchdown_s,
        "liftoff_s": events.liftoff_s,
        "max_com_speed_m_s": float(speed.max()),
        "end_com_speed_m_s": float(speed[-1]),
        "end_com_vz_m_s": float(run.vcom_W[-1, 2]),
        "peak_contact_force_N": float(force.max()),
        "max_tilt_deg": float(_tilt_deg(run.quat_W_B).max()),
        "end_drift_m": float(np.linalg.norm(run.p_B_W[-1, :2] - run.p_B_W[0, :2])),
        "peak_limb_speed_rad_s": float(np.abs(run.qd_limbs_rad_s).max()),
    }


def _check(
    name: str,
    value: float | None,
    limit: float | None,
    unit: str,
    passed: bool,
    reason: str,
    world: str,
) -> Check:
    return Check(name, bool(passed), value, limit, unit, reason, world)


def escape_check(run: WorldRun, plan: Plan, events: Events) -> Check:
    """Departure speed (the com's largest speed in flight after the first contact) below the
    asteroid's escape velocity."""
    v_esc = ESCAPE_VELOCITY_M_S.get(plan.asteroid)
    if events.touchdown_s is None:
        flight = np.zeros(len(run.t_s), bool)
    else:
        flight = (run.t_s >= events.touchdown_s) & ~run.in_contact
    v = float(np.linalg.norm(run.vcom_W[flight], axis=-1).max()) if flight.any() else 0.0
    if v_esc is None:
        return _check(
            "escape velocity",
            v,
            None,
            "m/s",
            True,
            f"not applicable: {plan.asteroid!r} is no body with an escape velocity",
            run.world,
        )
    ok = v < v_esc
    what = "departure speed" if flight.any() else "never leaves the table after contact:"
    reason = (
        f"{what} {v:.3f} m/s {'<' if ok else '>='} {plan.asteroid}'s escape velocity "
        f"{v_esc:g} m/s" + ("" if ok else ": the robot would leave the asteroid for good")
    )
    return _check("escape velocity", v, v_esc, "m/s", ok, reason, run.world)


def area_checks(run: WorldRun, plan: Plan, cfg: Config, events: Events) -> list[Check]:
    """Stays attached (keep_contact plans) and lands / stays within the target area."""
    out = []
    w = run.world
    if plan.keep_contact:
        if events.touchdown_s is None:
            rise, reason = None, "never touches the table"
        else:
            k = int(np.argmax(run.in_contact))
            rise = float((run.p_B_W[k:, 2] - run.p_B_W[k, 2]).max())
            share = 100.0 * float(run.in_contact[k:].mean())
            reason = (
                f"B rises at most {1000 * rise:.1f} mm above its first contact, touching the "
                f"table {share:.0f}% of the time"
            )
        ok = rise is not None and rise <= plan.attach_tolerance_m
        out.append(_check("stays attached", rise, plan.attach_tolerance_m, "m", ok, reason, w))
    if run.fault is not None:
        why = f"not applicable: the run stopped at a safety fault ({run.fault})"
        out.append(_check("target area", None, plan.target_radius_m, "m", True, why, w))
        return out
    g = cfg.controller.gravity.g_m_s2
    drift, how = landing_drift_m(run, events, g)
    ok = drift is not None and drift <= plan.target_radius_m
    reason = (
        f"B {how}"
        if drift is None
        else f"B {drift:.3f} m from its start ({how}), target radius {plan.target_radius_m:g} m"
    )
    out.append(_check("target area", drift, plan.target_radius_m, "m", ok, reason, w))
    return out


def limb_checks(run: WorldRun, cfg: Config) -> list[Check]:
    """Limb joint range, speed and servo torque against robot.limbs' limits."""
    limbs, w = cfg.robot.limbs, run.world
    n = limbs.count
    lim = np.radians(np.tile(np.asarray(limbs.joint_limits_deg, dtype=float), (n, 1)))
    q = run.q_limbs_rad
    past = np.degrees(np.maximum(lim[:, 0] - q, q - lim[:, 1]).max(axis=0))  # (3n,)
    k = int(np.argmax(past))
    worst = float(max(past[k], 0.0))
    name = f"limb {k // 3 + 1} {JOINTS[k % 3]}"
    out = [
        _check(
            "limb joint limits",
            worst,
            JOINT_LIMIT_TOL_DEG,
            "deg",
            worst <= JOINT_LIMIT_TOL_DEG,
            f"{name} comes {abs(past[k]):.2f} deg {'past' if past[k] > 0 else 'inside'} its limit",
            w,
        )
    ]
    v_max = np.tile(limbs.max_velocity_rad_s, n)
    ratio = np.abs(run.qd_limbs_rad_s).max(axis=0) / v_max
    k = int(np.argmax(ratio))
    v = float(ratio[k] * v_max[k])
    out.append(
        _check(
            "limb joint speed",
            v,
            float(v_max[k]),
            "rad/s",
            ratio[k] <= 1.0,
            f"limb {k // 3 + 1} {JOINTS[k % 3]} peaks at {v:.2f} rad/s",
            w,
        )
    )
    kp = np.tile(limbs.joint_stiffness_Nm_rad, n)
    tau_max = np.tile(limbs.max_torque_Nm, n)
    demand = np.abs(kp * (run.targets_rad - q)).max(axis=0)
    k = int(np.argmax(demand / tau_max))
    tau = float(demand[k])
    ok = tau <= tau_max[k]
    reason = f"limb {k // 3 + 1} {JOINTS[k % 3]} servo asks {tau:.2f} N m" + (
        "" if ok else " and saturates: the limb lags its targets"
    )
    out.append(_check("limb servo torque", tau, float(tau_max[k]), "N m", ok, reason, w))
    return out


def force_checks(run: WorldRun, plan: Plan, cfg: Config) -> list[Check]:
    """F/T sensor range (its safety fraction) and the total contact force."""
    w = run.world
    limit = SafetyLimits.from_config(cfg).wrench_limit_S
    ratio = np.abs(run.wrench_S).max(axis=0) / limit
    k = int(np.argmax(ratio))
    axes = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
    frac = cfg.safety.force_limit_fraction
    pct = float(100 * ratio[k] * frac)
    out = [
        _check(
            "F/T range",
            pct,
            100 * frac,
            "% of range",
            ratio[k] <= 1.0,
            f"{axes[k]} peaks at {pct:.1f}% of the sensor's range",
            w,
        )
    ]
    f = float(np.linalg.norm(run.contact_force_W, axis=-1).max())
    out.append(
        _check(
            "contact force",
            f,
            plan.max_contact_force_N,
            "N",
            f <= plan.max_contact_force_N,
            f"peak total table force {f:.1f} N",
            w,
        )
    )
    return out


def attitude_check(run: WorldRun, plan: Plan) -> Check:
    """Largest tilt of B from its start attitude."""
    tilt = float(_tilt_deg(run.quat_W_B).max())
    return _check(
        "attitude",
        tilt,
        plan.max_tilt_deg,
        "deg",
        tilt <= plan.max_tilt_deg,
        f"B tilts at most {tilt:.2f} deg from its start attitude",
        run.world,
    )


def testbed_checks(run: WorldRun, plan: Plan, cfg: Config) -> list[Check]:
    """Emulation only: the safety supervisor never stopped the run; the arm's joint and
    workspace margins (the supervisor stops at joint limit - arm.limit_margin_deg)."""
    w = "emulation"
    out = [
        _check(
            "testbed safety",
            None if run.fault is None else 1.0,
            None,
            "",
            run.fault is None,
            "no safety stop" if run.fault is None else f"safety stop: {run.fault}",
            w,
        )
    ]
    lim = SafetyLimits.from_config(cfg)
    if run.q_arm_rad is not None and len(run.q_arm_rad):
        margin = np.degrees(lim.joint_stop_rad - np.abs(run.q_arm_rad)).min(axis=0)
        k = int(np.argmin(margin))
        out.append(
            _check(
                "arm joint limits",
                float(margin[k]),
                0.0,
                "deg",
                margin[k] >= 0.0,
                f"arm joint {k + 1} stays {margin[k]:.1f} deg inside its stop",
                w,
            )
        )
    if run.p_flange_W is not None and len(run.p_flange_W):
        lo, hi = np.asarray(lim.workspace_min_W), np.asarray(lim.workspace_max_W)
        inside = np.minimum(run.p_flange_W - lo, hi - run.p_flange_W).min()
        out.append(
            _check(
                "arm workspace",
                float(inside),
                0.0,
                "m",
                inside >= 0.0,
                f"flange stays {inside:.3f} m inside the workspace box",
                w,
            )
        )
    if any(plan.approach.attitude_rpy_deg):
        out.append(
            _check(
                "start attitude",
                None,
                None,
                "",
                False,
                "the emulation starts level: a tilted approach is not previewed on the testbed",
                w,
            )
        )
    return out


def world_checks(run: WorldRun, plan: Plan, cfg: Config, events: Events) -> list[Check]:
    """Every check of one world's run."""
    checks = [escape_check(run, plan, events), *area_checks(run, plan, cfg, events)]
    checks += limb_checks(run, cfg) + force_checks(run, plan, cfg) + [attitude_check(run, plan)]
    if run.world == "emulation":
        checks += testbed_checks(run, plan, cfg)
    return checks

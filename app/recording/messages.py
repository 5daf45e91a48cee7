r"""CycleRecord / Event / parameters -> JSON-ready message dicts, one per topic.

Pure functions (no I/O): the recorder child calls them. Arrays become lists with
``ndarray.tolist()``; quaternions are (w, x, y, z) in mgemu messages and (x, y, z, w) named
fields in Foxglove ones.

The /tf tree uses the measured end-tip pose T_W_B (forward kinematics, as in the record)
and the fixed mount chain flange F -> sensor S -> robot base B: S is ``sensor.height_m``
along F's z with F's orientation; B is ``robot.mount_length_m`` further, turned over,
R_F_B = Rx(pi) (the same chain as app/model/mount.py). So

    T_W_F = T_W_B T_B_F,  p_B_F = (0, 0, h_S + l_mount),  q_B_F = Rx(pi) = (0, 1, 0, 0).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from app.config import Config
from app.errors import RecordingError
from app.maths.rotations import quat_mul, quat_to_matrix
from app.recording import channels as ch
from app.types.execution import (
    LinkRecord,
    PlanComparisonRecord,
    PlanError,
    PlanSample,
    PlanVerdict,
)
from app.types.telemetry import BodyTruth, CycleRecord, Event

Msg = dict[str, Any]


class MountChain(NamedTuple):
    """Fixed offsets of the /tf tree [m]."""

    base_height_m: float
    """Arm base above W's origin."""
    sensor_height_m: float
    """Flange to the sensor's tool face, along F's z."""
    mount_length_m: float
    """Sensor tool face to the robot base B, along F's z."""

    @classmethod
    def from_config(cls, cfg: Config) -> MountChain:
        """Offsets of this configuration."""
        return cls(cfg.arm.base_height_m, cfg.sensor.height_m, cfg.robot.mount_length_m)


def time_ns(t_s: float, t0_s: float = 0.0) -> int:
    """Sample time [s] -> log time [ns] since ``t0_s``: round((t_s - t0_s) * 1e9).

    RecordingError if t_s is not finite or earlier than t0_s (MCAP times are unsigned).
    """
    if not math.isfinite(t_s) or t_s < t0_s:
        raise RecordingError(
            f"sample time must be finite and >= t0_s = {t0_s} s, got {t_s!r} "
            "(pass ProcessRecorder(..., t0_s=<earliest time>) for logs that start earlier)"
        )
    return round((t_s - t0_s) * 1e9)


def stamp(ns: int) -> Msg:
    """Foxglove time object of a log time [ns]."""
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _l(a: Any) -> Any:
    """Array -> (nested) list of Python floats (fast path for float64 arrays)."""
    if type(a) is np.ndarray and a.dtype == np.float64:
        return a.tolist()
    return np.asarray(a, dtype=np.float64).tolist()


def _tf(ts: Msg, parent: str, child: str, p: list[float], q_wxyz: list[float]) -> Msg:
    return {
        "timestamp": ts,
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": {"x": p[0], "y": p[1], "z": p[2]},
        "rotation": {"x": q_wxyz[1], "y": q_wxyz[2], "z": q_wxyz[3], "w": q_wxyz[0]},
    }


def tf_message(rec: CycleRecord, ts: Msg, mount: MountChain) -> Msg:
    """foxglove.FrameTransforms: world -> arm_base -> flange -> sensor -> astro_base, plus
    world -> truth/astro_base and world -> reference/astro_base when present."""
    p_W_B, q_W_B = _l(rec.p_tip_W), _l(rec.quat_W_tip)
    l_BF = mount.sensor_height_m + mount.mount_length_m
    d = (quat_to_matrix(q_W_B)[:, 2] * l_BF).tolist()  # R_W_B (0, 0, l_BF)
    q_W_F = quat_mul(q_W_B, [0.0, 1.0, 0.0, 0.0]).tolist()
    p_A_F = [p_W_B[0] + d[0], p_W_B[1] + d[1], p_W_B[2] + d[2] - mount.base_height_m]
    ident = [1.0, 0.0, 0.0, 0.0]
    tfs = [
        _tf(ts, ch.FRAME_WORLD, ch.FRAME_ARM_BASE, [0.0, 0.0, mount.base_height_m], ident),
        _tf(ts, ch.FRAME_ARM_BASE, ch.FRAME_FLANGE, p_A_F, q_W_F),
        _tf(ts, ch.FRAME_FLANGE, ch.FRAME_SENSOR, [0.0, 0.0, mount.sensor_height_m], ident),
        _tf(
            ts,
            ch.FRAME_SENSOR,
            ch.FRAME_ROBOT,
            [0.0, 0.0, mount.mount_length_m],
            [0.0, 1.0, 0.0, 0.0],
        ),
    ]
    for body, frame in (
        (rec.truth, ch.FRAME_TRUTH_ROBOT),
        (rec.reference, ch.FRAME_REFERENCE_ROBOT),
    ):
        if body is not None:
            tfs.append(_tf(ts, ch.FRAME_WORLD, frame, _l(body.p_B_W), _l(body.quat_W_B)))
    return {"transforms": tfs}


def arm_joint_states(rec: CycleRecord, ts: Msg) -> Msg:
    """foxglove.JointStates: measured S1..W2 (position, velocity), then S1_cmd..W2_cmd
    (commanded velocity only), then S1_true..W2_true (true position, simulation only)."""
    q, qd, qd_cmd = _l(rec.q_arm_rad), _l(rec.qd_arm_rad_s), _l(rec.qd_cmd_rad_s)
    names = ch.ARM_JOINTS
    joints: list[Msg] = [
        {"name": n, "position": q[i], "velocity": qd[i]} for i, n in enumerate(names)
    ]
    joints += [{"name": f"{n}_cmd", "velocity": qd_cmd[i]} for i, n in enumerate(names)]
    if rec.q_arm_true_rad is not None:
        q_true = _l(rec.q_arm_true_rad)
        joints += [{"name": f"{n}_true", "position": q_true[i]} for i, n in enumerate(names)]
    return {"timestamp": ts, "joints": joints}


def limb_joint_names(n: int) -> list[str]:
    """Names of ``n`` limb joints: L1_hip_yaw, L1_hip_pitch, L1_knee, L2_hip_yaw, ..."""
    k = len(ch.LIMB_JOINTS)
    return [f"L{i // k + 1}_{ch.LIMB_JOINTS[i % k]}" for i in range(n)]


def limb_joint_states(body: BodyTruth, ts: Msg) -> Msg:
    """foxglove.JointStates of the limb joint angles of a BodyTruth [rad]."""
    q = _l(body.q_limbs_rad)
    names = limb_joint_names(len(q))
    return {
        "timestamp": ts,
        "joints": [{"name": n, "position": v} for n, v in zip(names, q, strict=True)],
    }


def body_truth(body: BodyTruth, ts: Msg, t_s: float) -> Msg:
    """mgemu.BodyTruth."""
    return {
        "timestamp": ts,
        "t_s": t_s,
        "p_B_W": _l(body.p_B_W),
        "quat_W_B": _l(body.quat_W_B),
        "twist_B_W": _l(body.twist_B_W),
        "com_W": _l(body.com_W),
        "vcom_W": _l(body.vcom_W),
    }


def _contact_set(body: BodyTruth) -> Msg:
    f = _l(np.reshape(body.foot_force_W, (-1, 3)))
    return {"foot_force_W": f, "in_contact": [x != 0.0 or y != 0.0 or z != 0.0 for x, y, z in f]}


def contacts(rec: CycleRecord, ts: Msg) -> Msg:
    """mgemu.Contacts (only call when truth or reference is present)."""
    out: Msg = {"timestamp": ts, "t_s": rec.t_s}
    if rec.truth is not None:
        out["testbed"] = _contact_set(rec.truth)
    if rec.reference is not None:
        out["reference"] = _contact_set(rec.reference)
    return out


def controller_state(rec: CycleRecord, ts: Msg) -> Msg:
    """mgemu.ControllerState."""
    return {
        "timestamp": ts,
        "t_s": rec.t_s,
        "dx": _l(rec.dx),
        "v": _l(rec.v),
        "twist_cmd_W": _l(rec.twist_cmd_W),
        "qd_cmd_rad_s": _l(rec.qd_cmd_rad_s),
        "p_tip_W": _l(rec.p_tip_W),
        "quat_W_tip": _l(rec.quat_W_tip),
        "safety_state": rec.safety_state,
        "safety_reason": rec.safety_reason,
        "extra": {k: float(v) for k, v in rec.extra.items()},
    }


def cycle_messages(
    rec: CycleRecord, ns: int, mount: MountChain, skip: frozenset[str]
) -> list[tuple[str, Msg]]:
    """Every message of one cycle as (topic, message), leaving out the topics in ``skip``."""
    ts, t = stamp(ns), rec.t_s
    out: list[tuple[str, Msg]] = []
    if "/controller/state" not in skip:
        out.append(("/controller/state", controller_state(rec, ts)))
    if "/wrench/raw" not in skip:
        out.append(("/wrench/raw", {"timestamp": ts, "t_s": t, "wrench_S": _l(rec.wrench_raw_S)}))
    if "/wrench/compensated" not in skip:
        msg = {"timestamp": ts, "t_s": t, "wrench_comp_B_W": _l(rec.wrench_comp_B_W)}
        out.append(("/wrench/compensated", msg))
    if "/arm/joint_states" not in skip:
        out.append(("/arm/joint_states", arm_joint_states(rec, ts)))
    if "/tf" not in skip:
        out.append(("/tf", tf_message(rec, ts, mount)))
    if (rec.truth is not None or rec.reference is not None) and "/contacts" not in skip:
        out.append(("/contacts", contacts(rec, ts)))
    bodies = (
        (rec.truth, "/truth/robot", "/robot/joint_states"),
        (rec.reference, "/reference/robot", "/reference/joint_states"),
    )
    for body, truth_topic, joints_topic in bodies:
        if body is None:
            continue
        if truth_topic not in skip:
            out.append((truth_topic, body_truth(body, ts, t)))
        if joints_topic not in skip and np.size(body.q_limbs_rad) > 0:
            out.append((joints_topic, limb_joint_states(body, ts)))
    return out


LOG_LEVEL_INFO, LOG_LEVEL_WARNING = 2, 3


def event_message(ev: Event, ts: Msg) -> Msg:
    """mgemu.Event (lossless for JSON-native data)."""
    return {
        "timestamp": ts,
        "t_s": ev.t_s,
        "kind": ev.kind,
        "message": ev.message,
        "data": dict(ev.data),
    }


def log_message(ev: Event, ts: Msg) -> Msg:
    """foxglove.Log copy of an event, for Foxglove's Log panel (safety -> WARNING)."""
    level = LOG_LEVEL_WARNING if ev.kind == "safety" else LOG_LEVEL_INFO
    return {
        "timestamp": ts,
        "level": level,
        "message": f"[{ev.kind}] {ev.message}",
        "name": "mgemu.engine",
        "file": "",
        "line": 0,
    }


def params_message(t_s: float, params: dict[str, Any], ts: Msg) -> Msg:
    """mgemu.Parameters."""
    return {"timestamp": ts, "t_s": t_s, "params": dict(params)}


PreviewItem = PlanSample | PlanError | LinkRecord | PlanVerdict | PlanComparisonRecord
"""A record of a plan's execution (the ``/preview/*`` channels)."""


def _finite_or_none(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def preview_message(item: PreviewItem, ts: Msg) -> tuple[str, Msg]:
    """(topic, message) of one ``/preview/*`` record."""
    head: Msg = {"timestamp": ts, "t_s": item.t_s}
    if isinstance(item, PlanSample):
        body = {
            "world": item.world,
            "t_plan_s": item.t_plan_s,
            "p_B_W": _l(item.p_B_W),
            "quat_W_B": _l(item.quat_W_B),
            "v_B_W": _l(item.v_B_W),
            "w_B_W": _l(item.w_B_W),
        }
        return f"/preview/predicted/{item.world}", head | body
    if isinstance(item, PlanError):
        body = {
            "t_plan_s": item.t_plan_s,
            "position_error_m": _finite_or_none(item.position_error_m),
            "attitude_error_rad": _finite_or_none(item.attitude_error_rad),
            "velocity_error_m_s": _finite_or_none(item.velocity_error_m_s),
            "angular_velocity_error_rad_s": _finite_or_none(item.angular_velocity_error_rad_s),
        }
        return "/preview/error", head | body
    if isinstance(item, LinkRecord):
        body = {
            "direction": item.direction,
            "kind": item.kind,
            "step": item.step,
            "status": item.status,
            "sent_s": item.sent_s,
            "delay_s": _finite_or_none(item.delay_s),
        }
        return "/preview/link", head | body
    if isinstance(item, PlanVerdict):
        body = {"source": item.source, "verdict": item.verdict, "checks": list(item.checks)}
        return "/preview/verdict", head | body
    if isinstance(item, PlanComparisonRecord):
        body = {
            "plan": item.plan,
            "status": item.status,
            "link": dict(item.link),
            "comparison": dict(item.comparison),
            "extra": dict(item.extra),
        }
        return "/preview/comparison", head | body
    raise RecordingError(f"not a /preview record: {type(item).__name__}")

r"""The PA10-7C in a world spec: seven links from the standard DH parameters, a PI velocity
servo per joint.

- Link body ``arm_link{i+1}`` sits at the fixed transform :math:`T_z(d_i) T_x(a_i) R_x(\alpha_i)`
  of body ``arm_link{i}``, whose hinge ``arm_j{i+1}`` turns about its local z. Joint ``ref`` =
  home, so ``qpos0`` is the home posture and qpos holds the true DH angles. Site ``flange``
  is the flange frame F on the last link. Links are capsules of :data:`ARM_LINK_RADII_M` with
  their rod inertia, gravity-compensated (the amplifier carries the arm's own weight).
- Joint servo: :math:`\tau = k_p(\int u\,dt - q) + k_v(u - \dot q)`, an ``intvelocity``
  actuator ``arm_servo_p{j}`` (integrated setpoint, gain kp) and a ``velocity`` actuator
  ``arm_servo_v{j}`` (kv), both fed the same command u. With :math:`J` the joint's diagonal
  of the mass matrix at home (armature + links + payload), :math:`k_p = J\omega_n^2`,
  :math:`k_v = 2\zeta J\omega_n`: closed loop :math:`\dot q/u = (k_v s + k_p)/(J s^2 + k_v s +
  k_p)` (no steady-state error under load), :math:`\omega_n` chosen so that its -3 dB
  frequency is ``arm.servo.bandwidth_hz`` (:func:`servo_natural_frequency`; 2.48 x below it
  for zeta = 1).

The gains need the compiled model's mass matrix, so the servos are added with unit gains
(:func:`add_servos`) and scaled in the compiled model (:func:`set_servo_gains`): each
actuator's force is linear in its gain and bias parameters, so one compile is enough.
"""

from __future__ import annotations

import mujoco
import numpy as np

from app.config import Config
from app.maths.rotations import matrix_to_quat, rot_x, rot_z
from app.model import astro
from app.model.mjcf.common import GEOM, add_marker, add_shape, set_inertial
from app.model.servo import servo_natural_frequency

ARM_LINK_RADII_M = (0.09, 0.085, 0.075, 0.07, 0.06, 0.055, 0.045)
"""Radii of the arm link capsules, for plausible inertias [m] (assumption)."""
ARM_RGBA = (0.92, 0.92, 0.9, 1.0)
N_JOINTS = 7


def joint_names() -> list[str]:
    """Hinge names arm_j1..arm_j7 (qpos order)."""
    return [f"arm_j{j + 1}" for j in range(N_JOINTS)]


def _add_link_shape(body: mujoco.MjsBody, mass: float, radius: float, seg: np.ndarray) -> None:
    """Inertial and capsule of one arm link spanning ``seg`` from its body origin (a sphere
    where the link has no length)."""
    length = float(np.linalg.norm(seg))
    if length < 1e-9:
        set_inertial(body, mass, np.zeros(3), np.eye(3) * 0.4 * mass * radius**2)
        add_shape(body, GEOM.mjGEOM_SPHERE, [radius], ARM_RGBA)
        return
    u = seg / length
    i_ax, i_tr = astro.cylinder_inertia(mass, radius, length)[:2]
    inertia = i_tr * (np.eye(3) - np.outer(u, u)) + i_ax * np.outer(u, u)
    set_inertial(body, mass, seg / 2, inertia)
    add_shape(body, GEOM.mjGEOM_CAPSULE, [radius], ARM_RGBA, fromto=np.r_[0, 0, 0, seg])


def add_arm(spec: mujoco.MjSpec, cfg: Config) -> mujoco.MjsSite:
    """Base pillar, links arm_link1..7 with their hinges, site ``flange``; returns the site."""
    arm = cfg.arm
    alpha, a, d = np.radians(arm.dh_alpha_deg), np.asarray(arm.dh_a_m), np.asarray(arm.dh_d_m)
    home, lim = np.radians(arm.home_deg), np.radians(arm.joint_limits_deg)
    add_shape(
        spec.worldbody,
        GEOM.mjGEOM_CYLINDER,
        [0.1],
        (0.5, 0.5, 0.5, 1.0),
        name="arm_base",
        fromto=np.array([0.0, 0.0, arm.base_height_m - 0.1, 0.0, 0.0, arm.base_height_m]),
    )
    parent = spec.worldbody
    for i in range(N_JOINTS):
        if i == 0:
            pos, rot = np.array([0.0, 0.0, arm.base_height_m]), np.eye(3)
        else:
            pos, rot = np.array([a[i - 1], 0.0, d[i - 1]]), rot_x(alpha[i - 1])
        quat = matrix_to_quat(rot @ rot_z(home[i]))
        body = parent.add_body(name=f"arm_link{i + 1}", pos=pos, quat=quat, gravcomp=1.0)
        body.add_joint(
            name=f"arm_j{i + 1}",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0.0, 0.0, 1.0],
            ref=home[i],
            range=[-lim[i], lim[i]],
            armature=arm.servo.armature_kgm2[i],
        )
        seg = np.array([a[i], 0.0, d[i]])
        _add_link_shape(body, arm.link_masses_kg[i], ARM_LINK_RADII_M[i], seg)
        parent = body
    flange_pos = np.array([a[6], 0.0, d[6]])
    return add_marker(parent, "flange", flange_pos, matrix_to_quat(rot_x(alpha[6])), 0.01)


def add_servos(spec: mujoco.MjSpec, cfg: Config) -> None:
    """Velocity actuators arm_servo_v1..7 (ctrl 0..6) then integrated-velocity ones
    arm_servo_p1..7 (ctrl 7..13, integrator limited to the joint range), all of unit gain, and
    the keyframe ``home`` (integrators at the home posture)."""
    lim = np.radians(cfg.arm.joint_limits_deg)
    for j, joint in enumerate(joint_names()):
        act = spec.add_actuator(name=f"arm_servo_v{j + 1}", target=joint)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_velocity(kv=1.0)
    for j, joint in enumerate(joint_names()):
        act = spec.add_actuator(name=f"arm_servo_p{j + 1}", target=joint)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_intvelocity(kp=1.0)
        act.actrange = [-lim[j], lim[j]]
    spec.add_key(name="home", act=list(np.radians(cfg.arm.home_deg)))


def servo_gains(cfg: Config, inertia_kgm2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Per-joint kp [N m/rad], kv [N m s/rad]: :math:`k_p=J\omega_n^2, k_v=2\zeta J\omega_n`."""
    omega = servo_natural_frequency(cfg)
    return inertia_kgm2 * omega**2, 2.0 * cfg.arm.servo.damping_ratio * inertia_kgm2 * omega


def inertia_at_home(model: mujoco.MjModel) -> np.ndarray:
    """Diagonal of the mass matrix at qpos0 (home) for the 7 arm joints, armature included
    [kg m^2]."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    dofs = [model.jnt_dofadr[model.joint(name).id] for name in joint_names()]
    return np.diag(full)[dofs]


def set_servo_gains(model: mujoco.MjModel, cfg: Config) -> None:
    """Scale the unit-gain servos of a compiled testbed to kp, kv from its home inertia."""
    kp, kv = servo_gains(cfg, inertia_at_home(model))
    for j in range(N_JOINTS):
        for name, gain in ((f"arm_servo_v{j + 1}", kv[j]), (f"arm_servo_p{j + 1}", kp[j])):
            a = model.actuator(name).id
            model.actuator_gainprm[a] *= gain
            model.actuator_biasprm[a] *= gain

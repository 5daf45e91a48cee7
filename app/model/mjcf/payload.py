"""The payload (ASTRO or the probe) as body ``astro_base`` (frame B) and its subtree.

Mass properties are explicit and equal :func:`app.model.astro.payload_properties` exactly:
ASTRO's base body carries the body cylinder's, each limb link its rod's; the probe is one
rigid body with the combined rod and tip. The massless mount (a cylinder along +z_B up to
the sensor) and the limb links never collide; the feet (``foot{i}``, spheres with the
table's contact parameters) and the body / probe rod (geom ``body``, MuJoCo's default contact
parameters) collide with the table only. Limb hinges ``limb{i}_yaw|pitch|knee`` (``ref`` = the
configured rest posture, range ``joint_limits_deg``, the configured damping) are driven by
position servos ``limb{i}_yaw|pitch|knee_servo`` (:func:`add_limb_servos`).

The limb servos (issue 13): torque :math:`\tau = k\\,(q_{rest} + u - q)` clipped to
``max_torque_Nm``, :math:`k` = ``joint_stiffness_Nm_rad``, the control :math:`u` the target's
offset from the rest posture (so u = 0, MuJoCo's default control, holds the rest posture:
the former passive spring, eq. (11), exactly); the joint damping is the servo's damping.
"""

from __future__ import annotations

import mujoco
import numpy as np

from app.config import Config
from app.maths.rotations import matrix_to_quat, rot_y, rot_z
from app.model import astro
from app.model.mjcf.common import (
    COLLIDES_WITH_TABLE,
    GEOM,
    Contact,
    add_shape,
    set_contact,
    set_inertial,
)

MOUNT_RADIUS_M = 0.02
"""Radius of the drawn mount between the sensor and the robot [m]."""
LIMB_JOINTS = ("yaw", "pitch", "knee")
FOOT_RGBA = (0.9, 0.6, 0.1, 1.0)
LIMB_RGBA = (0.7, 0.7, 0.75, 1.0)
ASTRO_RGBA = (0.25, 0.45, 0.8, 1.0)
PROBE_RGBA = (0.6, 0.6, 0.7, 1.0)


def n_feet(cfg: Config) -> int:
    """Number of contact spheres: one per limb, or the probe tip."""
    return 1 if cfg.robot.payload == "probe" else cfg.robot.limbs.count


def _add_foot(body: mujoco.MjsBody, contact: Contact, name: str, pos: np.ndarray, r: float) -> None:
    """A foot sphere (radius r [m] at pos [m]) with the table's contact parameters."""
    foot = add_shape(
        body, GEOM.mjGEOM_SPHERE, [r], FOOT_RGBA, name=name, pos=pos, collision=COLLIDES_WITH_TABLE
    )
    set_contact(foot, contact)


def _add_limb(base: mujoco.MjsBody, rob: astro.Astro, contact: Contact, i: int) -> None:
    """Limb i: yaw link, thigh, shank (bodies limb{i+1}_link1..3) and the foot."""
    limbs = rob.cfg.limbs
    q_rest, lengths = rob.q_rest_rad, rob.lengths_m
    parent = base
    for j in range(3):
        if j == 0:
            pos, rot = rob.limb_hip_B(i), rot_z(rob.azimuth_rad[i] + q_rest[0])
            axis = [0.0, 0.0, 1.0]
        else:
            pos, rot, axis = np.array([lengths[j - 1], 0, 0]), rot_y(q_rest[j]), [0, 1.0, 0]
        body = parent.add_body(name=f"limb{i + 1}_link{j + 1}", pos=pos, quat=matrix_to_quat(rot))
        body.add_joint(
            name=f"limb{i + 1}_{LIMB_JOINTS[j]}",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=axis,
            ref=q_rest[j],
            range=np.radians(limbs.joint_limits_deg[j]),
            damping=[limbs.joint_damping_Nms_rad[j], 0.0, 0.0],
        )
        m, length = limbs.link_masses_kg[j], lengths[j]
        inertia = np.diag(astro.cylinder_inertia(m, limbs.link_radius_m, length))
        set_inertial(body, m, np.array([length / 2, 0, 0]), inertia)
        add_shape(
            body,
            GEOM.mjGEOM_CAPSULE,
            [limbs.link_radius_m],
            LIMB_RGBA,
            fromto=np.array([0, 0, 0, length, 0, 0]),
        )
        parent = body
    _add_foot(parent, contact, f"foot{i + 1}", np.array([lengths[2], 0, 0]), limbs.foot_radius_m)


def add_payload(
    parent: mujoco.MjsBody, cfg: Config, contact: Contact, pos: np.ndarray, quat: np.ndarray
) -> mujoco.MjsBody:
    """Body ``astro_base`` at (pos [m], quat) in ``parent``: the mount, then the probe or
    ASTRO's body and limbs, feet with ``contact``. Returns the new body."""
    rob = cfg.robot
    base = parent.add_body(name="astro_base", pos=pos, quat=quat)
    if rob.mount_length_m > 0:
        add_shape(
            base,
            GEOM.mjGEOM_CYLINDER,
            [MOUNT_RADIUS_M],
            (0.2, 0.2, 0.2, 1.0),
            name="mount",
            fromto=np.array([0, 0, 0, 0, 0, rob.mount_length_m]),
        )
    if rob.payload == "probe":
        props = astro.combine(astro.probe_parts(rob))
        set_inertial(base, props.mass_kg, props.com_B, props.inertia_com)
        rod = np.array([0, 0, 0, 0, 0, -astro.PROBE_LENGTH_M])
        add_shape(
            base,
            GEOM.mjGEOM_CYLINDER,
            [rob.probe_radius_m],
            PROBE_RGBA,
            name="body",
            fromto=rod,
            collision=COLLIDES_WITH_TABLE,
        )
        tip = np.array([0.0, 0.0, -astro.PROBE_LENGTH_M])
        _add_foot(base, contact, "foot1", tip, rob.probe_radius_m)
        return base
    kinematics = astro.Astro(rob)
    body = kinematics.parts()[0]
    set_inertial(base, body.mass_kg, body.com_B, body.inertia_com_B)
    below = np.array([0.0, 0.0, -rob.body_height_m / 2])
    add_shape(
        base,
        GEOM.mjGEOM_CYLINDER,
        [rob.body_radius_m, rob.body_height_m / 2],
        ASTRO_RGBA,
        name="body",
        pos=below,
        collision=COLLIDES_WITH_TABLE,
    )
    for i in range(rob.limbs.count):
        _add_limb(base, kinematics, contact, i)
    return base


def add_virtual_mass(base: mujoco.MjsBody, mass_kg: float, inertia_diag: np.ndarray) -> None:
    """Body ``virtual_mass`` welded at B's origin: mass [kg], diagonal inertia in B
    [kg m^2] (nothing when both are zero). A negative mass is taken off the base body
    itself: the same shape of lighter material (mass and inertia about its CoM scaled
    alike, :func:`app.model.emulated.lightened`), the inertia still welded."""
    inertia = np.asarray(inertia_diag, dtype=float)
    if mass_kg < 0:
        from app.model.emulated import lightened

        scale = lightened(float(base.mass), -mass_kg)
        base.mass = float(base.mass) * scale
        base.fullinertia = [float(x) * scale for x in base.fullinertia]
    if mass_kg > 0 or np.any(inertia > 0):
        extra = base.add_body(name="virtual_mass")
        extra.explicitinertial = True
        extra.mass = max(float(mass_kg), 0.0)
        extra.ipos = np.zeros(3)
        extra.inertia = inertia


def limb_servo_name(i: int, j: int) -> str:
    """Name of the servo of joint j (0 yaw, 1 pitch, 2 knee) of limb i (0-based)."""
    return f"limb{i + 1}_{LIMB_JOINTS[j]}_servo"


def add_limb_servos(spec: mujoco.MjSpec, cfg: Config) -> None:
    r"""One position servo per limb joint: force :math:`k\,u + k\,q_{rest} - k\,q`
    (gain k, affine bias), u in ``joint_limits - q_rest`` [rad], force within
    +/- ``max_torque_Nm`` [N m]. Nothing for the probe."""
    if cfg.robot.payload != "astro":
        return
    limbs = cfg.robot.limbs
    q_rest = np.radians(limbs.posture_deg)
    for i in range(limbs.count):
        for j in range(3):
            k, tau = limbs.joint_stiffness_Nm_rad[j], limbs.max_torque_Nm[j]
            lo, hi = np.radians(limbs.joint_limits_deg[j])
            spec.add_actuator(
                name=limb_servo_name(i, j),
                target=f"limb{i + 1}_{LIMB_JOINTS[j]}",
                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                gaintype=mujoco.mjtGain.mjGAIN_FIXED,
                biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                gainprm=[k] + [0.0] * 9,
                biasprm=[k * q_rest[j], -k] + [0.0] * 8,
                ctrllimited=True,
                ctrlrange=[lo - q_rest[j], hi - q_rest[j]],
                forcelimited=True,
                forcerange=[-tau, tau],
            )

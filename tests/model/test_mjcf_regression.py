"""Key quantities of the built models, pinned at the values of the former XML builder.

The MjSpec builder replaced an f-string MJCF builder; every array of the compiled models was
equal to 1e-9 for seven configurations (the equivalence test that ran before the old builder
was deleted). These literals, taken from the old builder with the default Config, keep the
models from drifting silently: a change here must be a deliberate change of the model.

Deliberate change (issue 13): ASTRO's limb stiffness moved from the joints (132 N m/rad in
all) to the 18 limb position servos (``limb_servo_kp``, the same 132), the limb joints got
their ranges (``robot.limbs.joint_limits_deg``) and the servos their torque limits.
Deliberate change (issue 11): dof_damping: the table's damper is surface.damping_Ns_m = 216
N s/m for every payload, no longer set from the virtual mass.
Deliberate change (issue 13, preview speed): the reference world leaves out the geoms that
collide with nothing and the light (:func:`app.model.mjcf.without_drawing`): 28 -> 8 geoms
(astro), 5 -> 3 (probe), their sizes and friction out of the sums; masses, inertias and
poses unchanged (tests/sim/test_reference.py: the same states to the last bit).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from app.config import Config, with_values
from app.model import mjcf

EXTRA_KG, EXTRA_INERTIA = 1.2, np.array([0.01, 0.02, 0.03])

COUNTS = {
    # nbody, njnt, ngeom, nsite, nsensor, nu, na, nv
    "astro": (29, 26, 37, 3, 2, 32, 7, 26),
    "probe": (11, 8, 14, 3, 2, 14, 7, 8),
}
REFERENCE_COUNTS = {"astro": (22, 20, 8, 25, 18), "probe": (4, 2, 3, 7, 0)}  # nbody .. nv, nu
PAYLOAD = {  # mass [kg], com z in B [m] (x = y = 0)
    "astro": (4.62, -0.045548470510663124),
    "probe": (2.0, -0.11666666666666661),
}
KP = {
    "astro": [27120.052804720046, 34039.464155659065, 12008.833032087829, 12696.046255486091,
              2139.0219846385717, 2114.1568914414024, 814.4860195457804],
    "probe": [21197.038250623544, 27715.550218539698, 9044.731829172197, 9756.616327337308,
              1822.238762471258, 1797.3736692740906, 405.58616477532917],
}  # fmt: skip
FINGERPRINT = {  # sums over the whole model: testbed, reference (with the extra mass)
    "astro": (
        {"body_mass": 36.345, "body_inertia": 0.7563918867750001, "body_pos": 4.011312701892219,
         "body_ipos": 1.54915, "geom_size": 9.58285, "geom_friction": 34.3887,
         "jnt_stiffness": 20000.0, "dof_damping": 216.9,
         "jnt_range": 89.32595111706978, "dof_armature": 6.7, "limb_servo_kp": 132.0,
         "limb_servo_torque": 180.0},
        {"body_mass": 6.12, "body_inertia": 0.17595828, "body_pos": 3.6030127018922196,
         "body_ipos": 0.86, "geom_size": 1.065, "geom_friction": 5.2408,
         "jnt_stiffness": 20000.0, "dof_damping": 216.9,
         "jnt_range": 45.553093477052, "dof_armature": 0.0, "limb_servo_kp": 132.0,
         "limb_servo_torque": 180.0},
    ),
    "probe": (
        {"body_mass": 33.725, "body_inertia": 0.7230402734416668, "body_pos": 2.0583,
         "body_ipos": 0.8258166666666666, "geom_size": 8.47185, "geom_friction": 13.2714,
         "jnt_stiffness": 20000.0, "dof_damping": 216.0,
         "jnt_range": 43.77285764001778, "dof_armature": 6.7},
        {"body_mass": 3.5, "body_inertia": 0.14260666666666666, "body_pos": 1.65,
         "body_ipos": 0.13666666666666666, "geom_size": 0.98, "geom_friction": 2.2153,
         "jnt_stiffness": 20000.0, "dof_damping": 216.0, "jnt_range": 0.0,
         "dof_armature": 0.0},
    ),
}  # fmt: skip


def _cfg(payload: str) -> Config:
    return with_values(Config(), {"robot.payload": payload})


def _fingerprint(m: mujoco.MjModel) -> dict[str, float]:
    limbs = [a for a in range(m.nu) if m.actuator(a).name.startswith("limb")]
    return {
        "body_mass": m.body_mass.sum(),
        "body_inertia": m.body_inertia.sum(),
        "body_pos": np.abs(m.body_pos).sum(),
        "body_ipos": np.abs(m.body_ipos).sum(),
        "geom_size": m.geom_size.sum(),
        "geom_friction": m.geom_friction.sum(),
        "jnt_stiffness": m.jnt_stiffness.sum(),
        "dof_damping": m.dof_damping.sum(),
        "jnt_range": np.abs(m.jnt_range).sum(),
        "dof_armature": m.dof_armature.sum(),
        "limb_servo_kp": m.actuator_gainprm[limbs, 0].sum(),
        "limb_servo_torque": np.abs(m.actuator_forcerange[limbs]).sum(),
    }


@pytest.mark.parametrize("payload", ["astro", "probe"])
def test_counts_of_bodies_joints_geoms_sensors(payload: str) -> None:
    """Testbed and reference world have the pinned numbers of bodies, joints, geoms, sites,
    sensors, actuators and dofs."""
    cfg = _cfg(payload)
    m = mjcf.testbed_model(cfg)
    assert (m.nbody, m.njnt, m.ngeom, m.nsite, m.nsensor, m.nu, m.na, m.nv) == COUNTS[payload]
    r = mjcf.reference_model(cfg, EXTRA_KG, EXTRA_INERTIA)
    assert (r.nbody, r.njnt, r.ngeom, r.nv, r.nu) == REFERENCE_COUNTS[payload]


@pytest.mark.parametrize("payload", ["astro", "probe"])
def test_payload_mass_com_and_feet(payload: str) -> None:
    """The subtree under the sensor has the pinned mass and com in B; the feet are the
    n_feet geoms foot1..N (6 limbs, or the probe tip)."""
    cfg = _cfg(payload)
    m = mjcf.testbed_model(cfg)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    b = m.body("astro_base").id
    com_B = d.xmat[b].reshape(3, 3).T @ (d.subtree_com[b] - d.xpos[b])
    mass, com_z = PAYLOAD[payload]
    assert m.body_subtreemass[b] == pytest.approx(mass, abs=1e-9)
    np.testing.assert_allclose(com_B, [0.0, 0.0, com_z], atol=1e-9)
    feet = [m.geom(g).name for g in range(m.ngeom) if m.geom(g).name.startswith("foot")]
    assert feet == [f"foot{i + 1}" for i in range(mjcf.n_feet(cfg))]
    assert len(feet) == (6 if payload == "astro" else 1)


def test_sensor_site_is_the_tool_face() -> None:
    """ft_site sits sensor.height_m along the flange's z with the flange's axes, on the
    payload's side of the sensor; at home it is at the pinned world pose, z pointing down."""
    cfg = Config()
    m = mjcf.testbed_model(cfg)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    s, f = m.site("ft_site").id, m.site("flange").id
    R_W_F = d.site_xmat[f].reshape(3, 3)
    np.testing.assert_allclose(
        R_W_F.T @ (d.site_xpos[s] - d.site_xpos[f]), [0, 0, cfg.sensor.height_m], atol=1e-12
    )
    np.testing.assert_allclose(R_W_F.T @ d.site_xmat[s].reshape(3, 3), np.eye(3), atol=1e-12)
    assert m.site_bodyid[s] == m.body("astro_base").id
    np.testing.assert_allclose(d.site_xpos[s], [0.725, 0.0, 0.5914114317029975], atol=1e-9)
    np.testing.assert_allclose(d.site_xmat[s].reshape(3, 3), np.diag([-1, 1, -1]), atol=1e-12)


@pytest.mark.parametrize("payload", ["astro", "probe"])
def test_servo_gains_pinned(payload: str) -> None:
    """The servos' kp (from the home inertia, payload included) are the pinned values."""
    m = mjcf.testbed_model(_cfg(payload))
    kp = [m.actuator(f"arm_servo_p{j + 1}").gainprm[0] for j in range(7)]
    np.testing.assert_allclose(kp, KP[payload], rtol=1e-9)


@pytest.mark.parametrize("payload", ["astro", "probe"])
def test_model_fingerprint(payload: str) -> None:
    """Sums of masses, inertias, poses, geom sizes, friction, joint stiffness, damping,
    ranges and armature over both worlds are the pinned values."""
    cfg = _cfg(payload)
    models = mjcf.testbed_model(cfg), mjcf.reference_model(cfg, EXTRA_KG, EXTRA_INERTIA)
    for model, want in zip(models, FINGERPRINT[payload], strict=True):
        got = _fingerprint(model)
        for key, value in want.items():
            assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key

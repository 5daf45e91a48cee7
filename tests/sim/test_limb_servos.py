"""ASTRO's limb position servos (issue 13): at rest they are the passive compliance of
eq. (11)-(17); they follow targets within their joint, speed and torque limits."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from app.config import Config, with_values
from app.model.astro import Astro, posture_com_shift_B
from app.model.mjcf import reference_model
from app.sim.reference import ReferenceWorld, RobotIds
from app.sim.testbed import SimRig

CFG = with_values(Config(), {"controller.gravity.preset": "zero"})


def _static_foot_deflection(f_B: np.ndarray, limb: int) -> np.ndarray:
    """Foot displacement in B [m] when force f_B [N] acts on the foot of a limb whose base is
    held: the servos' static equilibrium tau_servo(q) + J^T f = 0, solved by Newton steps
    on the compiled model (no integration)."""
    m = reference_model(CFG, 0.0, np.zeros(3))
    d = mujoco.MjData(m)
    ids = RobotIds.of(m, CFG)
    b = ids.base_body
    foot = m.geom(f"foot{limb + 1}").id
    dofs = ids.limb_dofs[3 * limb : 3 * limb + 3]
    qadr = ids.limb_qpos[3 * limb : 3 * limb + 3]
    k = m.actuator_gainprm[ids.limb_servos[3 * limb : 3 * limb + 3], 0]

    def foot_B() -> np.ndarray:
        R = d.xmat[b].reshape(3, 3)
        return R.T @ (d.geom_xpos[foot] - d.xpos[b])

    mujoco.mj_forward(m, d)
    p0 = foot_B()
    R_W_B = d.xmat[b].reshape(3, 3).copy()
    for _ in range(50):
        mujoco.mj_forward(m, d)
        qfrc = np.zeros(m.nv)
        mujoco.mj_applyFT(
            m, d, R_W_B @ f_B, np.zeros(3), d.geom_xpos[foot], m.geom_bodyid[foot], qfrc
        )
        residual = d.qfrc_actuator[dofs] + qfrc[dofs]
        d.qpos[qadr] += residual / k
    return foot_B() - p0


@pytest.mark.parametrize("limb", [0, 3])
def test_servos_at_rest_are_the_passive_compliance(limb: int):
    """Eq. (16)-(17): a small force f on a foot moves it by C f, C = J K^-1 J^T, K the
    configured joint stiffness and J the limb Jacobian at the rest posture."""
    rob = Astro(CFG.robot)
    J = rob.limb_jacobian(limb, rob.q_rest_rad)
    K = np.diag(CFG.robot.limbs.joint_stiffness_Nm_rad)
    C = J @ np.linalg.inv(K) @ J.T
    for f in ([0.0, 0.0, 0.05], [0.03, -0.02, 0.0], [0.0, 0.04, 0.01]):
        f_B = np.asarray(f)
        np.testing.assert_allclose(
            _static_foot_deflection(f_B, limb), C @ f_B, rtol=2e-2, atol=1e-7
        )


def test_servo_gains_and_limits_from_config():
    """Each servo: gain = joint stiffness, force range = max torque, control range = joint
    range minus rest; the joints keep the configured damping and range."""
    m = reference_model(CFG, 0.0, np.zeros(3))
    ids = RobotIds.of(m, CFG)
    limbs = CFG.robot.limbs
    a = ids.limb_servos
    np.testing.assert_array_equal(
        m.actuator_gainprm[a, 0], np.tile(limbs.joint_stiffness_Nm_rad, 6)
    )
    np.testing.assert_array_equal(m.actuator_forcerange[a, 1], np.tile(limbs.max_torque_Nm, 6))
    lim = np.radians(np.tile(np.asarray(limbs.joint_limits_deg), (6, 1)))
    rest = np.radians(np.tile(limbs.posture_deg, 6))
    np.testing.assert_allclose(m.actuator_ctrlrange[a], lim - rest[:, None])
    np.testing.assert_allclose(m.jnt_range[m.dof_jntid[ids.limb_dofs]], lim)
    np.testing.assert_allclose(
        m.dof_damping[ids.limb_dofs], np.tile(limbs.joint_damping_Nms_rad, 6)
    )
    assert not m.jnt_stiffness[m.dof_jntid[ids.limb_dofs]].any()


def test_reference_world_follows_limb_targets():
    """In zero gravity the limbs settle at commanded targets (crouch) and the zero control
    holds the rest posture; the targets are clipped to the joint limits."""
    world = ReferenceWorld(CFG, 0.0, np.zeros(3))
    world.reset(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0, 0, 0]), np.zeros(6))
    rest = world.truth().q_limbs_rad
    np.testing.assert_allclose(rest, np.radians(np.tile(CFG.robot.limbs.posture_deg, 6)))
    crouch = np.radians(np.tile([0.0, 0.0, 85.0], 6))
    assert world.set_limb_targets(crouch)
    world.step(2.0)
    np.testing.assert_allclose(world.truth().q_limbs_rad, crouch, atol=1e-4)
    too_far = np.radians(np.tile([0.0, 0.0, 175.0], 6))
    world.set_limb_targets(too_far)
    hi = np.radians(CFG.robot.limbs.joint_limits_deg[2][1])
    u = world.data.ctrl[world.ids.limb_servos[2::3]]
    np.testing.assert_allclose(u + np.radians(70.0), hi)


def test_servo_torque_saturates_at_the_limit():
    """A target far from the joint asks more than max_torque_Nm: the servo gives exactly
    the limit."""
    cfg = with_values(CFG, {"robot.limbs.max_torque_Nm": [0.2, 0.2, 0.2]})
    world = ReferenceWorld(cfg, 0.0, np.zeros(3))
    world.reset(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0, 0, 0]), np.zeros(6))
    world.set_limb_targets(np.radians(np.tile([0.0, 20.0, 140.0], 6)))
    world.step(0.001)
    knee = world.ids.limb_servos[2]
    assert world.data.actuator_force[knee] == pytest.approx(0.2)


def test_testbed_rests_as_before_and_accepts_targets():
    """The testbed starts its limbs at the servos' 1 g equilibrium (q = rest - g(q)/k) and
    takes limb targets; the payload com shift of a posture is the model's."""
    rig = SimRig(Config())
    rig.start()
    d, ids = rig.data, rig.ids
    mujoco.mj_forward(rig.model, d)
    np.testing.assert_allclose(
        d.qfrc_actuator[ids.limb_dofs], d.qfrc_bias[ids.limb_dofs], atol=1e-9
    )
    assert rig.set_limb_targets(np.radians(np.tile([0.0, 0.0, 85.0], 6)))
    shift = posture_com_shift_B(Config().robot, np.radians(np.tile([0.0, 0.0, 85.0], 6)))
    assert shift[2] > 0 and np.allclose(shift[:2], 0, atol=1e-12)

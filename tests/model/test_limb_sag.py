"""The limbs' 1 g sag on the testbed from the model (app.model.astro.sagged_posture_rad)
against the simulated testbed's settled servos (MuJoCo), and the payload CoM the emulation
controller compensates at a commanded posture (app.control.emulation.set_limb_posture)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from app.config import Config
from app.control.emulation import EmulationController
from app.control.wrench import G_W
from app.model.astro import limb_gravity_torques, sagged_posture_rad
from app.model.start_pose import default_start
from app.sim.testbed import SimRig

CFG = Config()
REST = np.tile(np.radians(CFG.robot.limbs.posture_deg), CFG.robot.limbs.count)
CROUCH = np.tile(np.radians([0.0, 0.0, 85.0]), CFG.robot.limbs.count)


def test_gravity_torques_are_mujocos_at_rest():
    """Q(q) equals minus MuJoCo's bias force on the limb joints of a still testbed (level B)."""
    rig = SimRig(CFG)
    rig.reset(default_start(CFG))
    m, d = rig.model, rig.data
    mujoco.mj_forward(m, d)
    g_B = d.xmat[rig.ids.base_body].reshape(3, 3).T @ G_W
    q = d.qpos[rig.ids.limb_qpos].copy()
    np.testing.assert_allclose(
        limb_gravity_torques(CFG.robot, q, g_B), -d.qfrc_bias[rig.ids.limb_dofs], atol=1e-9
    )


@pytest.mark.parametrize("targets", [REST, CROUCH], ids=["rest", "crouch"])
def test_sagged_posture_is_where_the_testbeds_servos_settle(targets):
    """Commanded to rest or crouch and held still for 3 s, the testbed's limbs hang where the
    model's static equilibrium says (to 1e-5 deg; the sag itself is 1.4-1.5 deg at the hip
    pitch)."""
    rig = SimRig(CFG)
    rig.reset(default_start(CFG))
    rig.set_limb_targets(targets)
    rig.advance(3.0)
    d = rig.data
    q_true = d.qpos[rig.ids.limb_qpos]
    g_B = d.xmat[rig.ids.base_body].reshape(3, 3).T @ G_W
    q_model = sagged_posture_rad(CFG.robot, targets, g_B)
    assert np.degrees(q_true - targets)[1] == pytest.approx(1.45, abs=0.1)
    np.testing.assert_allclose(np.degrees(q_model), np.degrees(q_true), atol=1e-5)


def test_compensated_com_is_the_sagged_payloads():
    """After set_limb_posture(crouch), the controller's payload CoM in S is the testbed's
    true payload CoM with the limbs settled in the crouch under 1 g (to 2 um; at the commanded
    crouch, no sag, it is 0.57 mm off along z_S)."""
    rig = SimRig(CFG)
    rig.reset(default_start(CFG))
    rig.set_limb_targets(CROUCH)
    rig.advance(3.0)
    m, d = rig.model, rig.data
    mujoco.mj_forward(m, d)
    site = m.site("ft_site").id
    R, p = d.site_xmat[site].reshape(3, 3), d.site_xpos[site]
    com_S_true = R.T @ (d.subtree_com[rig.ids.base_body] - p)
    ctl = EmulationController(CFG)
    ctl.hold(rig.arm.read().q_rad)
    ctl.set_limb_posture(CROUCH)
    np.testing.assert_allclose(ctl.payload.com_S, com_S_true, atol=2e-6)

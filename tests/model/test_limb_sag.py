"""The limbs' 1 g sag on the testbed from the model (app.model.astro.sagged_posture_rad)
against the simulated testbed's settled servos (MuJoCo), and the payload CoM the emulation
controller compensates at a commanded posture (app.control.emulation.set_limb_posture):
with the servos' gravity compensation off (robot.limbs.gravity_compensation) and on
(app.sim.limb_gravity: the limbs hold their targets as in the emulated gravity)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from app.config import Config, with_values
from app.control.emulation import EmulationController
from app.control.wrench import G_W
from app.maths.rotations import matrix_to_quat, rot_x, rot_y, rot_z
from app.model.astro import Astro, limb_gravity_torques, sagged_posture_rad
from app.model.limb_gravity import limb_load_gravity_W, servo_gravity_W
from app.model.start_pose import default_start
from app.sim.reference import ReferenceWorld
from app.sim.testbed import SimRig

CFG = with_values(Config(), {"robot.limbs.gravity_compensation": False})
"""The testbed without the servos' gravity compensation: the limbs sag under 1 g."""
COMP = Config()
"""The default: the limb servos cancel 1 g less the emulated gravity."""
EROS = with_values(COMP, {"controller.gravity.preset": "eros"})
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


def test_gravity_torques_are_mujocos_at_any_posture_and_attitude():
    """The closed form Q(q, g_B) equals minus MuJoCo's bias force on the limb joints of a
    still free-floating ASTRO in 1 g, for random postures and attitudes (to 1e-9 N m)."""
    world = ReferenceWorld(CFG, 0.0, np.zeros(3))
    m, d = world.model, world.data
    m.opt.gravity[:] = G_W
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, 18)
        rpy = rng.uniform(-np.pi, np.pi, 3)
        R = rot_z(rpy[2]) @ rot_y(rpy[1]) @ rot_x(rpy[0])
        world.reset(np.zeros(3), matrix_to_quat(R), np.zeros(6), q)
        np.testing.assert_allclose(
            limb_gravity_torques(CFG.robot, q, R.T @ G_W),
            -d.qfrc_bias[world.ids.limb_dofs],
            atol=1e-9,
        )


def _settled(cfg: Config, targets: np.ndarray) -> tuple[SimRig, np.ndarray]:
    rig = SimRig(cfg)
    rig.reset(default_start(cfg))
    rig.set_limb_targets(targets)
    rig.advance(3.0)
    return rig, rig.data.qpos[rig.ids.limb_qpos].copy()


def _feet_B(q: np.ndarray) -> np.ndarray:
    a = Astro(CFG.robot)
    return np.array([a.limb_fk(i, q[3 * i : 3 * i + 3]) for i in range(a.n_limbs)])


def test_compensated_limbs_hold_their_targets_in_1g():
    """With the servos' gravity compensation, the testbed's limbs settle where the model
    says they sag under the gravity left to them (the emulated micro-g: sagged_posture_rad
    under limb_load_gravity_W, to 1e-9 deg), i.e. on their targets: the crouched feet
    within 0.1 um of where the commanded crouch puts them, against 4.64 mm without."""
    assert servo_gravity_W(COMP)[2] == pytest.approx(-(9.80665 - 9.80665e-6))
    for targets in (REST, CROUCH):
        rig, q = _settled(COMP, targets)
        g_B = rig.data.xmat[rig.ids.base_body].reshape(3, 3).T @ limb_load_gravity_W(COMP)
        model = sagged_posture_rad(COMP.robot, targets, g_B)
        np.testing.assert_allclose(np.degrees(q), np.degrees(model), atol=1e-9)
        assert np.abs(_feet_B(q) - _feet_B(targets)).max() < 1e-7
    _, q_off = _settled(CFG, CROUCH)
    drop = np.linalg.norm(_feet_B(q_off) - _feet_B(CROUCH), axis=1)
    assert drop.min() > 4.6e-3 and drop.max() < 4.7e-3


def test_compensation_leaves_the_emulated_gravity_on_the_limbs():
    """Emulating Eros (6e-3 m/s^2), the servos cancel 1 g less Eros's gravity: the limbs
    carry Eros's weight (model and testbed to 1e-9 deg), a sag of 6e-3 / 9.81 of the 1 g
    one (to 2 %: the 1 g sag of 1.5 deg shortens the arm of its own torque)."""
    np.testing.assert_allclose(limb_load_gravity_W(EROS), [0.0, 0.0, -6e-3], atol=1e-15)
    rig, q = _settled(EROS, CROUCH)
    _, q_1g = _settled(CFG, CROUCH)
    g_B = rig.data.xmat[rig.ids.base_body].reshape(3, 3).T @ limb_load_gravity_W(EROS)
    np.testing.assert_allclose(
        np.degrees(q), np.degrees(sagged_posture_rad(EROS.robot, CROUCH, g_B)), atol=1e-9
    )
    ratio = (q - CROUCH)[1] / (q_1g - CROUCH)[1]
    assert ratio == pytest.approx(6e-3 / 9.80665, rel=0.02)


@pytest.mark.parametrize("cfg", [CFG, COMP], ids=["sagging", "compensated"])
def test_compensated_com_is_the_sagged_payloads(cfg: Config):
    """After set_limb_posture(crouch), the controller's payload CoM in S is the testbed's
    true payload CoM with the limbs settled in the crouch (to 2 um): under 1 g without the
    servos' gravity compensation (at the commanded crouch, no sag, it is 0.57 mm off along
    z_S), at the (barely sagged) commanded crouch with it."""
    rig, _ = _settled(cfg, CROUCH)
    m, d = rig.model, rig.data
    mujoco.mj_forward(m, d)
    site = m.site("ft_site").id
    R, p = d.site_xmat[site].reshape(3, 3), d.site_xpos[site]
    com_S_true = R.T @ (d.subtree_com[rig.ids.base_body] - p)
    ctl = EmulationController(cfg)
    ctl.hold(rig.arm.read().q_rad)
    ctl.set_limb_posture(CROUCH)
    np.testing.assert_allclose(ctl.payload.com_S, com_S_true, atol=2e-6)

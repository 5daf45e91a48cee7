"""The controller's mount (flange -> sensor -> base) is the compiled MuJoCo model's."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from app.config import Config, with_values
from app.maths.rotations import rot_x, rot_y
from app.maths.se3 import SE3
from app.model import mjcf
from app.model.mount import R_F_B, mount_from_config
from app.model.pa10 import PA10Kinematics


def _site(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> SE3:
    i = model.site(name).id
    return SE3(data.site_xmat[i].reshape(3, 3).copy(), data.site_xpos[i].copy())


def _body(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> SE3:
    i = model.body(name).id
    return SE3(data.xmat[i].reshape(3, 3).copy(), data.xpos[i].copy())


@pytest.mark.parametrize("payload", ["astro", "probe"])
@pytest.mark.parametrize("pose", ["home", "bent"])
def test_controller_mount_is_the_compiled_models(payload, pose):
    """T_F_B and T_F_S of the controller's mount equal the compiled testbed's flange -> base
    body and flange -> ft_site transforms (to 1e-9), at home and in a bent arm pose."""
    cfg = with_values(Config(), {"robot.payload": payload, "robot.mount_length_m": 0.05})
    model = mjcf.testbed_model(cfg)
    data = mujoco.MjData(model)
    q = np.radians(cfg.arm.home_deg)
    if pose == "bent":
        q = q + np.array([0.3, -0.2, 0.4, 0.25, -0.5, 0.35, 0.7])
    data.qpos[:7] = q
    mujoco.mj_kinematics(model, data)
    T_W_F = _site(model, data, "flange")
    fk = PA10Kinematics.from_config(cfg.arm).fk(q)
    np.testing.assert_allclose(fk.R, T_W_F.R, atol=1e-9)
    mount = mount_from_config(cfg)
    T_F_B = T_W_F.inverse() @ _body(model, data, "astro_base")
    T_F_S = T_W_F.inverse() @ _site(model, data, "ft_site")
    np.testing.assert_allclose(mount.T_F_B.R, T_F_B.R, atol=1e-9)
    np.testing.assert_allclose(mount.T_F_B.p, T_F_B.p, atol=1e-9)
    np.testing.assert_allclose(mount.T_F_S.R, T_F_S.R, atol=1e-9)
    np.testing.assert_allclose(mount.T_F_S.p, T_F_S.p, atol=1e-9)


def test_base_is_half_a_turn_about_y():
    """R_F_B is Ry(pi) (B level when the flange points down at home), not Rx(pi): the two
    differ by half a turn about z."""
    np.testing.assert_allclose(R_F_B, rot_y(np.pi), atol=1e-12)
    assert not np.allclose(R_F_B, rot_x(np.pi), atol=1e-3)

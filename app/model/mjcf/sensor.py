"""The F/T sensor between the flange and the payload, and its force/torque readings.

Body ``ft_sensor`` (a gravity-compensated cylinder, ``sensor.height_m`` along F's z) is bolted
to the flange: its frame is the flange site's. The payload's base B hangs
``robot.mount_length_m`` beyond the tool face, turned as :data:`app.model.mount.R_F_B` says
(the controller's mount is built from the same constants).
Site ``ft_site`` is the tool face (frame S) on the payload side, so MuJoCo's ``force`` /
``torque`` sensors ``ft_force`` / ``ft_torque`` read the sensor's action on the payload
about S, in S.
"""

from __future__ import annotations

import mujoco
import numpy as np

from app.config import Config
from app.maths.rotations import matrix_to_quat
from app.model import astro
from app.model.mjcf.common import GEOM, add_marker, add_shape, set_inertial
from app.model.mount import R_F_B, R_F_S

SENSOR_RGBA = (0.75, 0.75, 0.78, 1.0)


def quat_S_B() -> np.ndarray:
    """Orientation of the robot base B in the sensor frame S (w, x, y, z)."""
    return matrix_to_quat(R_F_S.T @ R_F_B)


def quat_B_S() -> np.ndarray:
    """Orientation of the sensor frame S in the robot base B (w, x, y, z)."""
    return matrix_to_quat(R_F_B.T @ R_F_S)


def add_sensor_body(flange: mujoco.MjsSite, cfg: Config) -> mujoco.MjsBody:
    """Body ``ft_sensor`` on the flange site's body, at the site's pose. Returns it."""
    sen = cfg.sensor
    r_s = sen.diameter_m / 2
    body = flange.parent.add_body(name="ft_sensor", pos=flange.pos, quat=flange.quat, gravcomp=1.0)
    inertia = np.diag(astro.cylinder_inertia(sen.mass_kg, r_s, sen.height_m)[[1, 2, 0]])
    set_inertial(body, sen.mass_kg, np.array([0.0, 0.0, sen.height_m / 2]), inertia)
    add_shape(
        body, GEOM.mjGEOM_CYLINDER, [r_s], SENSOR_RGBA, fromto=np.r_[0, 0, 0, 0, 0, sen.height_m]
    )
    return body


def base_pos_S(cfg: Config) -> np.ndarray:
    """Origin of B in the sensor body's frame [m] (tool face plus mount) -> (3,)."""
    return np.array([0.0, 0.0, cfg.sensor.height_m + cfg.robot.mount_length_m])


def add_wrench_sensors(spec: mujoco.MjSpec, base: mujoco.MjsBody, cfg: Config) -> None:
    """Site ``ft_site`` (frame S, in B's body) and the sensors ``ft_force``, ``ft_torque``."""
    tool_face_B = np.array([0.0, 0.0, cfg.robot.mount_length_m])
    add_marker(base, "ft_site", tool_face_B, quat_B_S(), 0.005)
    kinds = mujoco.mjtSensor
    for name, kind in (("ft_force", kinds.mjSENS_FORCE), ("ft_torque", kinds.mjSENS_TORQUE)):
        spec.add_sensor(
            name=name,
            type=kind,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname="ft_site",
        )

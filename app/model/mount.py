"""The fixed chain flange F -> sensor S -> robot base B, in one place.

The F/T sensor is bolted to the flange; its tool face (frame S, same orientation as F, z
pointing away from the arm) is ``sensor.height_m`` along F's z. The robot base B hangs
``robot.mount_length_m`` further on, turned over so that B's z points back at the sensor
(up, when the flange points down): R_F_B = Ry(pi), so that B is level (R_W_B = I) when the
flange points down at home. :data:`R_F_S` and :data:`R_F_B` are the one source of these
rotations: the controller's :class:`Mount` and the MuJoCo models (app.model.mjcf.sensor) are
both built from them.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from app.config import Config
from app.maths.se3 import SE3

R_F_S = np.eye(3)
"""Orientation of the sensor tool face S on the flange F (bolted on, same axes)."""
R_F_B = np.diag([-1.0, 1.0, -1.0])
"""Orientation of the robot base B on the flange F: Ry(pi), half a turn about y (exact)."""
R_F_S.setflags(write=False)
R_F_B.setflags(write=False)


class MountPoses(NamedTuple):
    """Flange, sensor and robot-base poses in W for one arm pose."""

    T_W_F: SE3
    """Flange F in W."""
    T_W_S: SE3
    """Sensor tool face S in W."""
    T_W_B: SE3
    """Robot base B (the emulated body's origin, the tracked tip) in W."""

    @property
    def p_W_F(self) -> np.ndarray:
        """(3,) flange origin in W [m]."""
        return self.T_W_F.p

    @property
    def p_W_B(self) -> np.ndarray:
        """(3,) B's origin in W [m]."""
        return self.T_W_B.p


class ArmPoses(Protocol):
    """What reads an arm pose's frames: :class:`MountPoses`, or the compiled front end's
    (:class:`app.control.compiled_cycle.FrontEnd`, each pose built when first read)."""

    @property
    def T_W_F(self) -> SE3: ...

    @property
    def T_W_S(self) -> SE3: ...

    @property
    def T_W_B(self) -> SE3: ...

    @property
    def p_W_F(self) -> np.ndarray: ...

    @property
    def p_W_B(self) -> np.ndarray: ...


class Mount(NamedTuple):
    """The rigid transforms from the flange to the sensor and to the robot base."""

    T_F_S: SE3
    """Sensor tool face S in F."""
    T_F_B: SE3
    """Robot base B in F."""

    def poses(self, T_W_F: SE3) -> MountPoses:
        """Sensor and base poses in W from the flange pose."""
        return MountPoses(T_W_F, T_W_F @ self.T_F_S, T_W_F @ self.T_F_B)


def mount_from_config(cfg: Config) -> Mount:
    """Flange-to-sensor and flange-to-base transforms for this configuration."""
    h_s = cfg.sensor.height_m
    return Mount(
        T_F_S=SE3(R_F_S.copy(), np.array([0.0, 0.0, h_s])),
        T_F_B=SE3(R_F_B.copy(), np.array([0.0, 0.0, h_s + cfg.robot.mount_length_m])),
    )


def payload_in_sensor_frame(cfg: Config) -> tuple[float, np.ndarray]:
    """Payload mass [kg] and centre of mass in S [m]: controller.compensation's values where
    set (e.g. from `mgemu calibrate`), else the robot model's."""
    from app.model.astro import payload_properties

    comp = cfg.controller.compensation
    props = payload_properties(cfg.robot)
    mount = mount_from_config(cfg)
    com_S = mount.T_F_S.inverse().apply(mount.T_F_B.apply(props.com_B))
    mass = comp.payload_mass_kg if comp.payload_mass_kg is not None else props.mass_kg
    if comp.payload_com_S_m is not None:
        com_S = np.asarray(comp.payload_com_S_m, dtype=float)
    return float(mass), com_S

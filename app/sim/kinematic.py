r"""A kinematic rig: the cheap test double beside :class:`app.sim.testbed.SimRig`.

No physics engine: the arm's joints follow their velocity commands exactly (one cycle of
command latency, ``q += qd dt``, clipped to the joint limits); the robot is rigid at its
rest posture, and the table pushes each foot with a linear spring-damper along its normal
(``surface.stiffness_N_m``, ``surface.damping_Ns_m``). The F/T sensor reads, quasi-statically,
what the payload hangs on it::

    F_S = R_W_S^T (m g + sum_i f_i + f_ext),   T_S = sum_j r_j,S x F_j,S

(weight at the centre of mass, foot forces at the feet, the test push at B); the payload's
own inertial force is left out. It is what upkie's ``MockBackend`` is to its simulators:
the console, the engine and the contract tests run on it in milliseconds, through the
same :class:`app.types.rig.Rig` protocol as the MuJoCo testbed and the real drivers.
"""

from __future__ import annotations

import math

import numpy as np

from app.config import G_EARTH, Config
from app.control.ik import DifferentialIK
from app.maths.rotations import matrix_to_quat, rot_y
from app.maths.se3 import SE3
from app.model import astro
from app.model.mount import mount_from_config, payload_in_sensor_frame
from app.model.pa10 import PA10Kinematics
from app.types.rig import ArmState, DriverHealth, RigTruth, WrenchSample
from app.types.telemetry import BodyTruth


class KinematicArm:
    """Joints that integrate their velocity commands exactly."""

    def __init__(self, rig: KinematicRig) -> None:
        self._rig = rig
        self.qd_cmd = np.zeros(7)

    def read(self) -> ArmState:
        r = self._rig
        return ArmState(r.t_s, r.q.copy(), r.qd.copy(), r.cycle)

    def command(self, qd_rad_s: np.ndarray) -> None:
        self.qd_cmd = np.asarray(qd_rad_s, dtype=float).reshape(7).copy()

    def stop(self) -> None:
        self.qd_cmd = np.zeros(7)

    def brake(self) -> None:
        """No brakes to model: hold, as stop()."""
        self.stop()

    def release_blocker(self) -> str | None:
        return None


class KinematicSensor:
    """The quasi-static wrench of the payload, one sample per cycle."""

    def __init__(self, rig: KinematicRig) -> None:
        self._rig = rig

    def read(self) -> WrenchSample | None:
        r = self._rig
        return WrenchSample(r.t_s, r.wrench_S.copy(), r.cycle)

    def tare(self) -> None:
        """No device bias to take."""


class KinematicRig:
    """Arm kinematics + a rigid robot on a spring table (see the module docstring)."""

    simulated = True

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.dt = cfg.loop.dt
        self.kin = PA10Kinematics.from_config(cfg.arm)
        self._ik = DifferentialIK.from_config(cfg.arm)
        self._mount = mount_from_config(cfg)
        self._mass_kg, self._com_S = payload_in_sensor_frame(cfg)
        self._q_min, self._q_max = self._ik.q_min, self._ik.q_max
        rc = cfg.robot
        if rc.payload == "probe":
            self._feet_B = np.array([[0.0, 0.0, -astro.PROBE_LENGTH_M]])
            self._foot_radius_m = rc.probe_radius_m
            self._q_limbs = np.zeros(0)
        else:
            self._feet_B = astro.Astro(rc).rest_feet_B()
            self._foot_radius_m = rc.limbs.foot_radius_m
            self._q_limbs = astro.rest_posture_rad(rc)
        s = cfg.surface
        self._normal_W = rot_y(math.radians(s.tilt_deg))[:, 2]
        self._top_W = np.array([s.center_m[0], s.center_m[1], s.height_m])
        self._k_N_m = s.stiffness_N_m
        self._c_Ns_m = s.damping_Ns_m
        self.arm = KinematicArm(self)
        self.sensor = KinematicSensor(self)
        self._wrench_ext_W = np.zeros(6)
        self.q = np.radians(cfg.arm.home_deg)
        self.reset_state()

    # ------------------------------------------------------------------ Rig protocol
    def reset(self, p_B_W_start: np.ndarray) -> None:
        """Arm placed (IK) so B is at p_B_W_start [m], level; still; time 0."""
        q0 = np.radians(self.cfg.arm.home_deg)
        T_W_B = SE3(np.eye(3), np.asarray(p_B_W_start, float))
        self.q = self._ik.position_ik(q0, T_W_B, self._mount.T_F_B)
        self.reset_state()

    def reset_state(self) -> None:
        self.qd = np.zeros(7)
        self.arm.stop()
        self.t_s, self.cycle = 0.0, 0
        self._p_feet_prev_W: np.ndarray | None = None
        self._update_outputs()

    def start(self) -> None:
        """Nothing to open."""

    def advance(self, dt_s: float) -> float:
        n = max(1, int(round(dt_s / self.dt)))
        for _ in range(n):
            self.qd = self.arm.qd_cmd.copy()
            self.q = np.clip(self.q + self.qd * self.dt, self._q_min, self._q_max)
            self.cycle += 1
            self.t_s = self.cycle * self.dt
            self._update_outputs()
        return self.t_s

    def apply_external_wrench_W(self, wrench_W: np.ndarray) -> bool:
        self._wrench_ext_W = np.asarray(wrench_W, dtype=float).reshape(6).copy()
        return True

    def set_limb_targets(self, q_rad: np.ndarray) -> bool:
        """Not supported: the kinematic rig's payload is one rigid body (no limb servos)."""
        return False

    def health(self) -> DriverHealth:
        return DriverHealth.healthy()

    def truth(self) -> RigTruth:
        return self._truth

    def close(self) -> None:
        self.arm.stop()

    # ------------------------------------------------------------------ the model
    def _update_outputs(self) -> None:
        poses = self._mount.poses(self.kin.fk(self.q))
        R_W_B, p_B_W = poses.T_W_B.R, poses.T_W_B.p
        R_W_S, p_S_W = poses.T_W_S.R, poses.T_W_S.p
        p_feet_W = poses.T_W_B.apply(self._feet_B)
        prev = self._p_feet_prev_W
        v_feet_W = np.zeros_like(p_feet_W) if prev is None else (p_feet_W - prev) / self.dt
        self._p_feet_prev_W = p_feet_W
        n = self._normal_W
        depth = self._foot_radius_m - (p_feet_W - self._top_W) @ n  # (n_feet,) [m]
        push = np.where(depth > 0.0, self._k_N_m * depth - self._c_Ns_m * (v_feet_W @ n), 0.0)
        f_feet_W = np.maximum(push, 0.0)[:, None] * n  # the table only pushes
        com_W = p_S_W + R_W_S @ self._com_S
        weight_W = np.array([0.0, 0.0, -self._mass_kg * G_EARTH])
        f_ext, tau_ext = self._wrench_ext_W[:3], self._wrench_ext_W[3:]
        force_W = weight_W + f_feet_W.sum(axis=0) + f_ext
        torque_W = (
            np.cross(com_W - p_S_W, weight_W)
            + np.cross(p_feet_W - p_S_W, f_feet_W).sum(axis=0)
            + np.cross(p_B_W - p_S_W, f_ext)
            + tau_ext
        )
        self.wrench_S = np.concatenate([R_W_S.T @ force_W, R_W_S.T @ torque_W])
        v_B_W = np.zeros(3) if prev is None else v_feet_W.mean(axis=0)
        self._truth = RigTruth(
            robot=BodyTruth(
                p_B_W=p_B_W,
                quat_W_B=matrix_to_quat(R_W_B),
                twist_B_W=np.concatenate([v_B_W, np.zeros(3)]),
                q_limbs_rad=self._q_limbs.copy(),
                foot_force_W=f_feet_W,
                com_W=com_W,
                vcom_W=v_B_W,
            ),
            q_arm_rad=self.q.copy(),
            p_feet_W=p_feet_W,
        )

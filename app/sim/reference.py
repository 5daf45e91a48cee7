"""The reference world: the robot truly free-floating in the emulated gravity (MuJoCo).

Same robot, table, time step and contact parameters as the testbed, but no arm and no
sensor: B is on a free joint, gravity is ``controller.gravity.g_m_s2``. An extra point mass
at B's origin stands for the emulator's virtual mass (the caller picks it: virtual mass minus
the robot's own, :func:`app.model.emulated.emulated_body`); a negative one is taken off the
robot's base, so the world's robot has the virtual mass m itself.
:func:`app.sim.truth.read_body_truth` (:class:`~app.sim.truth.TruthReader`) is shared
with the testbed.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from app.config import Config
from app.errors import EmulatorError
from app.maths.rotations import quat_to_matrix
from app.model import mjcf
from app.model.astro import payload_properties
from app.sim.truth import TruthReader
from app.types.telemetry import BodyTruth

EXTRA_MASS_TOL_KG = 1e-9
"""Below this the compiled robot's mass equals the model's (rounding): no extra mass."""


@dataclass(frozen=True)
class RobotIds:
    """Indices of the robot's parts in a compiled model."""

    base_body: int
    foot_geoms: np.ndarray
    """(n_feet,) geom ids of foot1..footN."""
    table_geom: int
    limb_qpos: np.ndarray
    """(n_limbs * 3,) qpos addresses of the limb joints."""
    limb_dofs: np.ndarray
    extra_mass_kg: float
    """Point mass at B's origin added to the robot (< 0: taken off its base) [kg]."""
    limb_servos: np.ndarray
    """(n_limbs * 3,) actuator ids of the limb servos, in limb_qpos order (none: empty)."""

    @staticmethod
    def of(model: mujoco.MjModel, cfg: Config) -> RobotIds:
        """Look the names up in a model built by app.model.mjcf."""
        feet = [model.geom(f"foot{i + 1}").id for i in range(mjcf.n_feet(cfg))]
        joints = []
        if cfg.robot.payload == "astro":
            for i in range(cfg.robot.limbs.count):
                joints += [model.joint(f"limb{i + 1}_{n}").id for n in ("yaw", "pitch", "knee")]
        base = model.body("astro_base").id
        extra = float(model.body_subtreemass[base]) - payload_properties(cfg.robot).mass_kg
        servos = [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{model.joint(j).name}_servo")
            for j in joints
        ]
        return RobotIds(
            base_body=base,
            foot_geoms=np.array(feet, dtype=int),
            table_geom=model.geom("table").id,
            limb_qpos=np.array([model.jnt_qposadr[j] for j in joints], dtype=int),
            limb_dofs=np.array([model.jnt_dofadr[j] for j in joints], dtype=int),
            extra_mass_kg=extra if abs(extra) > EXTRA_MASS_TOL_KG else 0.0,
            limb_servos=np.array([a for a in servos if a >= 0], dtype=int),
        )

    def limb_controls(self, model: mujoco.MjModel, q_rad: np.ndarray) -> np.ndarray:
        """Servo controls (offsets from the rest posture, clipped to the joint limits) that
        hold the limb joints at targets q_rad (..., 3 n_limbs) [rad] -> (..., 3 n_limbs)."""
        q = np.asarray(q_rad, dtype=float)
        if q.shape[-1:] != self.limb_servos.shape:
            raise EmulatorError(f"limb targets: {self.limb_servos.size} values, got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise EmulatorError(f"limb targets must be finite, got {q}")
        a = self.limb_servos
        u = q - model.actuator_biasprm[a, 0] / model.actuator_gainprm[a, 0]
        return np.clip(u, model.actuator_ctrlrange[a, 0], model.actuator_ctrlrange[a, 1])


def set_limb_targets(
    model: mujoco.MjModel, data: mujoco.MjData, ids: RobotIds, q_rad: np.ndarray
) -> bool:
    """Limb servo targets q_rad (3 n_limbs,) [rad], held until changed; False when the
    model has no limb servos (the probe)."""
    if ids.limb_servos.size == 0:
        return False
    data.ctrl[ids.limb_servos] = ids.limb_controls(model, q_rad)
    return True


def apply_wrench_at_origin(data: mujoco.MjData, body: int, wrench_W: np.ndarray) -> None:
    """Apply a wrench (force [N], torque [N m]) acting at a body's frame origin, in W."""
    f, tau = wrench_W[:3], wrench_W[3:]
    data.xfrc_applied[body, :3] = f
    data.xfrc_applied[body, 3:] = tau + np.cross(data.xpos[body] - data.xipos[body], f)


class ReferenceWorld:
    """The payload free-floating over the table in the emulated gravity."""

    def __init__(self, cfg: Config, extra_mass_kg: float, extra_inertia_diag: np.ndarray) -> None:
        """extra_mass_kg [kg], extra_inertia_diag (3,) [kg m^2]: welded at B's origin."""
        self.cfg = cfg
        inertia = np.asarray(extra_inertia_diag, dtype=float)
        self._extra = (float(extra_mass_kg), inertia)
        self.model = mjcf.reference_model(cfg, extra_mass_kg, inertia)
        self.data = mujoco.MjData(self.model)
        self.ids = RobotIds.of(self.model, cfg)
        self._free_qpos = self.model.jnt_qposadr[self.model.joint("astro_free").id]
        self._free_dof = self.model.jnt_dofadr[self.model.joint("astro_free").id]
        self._h = self.model.opt.timestep
        self._wrench_ext_W = np.zeros(6)
        self._truth = TruthReader(self.model, self.data, self.ids)

    def spec(self) -> mujoco.MjSpec:
        """A fresh spec of the world's model (:func:`app.model.mjcf.reference_spec`)."""
        return mjcf.reference_spec(self.cfg, *self._extra)

    def reset(
        self,
        p_B_W: np.ndarray,
        quat_W_B: np.ndarray,
        twist_B_W: np.ndarray,
        q_limbs_rad: np.ndarray | None = None,
    ) -> None:
        """Place B [m, (w,x,y,z)] with twist (v of B's origin, omega) in W [m/s, rad/s].

        Limbs at the rest posture, or at q_limbs_rad [rad], moving with the base.
        """
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)  # qpos0: limbs at rest posture
        quat = np.asarray(quat_W_B, dtype=float)
        quat = quat / np.linalg.norm(quat)
        d.qpos[self._free_qpos : self._free_qpos + 3] = p_B_W
        d.qpos[self._free_qpos + 3 : self._free_qpos + 7] = quat
        if q_limbs_rad is not None:
            d.qpos[self.ids.limb_qpos] = q_limbs_rad
        twist = np.asarray(twist_B_W, dtype=float)
        d.qvel[self._free_dof : self._free_dof + 3] = twist[:3]  # world frame
        omega_B = quat_to_matrix(quat).T @ twist[3:]  # the free joint takes it in B
        d.qvel[self._free_dof + 3 : self._free_dof + 6] = omega_B
        mujoco.mj_forward(m, d)

    def apply_external_wrench_W(self, wrench_W: np.ndarray) -> None:
        """External push (force [N], torque [N m]) at B's origin, in W, until changed."""
        self._wrench_ext_W = np.asarray(wrench_W, dtype=float).reshape(6).copy()
        if not self._wrench_ext_W.any():
            self.data.xfrc_applied[self.ids.base_body] = 0.0

    def set_limb_targets(self, q_rad: np.ndarray) -> bool:
        """Limb servo targets (3 n_limbs,) [rad], held until changed (False: the probe)."""
        return set_limb_targets(self.model, self.data, self.ids, q_rad)

    def step(self, dt_s: float) -> float:
        """Advance by dt_s (a whole number of physics steps); return sim time [s]."""
        n = int(round(dt_s / self._h))
        if n < 1 or abs(n * self._h - dt_s) > 1e-9:
            raise EmulatorError(
                f"ReferenceWorld.step({dt_s}): dt must be a multiple of the physics step "
                f"{self._h} s"
            )
        push = self._wrench_ext_W.any()
        for _ in range(n):
            if push:
                apply_wrench_at_origin(self.data, self.ids.base_body, self._wrench_ext_W)
            mujoco.mj_step(self.model, self.data)
        return float(self.data.time)

    def truth(self) -> BodyTruth:
        """Ground truth of the free-floating robot."""
        return self._truth.read()

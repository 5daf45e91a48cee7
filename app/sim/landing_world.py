r"""The reference world of one configuration, read out for batched landings.

:class:`LandingWorld` is the builder's reference world plus read-outs: each foot's and the
hull's contact force on the table, the emulated body's centre-of-mass velocity, and the
wrench the robot puts on the welded virtual mass, which is what the testbed's F/T sensor
would carry (with the payload's 1 g weight added). :meth:`LandingWorld.variant` copies the
compiled model with another surface tilt, friction and gravity (checked equal to a model
built with those values). The robot is placed by
:meth:`app.sim.reference.ReferenceWorld.reset`.

A :class:`LandingCase` is given in the surface frame G (z along the table normal, x down
the slope): attitude :math:`R_{WB} = R_y(\theta) R_x(\text{roll}) R_y(\text{pitch})`,
velocity of B :math:`R_y(\theta)\,(v_t, 0, -v_n)`, spin ``yaw_rate`` about the normal.
"""

from __future__ import annotations

import copy
import json
import threading
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from app.config import G_EARTH, Config
from app.errors import EmulatorError
from app.maths.rotations import matrix_to_quat, rot_x, rot_y
from app.model import astro, mjcf
from app.model.emulated import check_reference_body, emulated_body
from app.sim.reference import ReferenceWorld

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
START_CLEARANCE_M = 1e-3
"""Gap between the robot's lowest point and the table at the start [m]."""
_CONTACT_FORCE_NET = (2, 3, 1)
"""intprm of a MuJoCo contact sensor: data = force, reduce = netforce, one contact."""


@dataclass(frozen=True)
class LandingCase:
    """One landing's initial condition, in the surface frame G."""

    approach_velocity_m_s: float
    """Speed toward the surface along its normal [m/s]."""
    tangential_velocity_m_s: float
    """Speed along the surface's x axis (down the slope for tilt > 0) [m/s]."""
    roll_deg: float
    pitch_deg: float
    """Attitude of B relative to the surface [deg] (0, 0: body parallel to it)."""
    yaw_rate_rad_s: float
    """Spin about the surface normal [rad/s]."""
    tilt_deg: float
    """Surface tilt about W's y axis [deg]."""
    friction: float
    """Coulomb friction of feet and table [-]."""
    gravity_m_s2: float
    """Gravity magnitude, along -z of W [m/s^2]."""

    def attitude_W_B(self) -> np.ndarray:
        """R_W_B (3, 3) at the start."""
        return (
            rot_y(np.radians(self.tilt_deg))
            @ rot_x(np.radians(self.roll_deg))
            @ rot_y(np.radians(self.pitch_deg))
        )

    def twist_W(self) -> np.ndarray:
        """(6,) velocity of B's origin and angular velocity, in W [m/s, rad/s]."""
        r_w_g = rot_y(np.radians(self.tilt_deg))
        v = r_w_g @ np.array([self.tangential_velocity_m_s, 0.0, -self.approach_velocity_m_s])
        return np.r_[v, self.yaw_rate_rad_s * r_w_g[:, 2]]


_WORLDS: dict[str, LandingWorld] = {}
"""Reference worlds already built in this process, by configuration (:func:`landing_world`)."""
_WORLDS_KEPT = 16
"""How many configurations' worlds :func:`landing_world` keeps."""


def landing_world(cfg: Config) -> LandingWorld:
    """The configuration's LandingWorld, built on first use and kept: its models are only
    read once compiled (rollouts take their own MjData), so every landing search and plan
    preview of one configuration shares them."""
    key = json.dumps(cfg.model_dump(mode="json"), sort_keys=True)
    world = _WORLDS.get(key)
    if world is None:
        if len(_WORLDS) >= _WORLDS_KEPT:
            _WORLDS.clear()
        world = _WORLDS[key] = LandingWorld(cfg)
    return world


def surface_normal_W(tilt_deg: float) -> np.ndarray:
    """Unit normal of the table top in W -> (3,)."""
    return rot_y(np.radians(tilt_deg))[:, 2]


class LandingWorld:
    """The reference world of one configuration, read out for batched landings."""

    def __init__(self, cfg: Config) -> None:
        body = emulated_body(cfg)
        check_reference_body(cfg, body)
        self.cfg = cfg
        self.body = body
        self.placer = ReferenceWorld(cfg, body.extra_mass_kg, body.extra_inertia_diag)
        self.n_feet = mjcf.n_feet(cfg)
        self.model = self.spec().compile()
        ref = self.placer.model
        if mujoco.mj_stateSize(ref, STATE_SPEC) != mujoco.mj_stateSize(self.model, STATE_SPEC):
            raise EmulatorError("LandingWorld: the read-out model's state differs from the world's")
        m = self.model
        self._free_q = int(m.jnt_qposadr[m.joint("astro_free").id])
        self._free_v = int(m.jnt_dofadr[m.joint("astro_free").id])
        self._table_body = m.body("table_top").id
        self._surface_site = m.site("surface").id
        self._friction_geoms = np.array(
            [m.geom("table").id] + [m.geom(f"foot{i + 1}").id for i in range(self.n_feet)]
        )
        self._sens = {s: (m.sensor(s).adr[0], m.sensor(s).dim[0]) for s in self._sensor_names()}
        props = astro.payload_properties(cfg.robot)
        self._payload_mass = float(props.mass_kg)
        self._payload_com_B = np.asarray(props.com_B, dtype=float)
        self._site_B = np.array([0.0, 0.0, cfg.robot.mount_length_m])
        self._flange_B = np.array([0.0, 0.0, cfg.sensor.height_m + cfg.robot.mount_length_m])
        self._placing = threading.Lock()

    # ------------------------------------------------------------------ the model

    def _sensor_names(self) -> list[str]:
        names = [f"contact_foot{i + 1}" for i in range(self.n_feet)] + ["vcom"]
        if self.cfg.robot.payload == "astro":
            names.append("contact_hull")
        return names + (["ft_force", "ft_torque"] if self.body.extra_mass_kg > 0 else [])

    def spec(self) -> mujoco.MjSpec:
        """A fresh spec of the model: the builder's reference world plus the read-out
        sensors."""
        cfg, b = self.cfg, self.body
        spec = mjcf.reference_spec(cfg, b.extra_mass_kg, np.asarray(b.extra_inertia_diag))
        geom, body = mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_BODY
        contact = mujoco.mjtSensor.mjSENS_CONTACT
        feet = [f"foot{i + 1}" for i in range(self.n_feet)]
        for name in feet + (["body"] if cfg.robot.payload == "astro" else []):
            spec.add_sensor(
                name="contact_hull" if name == "body" else f"contact_{name}",
                type=contact,
                objtype=geom,
                objname=name,
                reftype=geom,
                refname="table",
                intprm=list(_CONTACT_FORCE_NET),
            )
        spec.add_sensor(
            name="vcom",
            type=mujoco.mjtSensor.mjSENS_SUBTREELINVEL,
            objtype=body,
            objname="astro_base",
        )
        if b.extra_mass_kg > 0:
            # The F/T site where the testbed has it: mount_length above B, S = B turned
            # half a turn about y; on the virtual mass, so the sensors read the robot's
            # push on it (the sensor's load) about the site, in S.
            site = spec.body("virtual_mass").add_site(
                name="ft_site",
                pos=[0.0, 0.0, cfg.robot.mount_length_m],
                quat=matrix_to_quat(rot_y(np.pi)).tolist(),
            )
            for name, typ in (
                ("ft_force", mujoco.mjtSensor.mjSENS_FORCE),
                ("ft_torque", mujoco.mjtSensor.mjSENS_TORQUE),
            ):
                spec.add_sensor(
                    name=name, type=typ, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=site.name
                )
        return spec

    def variant(
        self,
        tilt_deg: float,
        friction: float,
        gravity_m_s2: float,
        base: mujoco.MjModel | None = None,
    ) -> mujoco.MjModel:
        """A copy of the model with the table tilted, its friction and gravity changed: the
        three fields the builder sets from surface.tilt_deg, surface.friction and the
        gravity preset (test: equal to the model built with those values). base: a model
        of this world's spec with more sensors (app.sim.cycle_rollout's), the same bodies,
        sites and geoms, to copy instead."""
        m = copy.deepcopy(self.model if base is None else base)
        if base is not None and (base.nbody, base.nsite, base.ngeom) != (
            self.model.nbody,
            self.model.nsite,
            self.model.ngeom,
        ):
            raise EmulatorError("LandingWorld.variant: the base model is not this world's")
        quat = matrix_to_quat(rot_y(np.radians(tilt_deg)))
        m.body_quat[self._table_body] = quat
        m.site_quat[self._surface_site] = quat
        m.geom_friction[self._friction_geoms, 0] = friction
        m.opt.gravity[:] = (0.0, 0.0, -gravity_m_s2)
        mujoco.mj_setConst(m, mujoco.MjData(m))
        return m

    # ------------------------------------------------------------------ start states

    def start_pose(self, case: LandingCase) -> tuple[np.ndarray, np.ndarray]:
        """(p_B_W (3,) [m], R_W_B (3, 3)): B over the table centre, its lowest point
        START_CLEARANCE_M above the table top along the normal."""
        rot = case.attitude_W_B()
        return start_position_W(self.cfg, rot, case.tilt_deg, START_CLEARANCE_M), rot

    def initial_state(self, case: LandingCase) -> np.ndarray:
        """Full physics state of the case at t = 0 (placed by ReferenceWorld.reset)."""
        p, rot = self.start_pose(case)
        return self.state_at(p, matrix_to_quat(rot), case.twist_W())

    def state_at(self, p_B_W: np.ndarray, quat_W_B: np.ndarray, twist_W: np.ndarray) -> np.ndarray:
        """Full physics state with B placed at p_B_W [m], quat_W_B (w, x, y, z), moving with
        twist_W (v of B, omega; W) [m/s, rad/s], limbs at rest (ReferenceWorld.reset; one
        placement at a time: a cached world may serve several threads)."""
        w = self.placer
        with self._placing:
            w.reset(p_B_W, quat_W_B, twist_W)
            state = np.empty(mujoco.mj_stateSize(w.model, STATE_SPEC))
            mujoco.mj_getState(w.model, w.data, state, STATE_SPEC)
        return state

    # ------------------------------------------------------------------ read-outs

    def read(self, state: np.ndarray, sens: np.ndarray) -> dict[str, np.ndarray]:
        """Per step quantities of rolled-out states (..., nstate) and sensors (..., nsens)."""
        nq = self.model.nq
        q0, v0 = 1 + self._free_q, 1 + nq + self._free_v
        p_B, quat = state[..., q0 : q0 + 3], state[..., q0 + 3 : q0 + 7]
        rot = _quat_to_mat(quat)  # (..., 3, 3)
        v_B, w_local = state[..., v0 : v0 + 3], state[..., v0 + 3 : v0 + 6]
        w_W = np.einsum("...ij,...j->...i", rot, w_local)

        def get(name: str) -> np.ndarray:
            adr, dim = self._sens[name]
            return sens[..., adr : adr + dim]

        # The netforce contact sensor gives the force on geom2 (the table); the foot gets -f.
        feet = -np.stack([get(f"contact_foot{i + 1}") for i in range(self.n_feet)], axis=-2)
        hull = (
            -get("contact_hull") if "contact_hull" in self._sens else np.zeros_like(feet[..., 0, :])
        )
        flange_arm = np.einsum("...ij,j->...i", rot, self._flange_B)
        out = {
            "t": state[..., 0],
            "foot_force_W": feet,
            "hull_force_W": hull,
            "vcom_W": get("vcom"),
            "w_W": w_W,
            "flange_W": p_B + flange_arm,
            "v_flange_W": v_B + np.cross(w_W, flange_arm),
            "wrench_S": self._sensor_wrench_S(rot, get),
        }
        return out

    def _sensor_wrench_S(self, rot: np.ndarray, get: Callable[[str], np.ndarray]) -> np.ndarray:
        """The testbed's raw F/T reading: the load on the virtual mass plus the payload's
        weight in 1 g, about the sensor site, in S [N, N m] -> (..., 6)."""
        dyn = (
            np.concatenate([get("ft_force"), get("ft_torque")], axis=-1)
            if "ft_force" in self._sens
            else np.zeros(rot.shape[:-2] + (6,))
        )
        r_w_s = rot @ rot_y(np.pi)
        f_W = np.array([0.0, 0.0, -self._payload_mass * G_EARTH])
        arm_W = np.einsum("...ij,j->...i", rot, self._payload_com_B - self._site_B)
        tau_W = np.cross(arm_W, f_W)
        f_S = np.einsum("...ji,j->...i", r_w_s, f_W)
        tau_S = np.einsum("...ji,...j->...i", r_w_s, tau_W)
        return dyn + np.concatenate([f_S, tau_S], axis=-1)


def _quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """(w, x, y, z) (..., 4) -> rotation matrices (..., 3, 3)."""
    q = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def start_position_W(
    cfg: Config, rot_W_B: np.ndarray, tilt_deg: float, clearance_m: float
) -> np.ndarray:
    """B over the table centre at attitude rot_W_B, its lowest point (a foot or the hull's
    rim) clearance_m above a table top tilted by tilt_deg, along its normal [m] -> (3,)."""
    s = cfg.surface
    points_B, radii = _low_points_B(cfg)
    normal = surface_normal_W(tilt_deg)
    top = np.array([s.center_m[0], s.center_m[1], s.height_m])
    heights = (points_B @ np.asarray(rot_W_B).T) @ normal - radii
    return top + normal * (clearance_m - heights.min())


def _low_points_B(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Points of the robot that may touch first, in B [m] -> (k, 3), and the radius to
    take off each [m] -> (k,): the feet (spheres) and the hull's bottom rim."""
    rob = cfg.robot
    if rob.payload == "probe":
        tip = np.array([[0.0, 0.0, -astro.PROBE_LENGTH_M]])
        return tip, np.array([rob.probe_radius_m])
    feet = astro.Astro(rob).rest_feet_B()
    phi = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)
    rim = np.column_stack(
        [
            rob.body_radius_m * np.cos(phi),
            rob.body_radius_m * np.sin(phi),
            np.full_like(phi, -rob.body_height_m),
        ]
    )
    radii = np.r_[np.full(len(feet), rob.limbs.foot_radius_m), np.zeros(len(rim))]
    return np.vstack([feet, rim]), radii

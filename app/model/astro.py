r"""ASTRO geometry and mass properties (pure numpy, no MuJoCo).

The robot's size, mass and limb layout are not published (FACTS.md); everything here is
generated from :class:`app.config.RobotConfig` and documented as an assumption:

- a solid cylindrical body (``body_radius_m``, ``body_height_m``, ``body_mass_kg``);
- ``limbs.count`` limbs evenly spaced around the rim at mid-height, limb ``i`` pointing
  along azimuth :math:`\phi_i = 2\pi i / n` in B;
- three revolute joints per limb: hip yaw (axis :math:`z_B`), hip pitch and knee (axes
  horizontal and tangential, positive = link tips move down); each link a solid rod of
  radius ``link_radius_m``; a massless foot sphere at the end of the shank;
- the mount between the sensor's tool face and the body top is massless (no config field).

Frame B (robot base): origin at the top centre of the body (where it mounts to the
sensor), :math:`z_B` up towards the sensor when the robot hangs level.

Foot position of limb ``i`` with joint angles :math:`q = (q_0, q_1, q_2)`:

.. math::
   p = h_i + R_z(\phi_i + q_0)\,[L_0 e_x + R_y(q_1)(L_1 e_x + R_y(q_2) L_2 e_x)]

The probe payload (``robot.payload == 'probe'``) is a rigid rod of radius
``probe_radius_m`` and length :data:`PROBE_LENGTH_M` hanging along :math:`-z_B`, with a
sphere tip of the same radius centred at its end; uniform density, total ``probe_mass_kg``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from app.config import RobotConfig
from app.maths.rotations import rot_y, rot_z
from app.maths.se3 import SE3

PROBE_LENGTH_M = 0.2
"""Length of the rigid probe rod [m] (assumption; no config field yet)."""


class PayloadProperties(NamedTuple):
    """Rigid-body properties of everything below the sensor's tool face."""

    mass_kg: float
    """Total mass [kg]."""
    com_B: np.ndarray
    """(3,) centre of mass in B [m]."""
    inertia_com: np.ndarray
    """(3, 3) inertia about the centre of mass, axes of B [kg m^2]."""


class RigidPart(NamedTuple):
    """One rigid part: mass, com and inertia about its com, all in B."""

    name: str
    mass_kg: float
    com_B: np.ndarray
    inertia_com_B: np.ndarray


def cylinder_inertia(mass_kg: float, radius_m: float, length_m: float) -> np.ndarray:
    """Diagonal inertia of a solid cylinder about its com, axis along x [kg m^2] -> (3,)."""
    axial = 0.5 * mass_kg * radius_m**2
    transverse = mass_kg * (3.0 * radius_m**2 + length_m**2) / 12.0
    return np.array([axial, transverse, transverse])


class Astro:
    """Kinematics of the ASTRO limbs in frame B, from a :class:`RobotConfig`."""

    def __init__(self, robot_cfg: RobotConfig) -> None:
        self.cfg = robot_cfg
        limbs = robot_cfg.limbs
        self.n_limbs = limbs.count
        self.lengths_m = np.asarray(limbs.link_lengths_m, dtype=float)
        self.q_rest_rad = np.radians(np.asarray(limbs.posture_deg, dtype=float))
        self.azimuth_rad = 2.0 * np.pi * np.arange(self.n_limbs) / self.n_limbs

    def limb_hip_B(self, i: int) -> np.ndarray:
        """Hip-yaw joint position of limb i in B [m] -> (3,)."""
        r, phi = self.cfg.body_radius_m, self.azimuth_rad[i]
        return np.array([r * np.cos(phi), r * np.sin(phi), -0.5 * self.cfg.body_height_m])

    def link_frames_B(self, i: int, q_limb: np.ndarray) -> list[SE3]:
        """Poses in B of the yaw link, thigh, shank and foot frames of limb i."""
        l0, l1, l2 = self.lengths_m
        ex = np.array([1.0, 0.0, 0.0])
        r0 = rot_z(self.azimuth_rad[i] + q_limb[0])
        p0 = self.limb_hip_B(i)
        r1 = r0 @ rot_y(q_limb[1])
        p1 = p0 + r0 @ (l0 * ex)
        r2 = r1 @ rot_y(q_limb[2])
        p2 = p1 + r1 @ (l1 * ex)
        p3 = p2 + r2 @ (l2 * ex)
        return [SE3(r0, p0), SE3(r1, p1), SE3(r2, p2), SE3(r2, p3)]

    def limb_fk(self, i: int, q_limb: np.ndarray) -> np.ndarray:
        """Foot (sphere centre) position of limb i in B [m] -> (3,)."""
        return self.link_frames_B(i, np.asarray(q_limb, dtype=float))[-1].p

    def limb_jacobian(self, i: int, q_limb: np.ndarray) -> np.ndarray:
        """d(foot position in B) / d(q_limb) -> (3, 3) [m/rad]."""
        yaw, thigh, shank, foot = self.link_frames_B(i, np.asarray(q_limb, dtype=float))
        axes = [np.array([0.0, 0.0, 1.0]), thigh.R[:, 1], shank.R[:, 1]]  # yaw z, pitch y
        links = (yaw, thigh, shank)
        return np.column_stack(
            [np.cross(a, foot.p - T.p) for a, T in zip(axes, links, strict=True)]
        )

    def rest_feet_B(self) -> np.ndarray:
        """Foot positions at the rest posture, in B [m] -> (n, 3)."""
        return np.array([self.limb_fk(i, self.q_rest_rad) for i in range(self.n_limbs)])

    def parts(self, q_limbs_rad: np.ndarray | None = None) -> list[RigidPart]:
        """Body and limb links as rigid parts in B, limbs at the rest posture or at
        q_limbs_rad (3 n_limbs,) [rad] (limb 1 yaw, pitch, knee, limb 2, ...)."""
        cfg, limbs = self.cfg, self.cfg.limbs
        h = cfg.body_height_m
        q_all = (
            np.tile(self.q_rest_rad, self.n_limbs)
            if q_limbs_rad is None
            else np.asarray(q_limbs_rad, dtype=float)
        ).reshape(self.n_limbs, 3)
        body_i = cylinder_inertia(cfg.body_mass_kg, cfg.body_radius_m, h)[[1, 2, 0]]
        parts = [RigidPart("body", cfg.body_mass_kg, np.array([0, 0, -h / 2]), np.diag(body_i))]
        for i in range(self.n_limbs):
            frames = self.link_frames_B(i, q_all[i])
            for j in range(3):
                p, r = frames[j].p, frames[j].R
                m, length = limbs.link_masses_kg[j], self.lengths_m[j]
                inertia = r @ np.diag(cylinder_inertia(m, limbs.link_radius_m, length)) @ r.T
                com = p + r @ np.array([length / 2, 0.0, 0.0])
                parts.append(RigidPart(f"limb{i + 1}_link{j + 1}", m, com, inertia))
        return parts


def lowest_point_B(robot_cfg: RobotConfig) -> float:
    """z in B of the lowest point of the payload at rest (a foot or probe bottom) [m] (< 0)."""
    if robot_cfg.payload == "probe":
        return -PROBE_LENGTH_M - robot_cfg.probe_radius_m
    feet = Astro(robot_cfg).rest_feet_B()
    lowest_foot = float(feet[:, 2].min()) - robot_cfg.limbs.foot_radius_m
    return min(lowest_foot, -robot_cfg.body_height_m)


def probe_parts(robot_cfg: RobotConfig) -> list[RigidPart]:
    """Rod and sphere tip of the probe as rigid parts in B (uniform density)."""
    r, length = robot_cfg.probe_radius_m, PROBE_LENGTH_M
    v_rod, v_tip = np.pi * r**2 * length, 4.0 / 3.0 * np.pi * r**3
    m_rod = robot_cfg.probe_mass_kg * v_rod / (v_rod + v_tip)
    m_tip = robot_cfg.probe_mass_kg - m_rod
    rod_i = cylinder_inertia(m_rod, r, length)[[1, 2, 0]]  # axis along z
    tip_i = np.full(3, 0.4 * m_tip * r**2)
    return [
        RigidPart("probe_rod", m_rod, np.array([0.0, 0.0, -length / 2]), np.diag(rod_i)),
        RigidPart("probe_tip", m_tip, np.array([0.0, 0.0, -length]), np.diag(tip_i)),
    ]


def combine(parts: list[RigidPart]) -> PayloadProperties:
    r"""Total mass, com and inertia about the com (parallel-axis theorem)."""
    mass = sum(p.mass_kg for p in parts)
    com = sum(p.mass_kg * p.com_B for p in parts) / mass
    inertia = np.zeros((3, 3))
    for p in parts:
        d = p.com_B - com
        inertia += p.inertia_com_B + p.mass_kg * (d @ d * np.eye(3) - np.outer(d, d))
    return PayloadProperties(float(mass), np.asarray(com), inertia)


def payload_parts(robot_cfg: RobotConfig) -> list[RigidPart]:
    """Rigid parts below the sensor for the configured payload (astro or probe)."""
    if robot_cfg.payload == "probe":
        return probe_parts(robot_cfg)
    return Astro(robot_cfg).parts()


def payload_properties(robot_cfg: RobotConfig) -> PayloadProperties:
    """Mass, com in B and inertia of everything below the sensor, at the rest posture."""
    return combine(payload_parts(robot_cfg))


def limb_links_moment_B(robot_cfg: RobotConfig, q_limbs_rad: np.ndarray) -> np.ndarray:
    r"""Sum of mass x com of every limb link in B at joint angles q_limbs_rad (3 n,) [kg m]
    -> (3,). With :math:`u = (\cos a, \sin a, 0)`, :math:`a = \phi_i + q_0` and
    :math:`e(\theta) = R_z(a) R_y(\theta) e_x = (u \cos\theta, -\sin\theta)`, the link
    coms are :math:`h_i + u L_0/2`, :math:`h_i + u L_0 + e(q_1) L_1/2` and
    :math:`h_i + u L_0 + e(q_1) L_1 + e(q_1 + q_2) L_2/2` (vectorized :meth:`Astro.parts`;
    :class:`LimbStatics` keeps the constants for repeated use)."""
    return LimbStatics(robot_cfg).links_moment_B(q_limbs_rad)


def rest_posture_rad(robot_cfg: RobotConfig) -> np.ndarray:
    """The rest posture of every limb joint (3 n_limbs,) [rad] (robot.limbs.posture_deg
    per limb)."""
    limbs = robot_cfg.limbs
    return np.tile(np.radians(limbs.posture_deg), limbs.count)


def posture_com_shift_B(robot_cfg: RobotConfig, q_limbs_rad: np.ndarray) -> np.ndarray:
    """How far ASTRO's centre of mass moves in B when its limbs go from the rest posture to
    q_limbs_rad (3 n_limbs,) [rad] -> (3,) [m] (zero for the probe)."""
    return LimbStatics(robot_cfg).com_shift_B(q_limbs_rad)


def limb_gravity_torques(
    robot_cfg: RobotConfig, q_limbs_rad: np.ndarray, g_B: np.ndarray
) -> np.ndarray:
    r"""Generalized gravity force on every limb joint at q_limbs_rad (3 n,) [rad], gravity
    g_B (3,) [m/s^2] in B -> (3 n,) [N m] (positive: it turns the joint positive).

    :math:`Q_j = a_j \cdot \sum_{k \ge j} (c_k - p_j) \times m_k g` over the links k the
    joint carries (axis :math:`a_j` through :math:`p_j`: yaw about z_B at the hip, pitch and
    knee about :math:`w = R_z(a) e_y`; link coms as in :func:`limb_links_moment_B`). With
    :math:`a = \phi_i + q_0`, :math:`g_r = g_x \cos a + g_y \sin a` (gravity along the
    limb's vertical plane), the links' first moments about the pitch joint
    :math:`\alpha = m_1 L_1/2 + m_2 L_1`, about the knee :math:`\beta = m_2 L_2/2`, and
    :math:`\gamma = m_0 L_0/2 + (m_1 + m_2) L_0` about the hip along the yaw link, the
    horizontal and vertical reaches :math:`\rho = \alpha c_1 + \beta c_{12}`,
    :math:`\zeta = -(\alpha s_1 + \beta s_{12})` (:math:`c_1 = \cos q_1`,
    :math:`c_{12} = \cos(q_1 + q_2)`, ...):

    .. math::
       Q_{yaw} = (\gamma + \rho)(g_y \cos a - g_x \sin a), \quad
       Q_{pitch} = \zeta g_r - \rho g_z, \quad
       Q_{knee} = -\beta (s_{12} g_r + c_{12} g_z)

    (closed form of the cross products, a few array operations: the testbed's limb servos
    evaluate it every control cycle, :mod:`app.sim.limb_gravity`)."""
    return LimbGravity(robot_cfg).torques(q_limbs_rad, g_B)


class LimbGravity:
    """:func:`limb_gravity_torques` with the limb constants computed once (per cycle use)."""

    def __init__(self, robot_cfg: RobotConfig) -> None:
        limbs = robot_cfg.limbs
        self.n = limbs.count
        l0, l1, l2 = limbs.link_lengths_m
        m0, m1, m2 = limbs.link_masses_kg
        self.alpha, self.beta = m1 * l1 / 2 + m2 * l1, m2 * l2 / 2
        self.gamma = m0 * l0 / 2 + (m1 + m2) * l0
        self.phi = 2.0 * np.pi * np.arange(self.n) / self.n

    def torques(self, q_limbs_rad: np.ndarray, g_B: np.ndarray) -> np.ndarray:
        """(3 n,) [N m] at q_limbs_rad (3 n,) [rad] in gravity g_B (3,) [m/s^2] in B."""
        q = np.asarray(q_limbs_rad, dtype=float).reshape(self.n, 3)
        gx, gy, gz = (float(x) for x in np.asarray(g_B, dtype=float).reshape(3))
        alpha, beta = self.alpha, self.beta
        a = self.phi + q[:, 0]
        ca, sa = np.cos(a), np.sin(a)
        q12 = q[:, 1] + q[:, 2]
        c1, s1, c12, s12 = np.cos(q[:, 1]), np.sin(q[:, 1]), np.cos(q12), np.sin(q12)
        g_r = gx * ca + gy * sa
        rho = alpha * c1 + beta * c12
        out = np.empty((self.n, 3))
        out[:, 0] = (self.gamma + rho) * (gy * ca - gx * sa)
        out[:, 1] = -(alpha * s1 + beta * s12) * g_r - rho * gz
        out[:, 2] = -beta * (s12 * g_r + c12 * gz)
        return out.reshape(-1)


def sagged_posture_rad(
    robot_cfg: RobotConfig, q_targets_rad: np.ndarray, g_B: np.ndarray, iterations: int = 4
) -> np.ndarray:
    r"""Where the limb servos settle under gravity g_B (3,) [m/s^2] in B when commanded to
    q_targets_rad (3 n,) [rad] -> (3 n,) [rad]: the static equilibrium
    :math:`k (q_t - q) + Q(q) = 0` of servo stiffness k against
    :func:`limb_gravity_torques`, by fixed-point steps :math:`q \leftarrow q_t + Q(q)/k`
    (contracting: :math:`|\partial Q/\partial q| \ll k`; 4 steps leave ~1e-8 rad in 1 g).
    Joint limits are not applied."""
    return LimbStatics(robot_cfg).sagged_rad(q_targets_rad, g_B, iterations)


class LimbStatics:
    """:func:`limb_links_moment_B`, :func:`posture_com_shift_B` and
    :func:`sagged_posture_rad` of one robot with its constants computed once (the
    hip positions, the servo stiffnesses, the rest posture's moment): a controller
    re-evaluates them at every step of a motion plan."""

    def __init__(self, robot_cfg: RobotConfig) -> None:
        limbs = robot_cfg.limbs
        n = self.n = limbs.count
        self.probe = robot_cfg.payload == "probe"
        self.gravity = LimbGravity(robot_cfg)
        self.phi = 2.0 * np.pi * np.arange(n) / n
        self.hip = np.column_stack(
            [robot_cfg.body_radius_m * np.cos(self.phi), robot_cfg.body_radius_m * np.sin(self.phi),
             np.full(n, -0.5 * robot_cfg.body_height_m)]
        )  # fmt: skip
        self.lengths_m = tuple(limbs.link_lengths_m)
        self.masses_kg = tuple(limbs.link_masses_kg)
        self.mass_kg = robot_cfg.body_mass_kg + n * sum(limbs.link_masses_kg)
        """ASTRO's total mass [kg]."""
        self.k = np.tile(np.asarray(limbs.joint_stiffness_Nm_rad, dtype=float), n)
        """(3 n,) servo stiffness of every joint [N m/rad]."""
        self._rest_moment = self.links_moment_B(rest_posture_rad(robot_cfg))

    def links_moment_B(self, q_limbs_rad: np.ndarray) -> np.ndarray:
        """:func:`limb_links_moment_B` (3,) [kg m] at q_limbs_rad (3 n,) [rad]."""
        n, hip = self.n, self.hip
        q = np.asarray(q_limbs_rad, dtype=float).reshape(n, 3)
        a = self.phi + q[:, 0]
        u = np.zeros((n, 3))
        u[:, 0], u[:, 1] = np.cos(a), np.sin(a)

        def e(theta: np.ndarray) -> np.ndarray:
            out = np.empty((n, 3))
            out[:, :2] = u[:, :2] * np.cos(theta)[:, None]
            out[:, 2] = -np.sin(theta)
            return out

        l0, l1, l2 = self.lengths_m
        m0, m1, m2 = self.masses_kg
        knee = hip + u * l0 + e(q[:, 1]) * l1
        coms = (
            m0 * (hip + u * (l0 / 2))
            + m1 * (hip + u * l0 + e(q[:, 1]) * (l1 / 2))
            + m2 * (knee + e(q[:, 1] + q[:, 2]) * (l2 / 2))
        )
        return coms.sum(axis=0)

    def com_shift_B(self, q_limbs_rad: np.ndarray) -> np.ndarray:
        """:func:`posture_com_shift_B` (3,) [m] at q_limbs_rad (3 n,) [rad]."""
        if self.probe:
            return np.zeros(3)
        return (self.links_moment_B(q_limbs_rad) - self._rest_moment) / self.mass_kg

    def sagged_rad(
        self, q_targets_rad: np.ndarray, g_B: np.ndarray, iterations: int = 4
    ) -> np.ndarray:
        """:func:`sagged_posture_rad` (3 n,) [rad] of targets (3 n,) [rad] in g_B (3,)."""
        qt = np.asarray(q_targets_rad, dtype=float).reshape(-1)
        q = qt.copy()
        for _ in range(iterations):
            q = qt + self.gravity.torques(q, g_B) / self.k
        return q

r"""What body the emulation emulates, in one place.

Without inertial compensation the sensor reads the contact wrench minus the payload's own
inertial force, so eq. (1) with virtual mass m makes the payload behave as a free body of
mass ``m + m_payload`` (and inertia ``I_v + I_payload`` about B for the rotational axes).
With (translational) inertial compensation the payload's inertia is added back and the
emulated mass is ``m`` itself, above or below the robot's own. The reference world
reproduces that body: the real robot plus an extra point mass ``m - m_payload`` at B's
origin, negative when ``m`` is below the robot's mass. The reference world then takes it
off the robot's base body (:func:`app.model.mjcf.payload.add_virtual_mass`): the same
geometry, limbs and joints, a base of lighter material (mass and inertia about its CoM
scaled alike, :func:`lightened`). That is the body the controller emulates in translation:
the compensation adds back the whole payload's inertial force from the base's acceleration,
so the limbs' own motion stays real and eq. (1) gives the base ``m - m_limbs``. In rotation
it is an approximation (the emulation takes the mass off at the payload's CoM, the reference
at the base's).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from app.config import Config
from app.errors import ConfigError
from app.model import astro
from app.model.astro import payload_properties

BASE_MASS_FLOOR = 0.05
"""Least fraction of the base body's mass the reference world keeps when it takes mass off
(a base of nearly zero mass under its stiff limbs needs ever smaller time steps)."""


class EmulatedBody(NamedTuple):
    mass_kg: float
    """Total mass the emulation makes the robot have [kg]."""
    extra_mass_kg: float
    """Point mass the reference world adds at B to the real robot [kg] (< 0: removes)."""
    extra_inertia_diag: np.ndarray
    """(3,) inertia the reference world adds at B [kg m^2]."""
    payload_mass_kg: float
    """Real mass below the sensor [kg]."""


def emulated_body(cfg: Config) -> EmulatedBody:
    """The free body eq. (1) emulates with this configuration (the reference world's, when
    it runs: :func:`check_reference_body`)."""
    props = payload_properties(cfg.robot)
    m = np.asarray(cfg.controller.m, dtype=float)
    m_trans = float(m[2])  # the reference body has one mass: take the vertical axis
    extra = m_trans - props.mass_kg if cfg.controller.compensation.inertial else m_trans
    return EmulatedBody(
        mass_kg=props.mass_kg + extra,
        extra_mass_kg=extra,
        extra_inertia_diag=m[3:6].copy(),
        payload_mass_kg=props.mass_kg,
    )


def check_reference_body(cfg: Config, body: EmulatedBody, hint: str = "") -> None:
    """Refuse (ConfigError naming controller.m[2] and the least mass, then ``hint``) a
    body the reference world cannot build: lighter than :func:`reference_mass_floor_kg`.
    Only where a reference world is built: the emulation itself has no such floor."""
    if body.extra_mass_kg >= 0.0:
        return
    floor = reference_mass_floor_kg(cfg)
    m_trans = float(cfg.controller.m[2])
    if m_trans < floor:
        raise ConfigError(
            f"controller.m[2] = {m_trans:g} kg: the reference world cannot represent a "
            f"body this light; it would take {-body.extra_mass_kg:g} kg off the robot's "
            f"{body.payload_mass_kg:.3g} kg, but keeps its limbs and {BASE_MASS_FLOOR:.0%} "
            f"of its base: m >= {floor:.3g} kg{hint}"
        )


def emulated_com_velocity(
    body: EmulatedBody, vcom_payload_W: np.ndarray, v_B_W: np.ndarray
) -> np.ndarray:
    r"""Velocity of the whole emulated body's centre of mass [m/s], (..., 3).

    :math:`(m_p v_{CoM,p} + m_x v_B) / M`: the real payload plus the extra (virtual) mass
    at B (``m_x < 0`` when the virtual mass is below the robot's). In free flight it is
    constant even while the limbs ring against the base, and
    :math:`M \Delta v` equals the contact impulse, so restitution measured on it does not
    depend on when the limbs let go.
    """
    m_p, m_x = body.payload_mass_kg, body.extra_mass_kg
    return (m_p * np.asarray(vcom_payload_W) + m_x * np.asarray(v_B_W)) / (m_p + m_x)


def base_part(cfg: Config) -> astro.RigidPart:
    """The robot's base body B (the part the reference world lightens): ASTRO's body, or
    the whole rigid probe."""
    if cfg.robot.payload == "probe":
        p = astro.combine(astro.probe_parts(cfg.robot))
        return astro.RigidPart("probe", p.mass_kg, p.com_B, p.inertia_com)
    return astro.Astro(cfg.robot).parts()[0]


def lightened(base_mass_kg: float, removed_kg: float) -> float:
    """Scale of the base body's mass and inertia (about its CoM, which stays) once
    ``removed_kg`` is taken off it: the same shape of lighter material. Raises ConfigError
    below :data:`BASE_MASS_FLOOR` of its mass."""
    scale = 1.0 - removed_kg / base_mass_kg
    if not scale >= BASE_MASS_FLOOR:
        raise ConfigError(
            f"taking {removed_kg:g} kg off the robot's {base_mass_kg:g} kg base leaves less "
            f"than {BASE_MASS_FLOOR:.0%} of it"
        )
    return scale


def reference_mass_floor_kg(cfg: Config) -> float:
    """Least virtual mass [kg] the reference world can give the robot: its limbs and
    :data:`BASE_MASS_FLOOR` of its base (:func:`lightened`)."""
    base = base_part(cfg)
    return payload_properties(cfg.robot).mass_kg - base.mass_kg * (1.0 - BASE_MASS_FLOOR)

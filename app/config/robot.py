"""Config sections of the robot (limbs, payload) and the surface."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import (
    Field,
    field_validator,
    model_validator,
)

from app.config.base import POSTURE_NAME, Deg180, Pos_W, _Model
from app.errors import ConfigError

# --------------------------------------------------------------------------- robot


Limb3 = Annotated[
    list[Annotated[float, Field(ge=0.005, le=1.0)]], Field(min_length=3, max_length=3)
]
"""Hip-yaw link, thigh and shank lengths [m]."""


class LimbConfig(_Model):
    count: Annotated[int, Field(ge=3, le=8)] = 6
    link_lengths_m: Limb3 = [0.04, 0.10, 0.13]
    """Hip-yaw link, thigh and shank lengths [m] (assumption: not published)."""
    link_masses_kg: Annotated[
        list[Annotated[float, Field(ge=0.001, le=10.0)]], Field(min_length=3, max_length=3)
    ] = [0.05, 0.12, 0.10]
    """Masses of the three limb links [kg] (assumption)."""
    link_radius_m: Annotated[float, Field(ge=0.001, le=0.1)] = 0.012
    joint_stiffness_Nm_rad: Annotated[
        list[Annotated[float, Field(ge=0.0, le=1e4)]], Field(min_length=3, max_length=3)
    ] = [10.0, 6.0, 6.0]
    """Joint stiffness k of eq. (11) per limb joint [N m/rad] (assumption)."""
    joint_damping_Nms_rad: Annotated[
        list[Annotated[float, Field(ge=0.0, le=1e3)]], Field(min_length=3, max_length=3)
    ] = [0.06, 0.045, 0.045]
    """Joint damping per limb joint [N m s/rad] (assumption)."""
    posture_deg: Annotated[list[Deg180], Field(min_length=3, max_length=3)] = [0.0, 20.0, 70.0]
    """Rest posture: hip yaw, hip pitch (down), knee (down) [deg]."""
    postures: dict[str, Annotated[list[Deg180], Field(min_length=3, max_length=3)]] = {
        "stance": [0.0, 20.0, 70.0],
        "crouch": [0.0, 0.0, 85.0],
        "reach": [0.0, 50.0, 35.0],
        "tuck": [0.0, 65.0, 80.0],
    }
    """Named limb postures, [hip yaw, hip pitch (down), knee (down)] [deg], each within
    +/-180: the names landing searches and teleoperation plans use. ``stance`` is the
    default posture_deg; ``crouch`` wide and low; ``reach`` legs stretched down; ``tuck``
    feet gathered under the body (assumptions: ASTRO's postures are not published)."""
    foot_radius_m: Annotated[float, Field(ge=0.001, le=0.1)] = 0.015
    joint_limits_deg: Annotated[
        list[Annotated[list[Deg180], Field(min_length=2, max_length=2)]],
        Field(min_length=3, max_length=3),
    ] = [[-60.0, 60.0], [-45.0, 110.0], [-10.0, 150.0]]
    """[lower, upper] range of hip yaw, hip pitch, knee [deg] (assumption): the joints'
    limits and the servos' target range."""
    max_velocity_rad_s: Annotated[
        list[Annotated[float, Field(gt=0.0, le=100.0)]], Field(min_length=3, max_length=3)
    ] = [6.0, 6.0, 6.0]
    """Largest joint speed of the limb servos per joint [rad/s] (assumption): plans whose
    targets move faster are refused, previews check the predicted speeds."""
    max_torque_Nm: Annotated[
        list[Annotated[float, Field(gt=0.0, le=1e3)]], Field(min_length=3, max_length=3)
    ] = [5.0, 5.0, 5.0]
    """Torque limit of the limb servos per joint [N m] (assumption): the servo saturates
    there."""
    gravity_compensation: bool = True
    """On the testbed, ASTRO's limb servos add the torque that holds the limbs' own weight
    in the lab's 1 g less the emulated gravity, from their joint angles and the robot's
    attitude (app.sim.limb_gravity): the limbs hang as in the emulated gravity, as in the
    reference world. False: they sag under 1 g (~1.4 deg at the hip pitch at rest)."""

    @model_validator(mode="after")
    def _limits_hold_rest(self) -> LimbConfig:
        for j, (lo, hi) in enumerate(self.joint_limits_deg):
            if not lo < hi:
                raise ValueError(f"joint_limits_deg[{j}]: lower {lo} must be < upper {hi}")
            if not lo <= self.posture_deg[j] <= hi:
                raise ValueError(
                    f"posture_deg[{j}] = {self.posture_deg[j]} is outside "
                    f"joint_limits_deg[{j}] = [{lo}, {hi}]"
                )
        return self

    @model_validator(mode="after")
    def _posture_names(self) -> LimbConfig:
        if not self.postures:
            raise ValueError("postures: name at least one posture, e.g. stance: [0, 20, 70]")
        for name in self.postures:
            if not POSTURE_NAME.fullmatch(name):
                raise ValueError(
                    f"postures: name {name!r} must be lower case letters, digits and _"
                )
        return self

    def posture(self, name: str) -> list[float]:
        """The joint angles of a named posture [deg]; ConfigError listing the names."""
        if name not in self.postures:
            raise ConfigError(
                f"robot.limbs.postures: no posture {name!r}; postures: "
                + ", ".join(sorted(self.postures))
            )
        return list(self.postures[name])


class RobotConfig(_Model):
    name: Annotated[str, Field(max_length=200)] = "ASTRO"
    payload: Literal["astro", "probe"] = "astro"
    """What hangs on the sensor: the six-limbed robot, or a rigid probe (velocity test)."""
    body_mass_kg: Annotated[float, Field(ge=0.01, le=100.0)] = 3.0
    """Body mass [kg] (assumption: not published)."""
    body_radius_m: Annotated[float, Field(ge=0.01, le=1.0)] = 0.125
    body_height_m: Annotated[float, Field(ge=0.005, le=1.0)] = 0.06
    mount_length_m: Annotated[float, Field(ge=0.0, le=1.0)] = 0.03
    """Distance from the sensor's tool face to the top of the body [m] (assumption); 0 or
    at least 1 mm (a shorter mount cylinder does not compile)."""
    limbs: LimbConfig = LimbConfig()
    probe_mass_kg: Annotated[float, Field(ge=0.01, le=100.0)] = 2.0
    """Mass of the rigid probe used by the velocity-profile test [kg]."""
    probe_radius_m: Annotated[float, Field(ge=0.005, le=0.5)] = 0.03

    @field_validator("mount_length_m")
    @classmethod
    def _mount_zero_or_real(cls, v: float) -> float:
        if 0.0 < v < 1e-3:
            raise ValueError("must be 0 or >= 0.001 m")
        return v


# --------------------------------------------------------------------------- surface


class SurfaceConfig(_Model):
    """The landing table: a rigid top of mass ``top_mass_kg`` on a spring-damper
    (``stiffness_N_m``, ``damping_Ns_m``) along its normal, the same in the testbed and in
    the reference world. Both are physical: the force on the top is
    -stiffness * deflection - damping * deflection rate, whatever mass lands on it."""

    height_m: Annotated[float, Field(ge=-2.0, le=2.0)] = 0.0
    """Height of the table top in W [m] (at rest; the top's own weight is compensated)."""
    center_m: Annotated[list[Pos_W], Field(min_length=2, max_length=2)] = [0.65, 0.0]
    """Table centre (x, y) in W [m]."""
    size_m: Annotated[
        list[Annotated[float, Field(ge=0.01, le=10.0)]], Field(min_length=2, max_length=2)
    ] = [0.8, 0.8]
    tilt_deg: Annotated[float, Field(ge=0.0, le=45.0)] = 0.0
    """Surface tilt theta about W's y axis [deg]; the top moves along the tilted normal."""
    friction: Annotated[float, Field(ge=0.0, le=5.0)] = 0.6
    """Coulomb friction coefficient mu [-]."""
    stiffness_N_m: Annotated[float, Field(ge=1.0, le=1e8)] = 2.0e4
    """Stiffness K of the table top's suspension along its normal, for the whole top (all
    feet on it together) [N/m] (assumption: a table with a rubber mat). A rigid landing of
    mass m lasts pi sqrt(m / K) (eq. 20)."""
    damping_Ns_m: Annotated[float, Field(ge=0.0, le=1e5)] = 216.0
    """Damper c of the suspension, parallel to K [N s/m] (assumption): a property of the
    table, whatever lands on it. 216 N s/m gives the default 14.62 kg emulated body a
    damping ratio c / (2 sqrt(K M)) = 0.2 on the default 20 kN/m."""
    top_mass_kg: Annotated[float, Field(ge=0.01, le=50.0)] = 0.3
    """Moving mass of the table top [kg] (assumption). It joins the landing mass m (contact
    time pi sqrt((m + top) / K)); the foot contact's stiffness grows with it, and building
    the model fails, naming the mass needed, if it would soften K by more than 10 %."""

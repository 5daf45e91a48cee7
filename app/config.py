"""Typed, validated, frozen testbed configuration.

The YAML files of the config directory (:func:`config_dir`: ``app/config_data/`` shipped in
the package, or ``$MGEMU_CONFIG_DIR``) are loaded into :class:`Config`. Unknown keys, wrong
types, NaN, infinities and values outside a physical range raise
:class:`~app.errors.ConfigError` whose message names the YAML path and the allowed range,
e.g. ``controller.C[2]: must be >= 0.0, got -1``.

Layering: ``default.yaml`` describes the testbed; an experiment file in ``experiments/`` is
merged over it (nested mappings merge, everything else replaces); ``--set KEY=VALUE``
overrides come last (``KEY`` may index a vector: ``controller.C[2]=0.5``).

A :class:`Config` is frozen: code that needs other values makes a validated copy with
:func:`with_values` (``with_values(cfg, {"loop.pacing": "free"})``), never assigns.
"""

from __future__ import annotations

import ipaddress
import os
import re
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from app import safe_yaml
from app.errors import ConfigError

CONFIG_DIR_ENV = "MGEMU_CONFIG_DIR"
PACKAGE_CONFIG_DIR = Path(__file__).resolve().parent / "config_data"
"""The configuration shipped in the package (default.yaml, experiments/)."""


def config_dir() -> Path:
    """$MGEMU_CONFIG_DIR if set, else the package's ``config_data/`` (any working directory)."""
    env = os.environ.get(CONFIG_DIR_ENV, "").strip()
    return Path(env).expanduser() if env else PACKAGE_CONFIG_DIR


CONFIG_DIR = config_dir()
"""The config directory in force when this module was imported."""
G_EARTH = 9.80665  # [m/s^2]
ARM_SERVO_PERIOD_S = 0.002
"""The arm bridge's servo cycle [s] (docs/arm_bridge_protocol.md, app.hardware.arm_bridge)."""
ARM_WATCHDOG_CYCLES = 3
"""Servo cycles without a new VELOCITY after which the bridge brakes (the PA10's rule)."""

# Surface gravity of the asteroid presets [m/s^2] (FACTS.md; computed from mass and size).
GRAVITY_PRESETS: dict[str, float] = {
    "micro": 1e-6 * G_EARTH,
    "itokawa": 8.7e-5,
    "ryugu": 1.5e-4,
    "bennu": 8.1e-5,
    "eros": 6e-3,
    "zero": 0.0,
}
ESCAPE_VELOCITY_M_S: dict[str, float] = {
    "itokawa": 0.17,
    "ryugu": 0.37,
    "bennu": 0.20,
    "eros": 10.0,
}
"""Escape velocity from the surface of the asteroid presets [m/s] (FACTS.md); the other
presets ('micro', 'zero', 'custom') are no body, and have none."""

POSTURE_NAME = re.compile(r"[a-z][a-z0-9_]*")
# Ranges are physical, wide enough for any lab, narrow enough that the models built from a
# valid config compile and stay finite (checked by tests/config/test_config_fuzz.py).
Deg180 = Annotated[float, Field(ge=-180.0, le=180.0)]
"""An angle [deg]."""
Pos_W = Annotated[float, Field(ge=-10.0, le=10.0)]
"""A coordinate in the world frame W [m]."""
Vec6 = Annotated[list[Annotated[float, Field(ge=-1e4, le=1e4)]], Field(min_length=6, max_length=6)]
"""A wrench or offset per axis [N, N, N, N m, N m, N m]."""
Twist6 = Annotated[
    list[Annotated[float, Field(ge=-10.0, le=10.0)]], Field(min_length=6, max_length=6)
]
"""A twist (v, omega) [m/s, m/s, m/s, rad/s, rad/s, rad/s]."""

_HOST_LABEL = re.compile(r"^(?!-)[A-Za-z0-9-]{1,63}(?<!-)$")


def check_host(host: str) -> str:
    """``host`` if it is an IP address (``::``, ``127.0.0.1``, ``127.1``) or a host name."""
    try:
        ipaddress.ip_address(host)
        return host
    except ValueError:
        pass
    # a host name; the resolver's short IPv4 forms (127.1) have this syntax too
    if all(_HOST_LABEL.match(label) for label in host.removesuffix(".").split(".")):
        return host
    raise ValueError("must be an IP address or a host name")


HostName = Annotated[str, Field(min_length=1, max_length=253), AfterValidator(check_host)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# --------------------------------------------------------------------------- loop


class LoopConfig(_Model):
    rate_hz: Annotated[float, Field(ge=100.0, le=10000.0)] = 1000.0
    """Control loop rate [Hz]."""
    physics_substeps: Annotated[int, Field(ge=1, le=20)] = 2
    """MuJoCo steps per control cycle (plant step = 1 / (rate_hz * substeps))."""
    pacing: Literal["realtime", "free"] = "realtime"
    """realtime: sim time follows the wall clock; free: as fast as possible."""

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate_hz


# --------------------------------------------------------------------------- arm


class ServoConfig(_Model):
    bandwidth_hz: Annotated[float, Field(ge=0.1, le=200.0)] = 25.0
    """Closed-loop bandwidth of each joint's velocity servo [Hz] (assumption)."""
    damping_ratio: Annotated[float, Field(ge=0.05, le=5.0)] = 1.0
    """Damping ratio of the joint servo loop [-] (assumption)."""
    armature_kgm2: Annotated[
        list[Annotated[float, Field(ge=1e-4, le=100.0)]], Field(min_length=7, max_length=7)
    ] = [2.0, 2.0, 1.0, 1.0, 0.3, 0.3, 0.1]
    """Reflected rotor inertia per joint [kg m^2] (assumption: harmonic drives, ratio ~100)."""
    velocity_time_constant_s: Annotated[float, Field(ge=0.0, le=0.1)] = 0.003
    """First-order lag of the drive's velocity-command path [s]: the commanded joint
    velocity reaches the joint's PI loop (bandwidth_hz) through 1 / (tau s + 1); 0: none
    (assumption: a ~50 Hz command filter). The state estimator's process model uses it."""


class EncoderConfig(_Model):
    enabled: bool = True
    """Simulated arm reports encoder angles and a differenced, filtered, noisy velocity
    (app.sim.arm_interface); False: the plant's exact joint angles and velocities."""
    resolution_rad: Annotated[float, Field(ge=0.0, le=0.01)] = 6.0e-6
    """Joint angle quantization [rad] (assumption: 2^20 counts/rev at the joint, 2 pi / 2^20;
    0: none). The state estimator's measurement noise is resolution^2 / 12."""
    velocity_filter_hz: Annotated[float, Field(ge=1.0, le=5000.0)] = 100.0
    """Cut-off of the first-order low-pass on the differenced angles that gives the
    reported joint velocity [Hz] (assumption)."""
    velocity_noise_rad_s: Annotated[float, Field(ge=0.0, le=1.0)] = 1.0e-4
    """Standard deviation of Gaussian noise on the reported joint velocity [rad/s]
    (assumption)."""
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    """Seed of the velocity-noise generator (runs are repeatable)."""


class WorkspaceConfig(_Model):
    min_m: Annotated[list[Pos_W], Field(min_length=3, max_length=3)] = [0.2, -0.6, 0.0]
    """Lower corner of the allowed box for the flange, in W [m]."""
    max_m: Annotated[list[Pos_W], Field(min_length=3, max_length=3)] = [1.1, 0.6, 1.3]
    """Upper corner of the allowed box for the flange, in W [m]."""

    @model_validator(mode="after")
    def _ordered(self) -> WorkspaceConfig:
        for i, (lo, hi) in enumerate(zip(self.min_m, self.max_m, strict=True)):
            if lo >= hi:
                raise ValueError(f"min_m[{i}] must be < max_m[{i}], got {lo} >= {hi}")
        return self


class IKConfig(_Model):
    damping: Annotated[float, Field(gt=0.0, le=1.0)] = 0.02
    """Damped-least-squares damping lambda [m] (grows near singularities)."""
    position_gain_1_s: Annotated[float, Field(ge=0.0, le=200.0)] = 20.0
    """Gain pulling the measured end tip onto the virtual pose [1/s]."""
    velocity_lead_s: Annotated[float, Field(ge=0.0, le=0.05)] | None = None
    """Feed-forward lead of controller.delay_compensation.mode 'lead': the arm is commanded
    v + lead * dv/dt of the virtual body, to make up for the loop's delay [s]. None:
    sensor.delay_s + controller.command_latency_s (at most 10 ms). Other modes have no lead
    (a value > 0 with them is refused)."""
    servo_feedforward: bool = False
    """Command the inverse of the joint servo's model (arm.servo) on the virtual body's
    acceleration, so the arm follows fast virtual motion (light virtual masses) without the
    servo's lag (app.control.tracking.ServoInverse)."""
    limit_margin_deg: Annotated[float, Field(ge=0.0, le=30.0)] = 5.0
    """Joint-limit zone where velocity toward the limit is scaled down [deg]."""


ArmLength7 = Annotated[
    list[Annotated[float, Field(ge=-2.0, le=2.0)]], Field(min_length=7, max_length=7)
]
"""A DH length per joint [m]."""


class ArmConfig(_Model):
    model: Literal["PA10-7C"] = "PA10-7C"
    dh_alpha_deg: Annotated[list[Deg180], Field(min_length=7, max_length=7)] = [
        -90.0,
        90.0,
        -90.0,
        90.0,
        -90.0,
        90.0,
        0.0,
    ]
    """Standard DH link twists alpha_i [deg]."""
    dh_a_m: ArmLength7 = [0.0] * 7
    """Standard DH link lengths a_i [m]."""
    dh_d_m: ArmLength7 = [0.315, 0.0, 0.45, 0.0, 0.5, 0.0, 0.08]
    """Standard DH link offsets d_i [m]."""
    base_height_m: Annotated[float, Field(ge=0.0, le=5.0)] = 0.0
    """Height of the arm base above W's origin [m]."""
    joint_limits_deg: Annotated[
        list[Annotated[float, Field(ge=1.0, le=360.0)]], Field(min_length=7, max_length=7)
    ] = [177.0, 91.0, 174.0, 137.0, 255.0, 165.0, 255.0]
    """Symmetric joint position limits +/- [deg]."""
    joint_velocity_limits_rad_s: Annotated[
        list[Annotated[float, Field(ge=0.01, le=20.0)]], Field(min_length=7, max_length=7)
    ] = [1.0, 1.0, 2.0, 2.0, 6.283, 6.283, 6.283]
    """Joint velocity limits [rad/s] (check: from memory of the datasheet)."""
    link_masses_kg: Annotated[
        list[Annotated[float, Field(ge=0.01, le=200.0)]], Field(min_length=7, max_length=7)
    ] = [9.78, 8.41, 3.52, 4.31, 3.45, 1.46, 0.24]
    """Link masses [kg] (from an MIT-licensed simulator model)."""
    base_mass_kg: Annotated[float, Field(ge=0.01, le=500.0)] = 3.04
    payload_kg: Annotated[float, Field(gt=0.0, le=200.0)] = 10.0
    """Rated payload [kg] (check)."""
    home_deg: Annotated[
        list[Annotated[float, Field(ge=-360.0, le=360.0)]], Field(min_length=7, max_length=7)
    ] = [0.0, 30.0, 0.0, 60.0, 0.0, 90.0, 0.0]
    """Start posture [deg]: flange pointing down in front of the base."""
    servo: ServoConfig = ServoConfig()
    encoders: EncoderConfig = EncoderConfig()
    workspace: WorkspaceConfig = WorkspaceConfig()
    ik: IKConfig = IKConfig()

    @model_validator(mode="after")
    def _home_inside_limits(self) -> ArmConfig:
        for i, (h, lim) in enumerate(zip(self.home_deg, self.joint_limits_deg, strict=True)):
            if abs(h) > lim:
                raise ValueError(f"home_deg[{i}] must be within +/-{lim} deg, got {h}")
        return self


# --------------------------------------------------------------------------- sensor


class SensorConfig(_Model):
    model: Annotated[str, Field(max_length=200)] = "ATI Gamma SI-32-2.5"
    range: Annotated[
        list[Annotated[float, Field(ge=0.01, le=1e5)]], Field(min_length=6, max_length=6)
    ] = [32.0, 32.0, 100.0, 2.5, 2.5, 2.5]
    """Measurement range +/- per axis [N, N, N, N m, N m, N m] (check)."""
    resolution: Annotated[
        list[Annotated[float, Field(ge=1e-9, le=1e3)]], Field(min_length=6, max_length=6)
    ] = [1 / 160, 1 / 160, 1 / 80, 1 / 2000, 1 / 2000, 1 / 4000]
    """Resolution per axis [N, N m] (check); at most the range."""
    noise_std: Annotated[
        list[Annotated[float, Field(ge=0.0, le=1e3)]], Field(min_length=6, max_length=6)
    ] = [1 / 160, 1 / 160, 1 / 80, 1 / 2000, 1 / 2000, 1 / 4000]
    """Standard deviation of the simulated noise per axis [N, N m] (assumption: 1 count);
    at most the range."""
    rate_hz: Annotated[float, Field(ge=1.0, le=10000.0)] = 1000.0
    """Sample rate [Hz]."""
    delay_s: Annotated[float, Field(ge=0.0, le=0.1)] = 0.001
    """Sample delay between the physical wrench and its measurement [s] (assumption)."""
    mass_kg: Annotated[float, Field(ge=0.001, le=50.0)] = 0.255
    diameter_m: Annotated[float, Field(ge=0.005, le=1.0)] = 0.0754
    height_m: Annotated[float, Field(ge=0.002, le=1.0)] = 0.0333
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    """Seed of the simulated noise (runs are repeatable)."""
    bias_S: Vec6 = [0.0] * 6
    """Offset the SIMULATED sensor adds to every sample [N, N m] (real sensors drift; tare
    and `mgemu calibrate` remove it)."""

    @model_validator(mode="after")
    def _within_range(self) -> SensorConfig:
        for name in ("resolution", "noise_std"):
            for i, (v, r) in enumerate(zip(getattr(self, name), self.range, strict=True)):
                if v > r:
                    raise ValueError(f"{name}[{i}] must be <= range[{i}] = {r}, got {v}")
        return self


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


# --------------------------------------------------------------------------- controller


class GravityConfig(_Model):
    preset: Literal["micro", "itokawa", "ryugu", "bennu", "eros", "zero", "custom"] = "micro"
    """Emulated gravity: 1e-6 g ('micro'), an asteroid preset, or 'custom'."""
    custom_m_s2: Annotated[float, Field(ge=0.0, le=30.0)] = 0.0
    """Gravity magnitude when preset is 'custom' [m/s^2] (at most ~3 g)."""

    @property
    def g_m_s2(self) -> float:
        """Emulated gravity magnitude [m/s^2]."""
        return self.custom_m_s2 if self.preset == "custom" else GRAVITY_PRESETS[self.preset]


class CompensationConfig(_Model):
    tare_at_start: bool = True
    """Take the sensor bias at start, with the payload hanging still."""
    payload_mass_kg: Annotated[float, Field(ge=0.0, le=200.0)] | None = None
    """Payload mass below the sensor [kg]; None: computed from the robot model."""
    payload_com_S_m: (
        Annotated[list[Annotated[float, Field(ge=-2.0, le=2.0)]], Field(min_length=3, max_length=3)]
        | None
    ) = None
    """Payload centre of mass in the sensor frame S [m]; None: from the robot model."""
    inertial: bool = False
    """Add the payload's inertial force back to the wrench, from the arm's measured
    acceleration at the instant of the wrench sample (app.control.inertial); the emulated
    mass is then m itself, also below the robot's own mass (app.control.mass_stability)."""
    accel_window_cycles: Annotated[int, Field(ge=1, le=50)] = 1
    """The measured acceleration is the velocity difference over this many cycles
    (more: less noise; aligned with the sample while <= 2 sensor-delay cycles + 1)."""


class DelayCompensationConfig(_Model):
    mode: Literal["off", "lead", "predictor", "passivity"] = "lead"
    """'off': nothing compensates the loop delay (no arm lead either). 'lead': the arm is
    commanded the virtual velocity plus arm.ik.velocity_lead_s times its acceleration.
    'predictor': the contact force moved over the sensor delay (and the sample's averaging
    and the hold) by an estimated contact stiffness, payload inertia removed with the tip
    acceleration of the same instant smoothed from the encoder-measured tip position and
    supplied by eq. (1) itself; the arm led by its command-path lag (command latency + drive
    lag) (app.control.delay_compensation, app.control.joint_estimator).
    'passivity': time-domain passivity observer + controller (Ryu & Hannaford) that
    dissipates the energy loop delay injects (over-compensates on compliant limbs)."""
    threshold_J: Annotated[float, Field(ge=0.0, le=1e3)] = 0.0
    """Energy surplus tolerated before the passivity damper acts [J]."""
    delay_s: Annotated[float, Field(ge=0.0, le=0.1)] | None = None
    """Loop delay the passivity observer pairs wrench and twist over [s];
    None: sensor.delay_s + controller.command_latency_s. (The predictor uses
    sensor.delay_s: the age of a wrench sample.)"""
    window_cycles: Annotated[int, Field(ge=2, le=100)] = 5
    """Predictor: samples in the contact-stiffness regression [cycles]."""


class ControllerConfig(_Model):
    m: Annotated[
        list[Annotated[float, Field(ge=1e-3, le=1e4)]], Field(min_length=6, max_length=6)
    ] = [10.0, 10.0, 10.0, 0.5, 0.5, 0.5]
    """Virtual mass and inertia of eq. (1) [kg, kg, kg, kg m^2, kg m^2, kg m^2]."""
    K: Annotated[
        list[Annotated[float, Field(ge=0.0, le=1e8)]], Field(min_length=6, max_length=6)
    ] = [0.0] * 6
    """Virtual stiffness [N/m, N/m, N/m, N m/rad x3] (at most a table's stiffest spring)."""
    C: Annotated[
        list[Annotated[float, Field(ge=0.0, le=1e6)]], Field(min_length=6, max_length=6)
    ] = [0.0] * 6
    """Virtual damping [N s/m x3, N m s/rad x3]."""
    discretization: Literal["exact", "explicit"] = "exact"
    """'exact': zero-order-hold solution (stable for any m > 0, K, C >= 0);
    'explicit': the paper's eq. (3)."""
    gravity: GravityConfig = GravityConfig()
    compensation: CompensationConfig = CompensationConfig()
    command_latency_s: Annotated[float, Field(ge=0.0, le=0.1)] = 0.001
    """Delay between the controller's command and the arm servo receiving it [s]."""
    ramp_time_s: Annotated[float, Field(ge=0.0, le=10.0)] = 0.5
    """Live parameter changes are ramped over this time [s], never stepped."""
    delay_compensation: DelayCompensationConfig = DelayCompensationConfig()
    rotation: bool = True
    """Emulate the rotational axes too (False: orientation held, torques ignored)."""


# --------------------------------------------------------------------------- safety


class SafetyConfig(_Model):
    force_limit_fraction: Annotated[float, Field(gt=0.0, le=1.0)] = 0.9
    """Stop when |F| or |T| exceeds this fraction of the sensor range [-]."""
    stale_cycles: Annotated[int, Field(ge=1, le=1000)] = 5
    """Stop when no new sensor sample arrived for this many cycles."""
    max_lost_fraction: Annotated[float, Field(ge=0.0, le=1.0)] = 0.01
    """Stop when more than this fraction of sensor records were lost (rolling 1 s)."""
    max_tip_speed_m_s: Annotated[float, Field(gt=0.0, le=5.0)] = 1.0
    """Stop when the commanded end-tip speed exceeds this [m/s]."""


# --------------------------------------------------------------------------- hardware


class NetFTConfig(_Model):
    host: HostName = "192.168.1.1"
    rdt_port: Annotated[int, Field(ge=1, le=65535)] = 49152
    http_port: Annotated[int, Field(ge=1, le=65535)] = 80
    counts_per_force: Annotated[float, Field(ge=1e-3, le=1e9)] | None = None
    """Counts per N; None: read cfgcpf from the box's netftapi2.xml."""
    counts_per_torque: Annotated[float, Field(ge=1e-3, le=1e9)] | None = None
    """Counts per N m; None: read cfgcpt from netftapi2.xml."""
    timeout_s: Annotated[float, Field(gt=0.0, le=10.0)] = 0.5


class ArmBridgeConfig(_Model):
    """The arm bridge (docs/arm_bridge_protocol.md, version 2)."""

    host: HostName = "192.168.1.2"
    """The bridge's address: also the exact address its state must come from."""
    command_port: Annotated[int, Field(ge=1, le=65535)] = 50010
    """The bridge's UDP port: commands go to it, its state comes from it."""
    state_port: Annotated[int, Field(ge=0, le=65535)] = 50011
    """Local port the session sends from and the state comes back to (0: any free port)."""
    timeout_s: Annotated[float, Field(gt=0.0, le=10.0)] = 0.5
    """How long start waits for the bridge's first state, and RELEASE for its answer [s]."""
    ack_window: Annotated[int, Field(ge=1, le=1000)] = 10
    """Commands that may be in flight unacknowledged before it is a fault (one command per
    control cycle: 10 at loop.rate_hz 1000 is 10 ms, 5 servo cycles)."""
    max_lost_fraction: Annotated[float, Field(ge=0.0, le=1.0)] = 0.05
    """Stop when more than this fraction of the bridge's states were lost or bad over the
    last second [-]."""


class HardwareConfig(_Model):
    netft: NetFTConfig = NetFTConfig()
    arm_bridge: ArmBridgeConfig = ArmBridgeConfig()
    fake_arm_missed_cycles: Annotated[int, Field(ge=1, le=1000)] = 3
    """--rig fake-hardware: 2 ms servo cycles without a command before the fake arm brakes
    (3 is the PA10's rule; raise it on a loaded development machine)."""


# --------------------------------------------------------------------------- experiment


class PulseConfig(_Model):
    start_s: Annotated[float, Field(ge=0.0, le=3600.0)] = 0.5
    duration_s: Annotated[float, Field(gt=0.0, le=3600.0)] = 0.1
    wrench_W: Annotated[
        list[Annotated[float, Field(ge=-1e3, le=1e3)]], Field(min_length=6, max_length=6)
    ] = [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]
    """Wrench added at the end tip during the pulse, in W [N, N m]."""


class ExperimentConfig(_Model):
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")] = "free_float"
    """Short name (letters, digits, '_', '.', '-'): it names the session log file."""
    description: Annotated[str, Field(max_length=2000)] = ""
    duration_s: Annotated[float, Field(gt=0.0, le=3600.0)] = 5.0
    """Simulated duration [s]."""
    start_height_m: Annotated[float, Field(ge=0.0, le=1.0)] = 0.3
    """Clearance between the lowest foot (or probe) and the surface at start [m]."""
    settle_s: Annotated[float, Field(ge=0.0, le=10.0)] = 0.3
    """Time the arm holds still before the experiment starts (tare happens here) [s]."""
    landing_velocity_m_s: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    """Initial velocity toward the surface (straight down in W) [m/s]."""
    initial_twist_W: Twist6 = [0.0] * 6
    """Extra initial twist of the robot base (v, omega) in W [m/s, rad/s]."""
    pulse: PulseConfig | None = None
    """Optional external force pulse at the end tip (impedance cases)."""
    reference: bool = True
    """Run the true-microgravity reference world beside the emulation."""


# --------------------------------------------------------------------------- link

LIGHT_SECONDS_PER_AU = 499.005
"""One-way light time over one astronomical unit [s]."""
ASTEROID_LIGHT_TIME_S = 960.0
"""One-way light time to an asteroid at touchdown [s]: 16 min, Hayabusa at Itokawa in
November 2005 (~1.9 AU from Earth, 1.9 x 499 s); Hayabusa2 at Ryugu (2019, ~2.2 AU) and
OSIRIS-REx at Bennu (2020, ~2.2 AU) saw 18-19 min."""
LINK_PRESETS: dict[str, tuple[float, float, float]] = {
    "lab": (0.0, 0.0, 0.0),
    "leo": (0.25, 0.01, 0.0),
    "asteroid": (ASTEROID_LIGHT_TIME_S, 0.05, 0.0),
}
"""(one-way delay [s], jitter [s], loss [-]) of the link presets; the asteroid's delay is
scaled by ``link.asteroid_time_scale`` for a lab demo."""


class LinkConfig(_Model):
    preset: Literal["lab", "leo", "asteroid", "custom"] = "lab"
    """The operator-to-robot link: 'lab' (none), 'leo' (0.25 s one way), 'asteroid' (the
    light time of ASTEROID_LIGHT_TIME_S, scaled), or 'custom' (delay_s, jitter_s, loss)."""
    asteroid_time_scale: Annotated[float, Field(ge=1e-4, le=1.0)] = 1.0 / 480.0
    """Factor on the asteroid's light time for a lab demo [-]: 1/480 turns 960 s into 2 s
    (1.0: the real 16 minutes)."""
    delay_s: Annotated[float, Field(ge=0.0, le=3600.0)] = 0.0
    """One-way delay when preset is 'custom' [s] (the shortest a packet can take)."""
    jitter_s: Annotated[float, Field(ge=0.0, le=60.0)] = 0.0
    """Extra delay per packet, uniform in [0, jitter_s], when preset is 'custom' [s]."""
    loss: Annotated[float, Field(ge=0.0, le=0.9)] = 0.0
    """Probability that a packet is lost, when preset is 'custom' [-]."""
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    """Seed of the link's delay and loss draws (a run is repeatable)."""
    telemetry_hz: Annotated[float, Field(ge=1.0, le=1000.0)] = 50.0
    """Telemetry packets per second sent back to the operator [Hz]."""

    @property
    def delay_jitter_loss(self) -> tuple[float, float, float]:
        """(one-way delay [s], jitter [s], loss [-]) in force."""
        if self.preset == "custom":
            return (self.delay_s, self.jitter_s, self.loss)
        delay, jitter, loss = LINK_PRESETS[self.preset]
        if self.preset == "asteroid":
            delay *= self.asteroid_time_scale
        return (delay, jitter, loss)


# --------------------------------------------------------------------------- root


class ConsoleConfig(_Model):
    host: HostName = "127.0.0.1"
    """Bind address of the web console (an IP address such as ``::`` or a host name)."""
    port: Annotated[int, Field(ge=0, le=65535)] = 8080
    """TCP port of the web console (0: any free port)."""
    operator_token: Annotated[str, Field(max_length=1000)] | None = None
    """Token that unlocks control (surrounding whitespace dropped; at least 16 characters
    on a non-loopback host); None: random, shown at start (--token and $MGEMU_TOKEN win).
    Never written to a session log (:func:`to_yaml` redacts it)."""
    snapshot_hz: Annotated[float, Field(gt=0.0, le=240.0)] = 60.0
    viewer_estop: bool = True
    """Every connected client may press E-STOP, viewers too (stopping is always safe)."""
    operator_grace_s: Annotated[float, Field(ge=0.0, le=60.0)] = 2.0
    """When the operator's connection drops, a run pauses and holds after this long [s]."""
    allowed_origins: list[str] = []
    """Browser origins allowed besides the served host, e.g. 'http://lab-pc:8080' ('*': any)."""
    client_rate_hz: Annotated[float, Field(gt=0.0, le=1000.0)] = 50.0
    """Widget messages per second one client may send; the excess is dropped [1/s]."""
    unlock_backoff_s: Annotated[float, Field(gt=0.0, le=60.0)] = 1.0
    """Wait after a wrong operator token before the next try, doubling per failure [s]."""

    @field_validator("operator_token")
    @classmethod
    def _strip_token(cls, v: str | None) -> str | None:
        return (v.strip() or None) if v is not None else None


class Config(_Model):
    rig: Literal["sim", "kinematic", "hardware", "fake-hardware"] = "sim"
    loop: LoopConfig = LoopConfig()
    arm: ArmConfig = ArmConfig()
    sensor: SensorConfig = SensorConfig()
    robot: RobotConfig = RobotConfig()
    surface: SurfaceConfig = SurfaceConfig()
    controller: ControllerConfig = ControllerConfig()
    safety: SafetyConfig = SafetyConfig()
    hardware: HardwareConfig = HardwareConfig()
    experiment: ExperimentConfig = ExperimentConfig()
    console: ConsoleConfig = ConsoleConfig()
    link: LinkConfig = LinkConfig()

    @model_validator(mode="after")
    def _reference_inertia_is_physical(self) -> Config:
        """The reference world welds the virtual inertia m[3:6] to the robot as a body; a
        rigid body's principal moments satisfy the triangle inequality."""
        if not self.experiment.reference:
            return self
        rot = self.controller.m[3:6]
        for i in range(3):
            j, k = [n for n in range(3) if n != i]
            if rot[i] > rot[j] + rot[k]:
                raise ValueError(
                    f"controller.m[{3 + i}] = {rot[i]:g} is more than m[{3 + j}] + "
                    f"m[{3 + k}] = {rot[j] + rot[k]:g}: no rigid body has these inertias, so "
                    "the reference world cannot be built; change them or set "
                    "experiment.reference: false"
                )
        return self

    @model_validator(mode="after")
    def _lead_only_in_lead_mode(self) -> Config:
        """'off' is off: an arm lead is the 'lead' mode, never a side effect of another."""
        lead, mode = self.arm.ik.velocity_lead_s, self.controller.delay_compensation.mode
        if lead is not None and lead > 0.0 and mode != "lead":
            raise ValueError(
                f"arm.ik.velocity_lead_s: must be 0 or null unless "
                f"controller.delay_compensation.mode is 'lead', got {lead:g} with mode "
                f"{mode!r} (set the mode to 'lead' for an arm lead)"
            )
        return self

    @model_validator(mode="after")
    def _hardware_loop_rate(self) -> Config:
        """On the arm, the bridge's watchdog needs a command every servo cycle."""
        if self.rig not in ("hardware", "fake-hardware"):
            return self
        min_hz = 1.0 / ARM_SERVO_PERIOD_S
        if self.loop.rate_hz < min_hz:
            raise ValueError(
                f"loop.rate_hz: must be >= {min_hz:g} on rig {self.rig!r}, got "
                f"{self.loop.rate_hz:g} (the arm bridge brakes after {ARM_WATCHDOG_CYCLES} "
                f"servo cycles of {1000 * ARM_SERVO_PERIOD_S:g} ms without a new command; the "
                "host sends one per control cycle)"
            )
        return self


# --------------------------------------------------------------------------- errors

Key = str | int
"""One step of a YAML path: a mapping key or a vector index."""
MAX_ERROR_LINES = 20
_OPS = {
    "greater_than_equal": ">=",
    "greater_than": ">",
    "less_than_equal": "<=",
    "less_than": "<",
}


def format_path(keys: Sequence[Key]) -> str:
    """``['controller', 'C', 2]`` -> ``'controller.C[2]'``."""
    out = ""
    for k in keys:
        if isinstance(k, int):
            out += f"[{k}]"
        else:
            out += f".{k}" if out else str(k)
    return out or "(root)"


def _format_loc(loc: tuple[Any, ...]) -> str:
    # pydantic adds tags like 'function-after[...]' or 'list[...]' for nested types.
    keep = [
        p
        for p in loc
        if isinstance(p, int)
        or ("[" not in str(p) and str(p) not in {"float", "int", "str", "bool", "none"})
    ]
    return format_path(keep)


def _unwrap(annotation: Any) -> Any:
    """The non-None member of ``X | None``."""
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if typing.get_origin(annotation) in (typing.Union, types.UnionType) and len(args) == 1:
        return args[0]
    return annotation


def _constraints(annotation: Any) -> list[Any]:
    return [
        m for fi in getattr(annotation, "__metadata__", ()) for m in getattr(fi, "metadata", [fi])
    ]


def range_of(path: tuple[Any, ...] | list[Any]) -> tuple[Any, Any]:
    """(lo, hi) allowed for the number at ``path`` (e.g. ``("controller", "C", 2)``) of
    :class:`Config`; None where unbounded or not a number. Pydantic's location tags in
    ``path`` are skipped."""
    annotation: Any = Config
    meta: list[Any] = []
    for part in path:
        annotation = _unwrap(annotation)
        if isinstance(part, int):
            if typing.get_origin(annotation) is Annotated:
                annotation = annotation.__origin__
            if typing.get_origin(annotation) is not list:
                return None, None
            annotation = typing.get_args(annotation)[0]
            meta = []
        elif isinstance(annotation, type) and issubclass(annotation, BaseModel):
            info = annotation.model_fields.get(str(part))
            if info is not None:  # else a pydantic tag
                annotation, meta = info.annotation, list(info.metadata)
        elif typing.get_origin(annotation) is dict:  # a named entry, e.g. a posture
            annotation, meta = typing.get_args(annotation)[1], []
    meta += _constraints(_unwrap(annotation))
    lo = hi = None
    for m in meta:
        lo = getattr(m, "ge", getattr(m, "gt", lo))
        hi = getattr(m, "le", getattr(m, "lt", hi))
    return lo, hi


def _bounds_text(loc: tuple[Any, ...]) -> str:
    """' (allowed: LO to HI)' for the field at ``loc``, or ''."""
    lo, hi = range_of(loc)
    if lo is None and hi is None:
        return ""

    def num(v: Any, missing: str) -> str:
        return missing if v is None else str(v) if isinstance(v, int) else f"{v:g}"

    return f" (allowed: {num(lo, '-inf')} to {num(hi, 'inf')})"


def _format_error(err: Mapping[str, Any]) -> str:
    loc = tuple(err["loc"])
    path = safe_yaml.clip(_format_loc(loc), 200)
    typ = err["type"]
    ctx = err.get("ctx") or {}
    raw = err.get("input")
    got = safe_yaml.excerpt(raw)
    if typ == "extra_forbidden":
        return (
            f"{path}: unknown key (check the spelling; see {PACKAGE_CONFIG_DIR.name}/default.yaml)"
        )
    if typ in _OPS:
        bound = next(iter(ctx.values())) if ctx else "?"
        return f"{path}: must be {_OPS[typ]} {bound}, got {got}{_bounds_text(loc)}"
    if typ == "finite_number":
        return f"{path}: must be finite, got {got}{_bounds_text(loc)}"
    if typ in {"too_short", "too_long"}:
        n = ctx.get("min_length", ctx.get("max_length"))
        if isinstance(raw, list | tuple | str):
            return f"{path}: must have {n} values, got {len(raw)}: {got}"
        return f"{path}: must have {n} values, got {got}"
    if typ == "literal_error":
        hint = " (quote it: YAML reads off/on/yes/no as booleans)" if isinstance(raw, bool) else ""
        return f"{path}: must be one of {ctx.get('expected')}, got {got}{hint}"
    if typ == "string_pattern_mismatch":
        return f"{path}: must match {ctx.get('pattern')}, got {got}"
    msg = str(err["msg"]).removeprefix("Value error, ")
    if not loc:  # a check across sections: the message names its paths
        return msg
    return f"{path}: {msg} (got {got})"


# --------------------------------------------------------------------------- loading


def validate(data: Any) -> Config:
    """Validate a nested mapping into a :class:`Config`, or raise ConfigError."""
    if not isinstance(data, dict):
        raise ConfigError(f"the configuration must be a mapping, got {safe_yaml.excerpt(data)}")
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors()
        lines = [_format_error(e) for e in errors[:MAX_ERROR_LINES]]
        if len(errors) > MAX_ERROR_LINES:
            lines.append(f"... and {len(errors) - MAX_ERROR_LINES} more")
        raise ConfigError("invalid configuration:\n  " + "\n  ".join(lines)) from None


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """Merge ``over`` into a copy of ``base``: mappings merge, other values replace."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def read_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping (bounded: :mod:`app.safe_yaml`); anything else is a ConfigError."""
    data = safe_yaml.read_file(Path(path))
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must be a mapping at the top level")
    return data


_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_-]{0,63})((?:\[\d{1,6}\])*)")


def parse_key(key: str) -> list[Key]:
    """``'controller.C[2]'`` -> ``['controller', 'C', 2]``; ConfigError if malformed."""
    keys: list[Key] = []
    for part in key.strip().split(".", safe_yaml.MAX_DEPTH):
        m = _SEGMENT.fullmatch(part)
        if m is None:
            raise ConfigError(
                f"--set {safe_yaml.clip(key)!r}: {safe_yaml.clip(part)!r} is not a key "
                "(a name, optionally indexed: controller.C[2])"
            )
        keys.append(m.group(1))
        keys.extend(int(i) for i in re.findall(r"\d+", m.group(2)))
        if len(keys) > safe_yaml.MAX_DEPTH:
            raise ConfigError(
                f"--set {safe_yaml.clip(key)!r}: no key has more than {safe_yaml.MAX_DEPTH} levels"
            )
    return keys


def parse_override(text: str) -> tuple[list[Key], Any]:
    """Parse ``a.b[i]=VALUE`` (VALUE in YAML syntax) into a key path and a value."""
    if "=" not in text:
        raise ConfigError(
            f"--set {safe_yaml.clip(text)!r}: expected KEY=VALUE, e.g. controller.K=[0,0,0,0,0,0]"
        )
    key, _, raw = text.partition("=")
    if not key.strip():
        raise ConfigError(f"--set {safe_yaml.clip(text)!r}: empty key")
    keys = parse_key(key)
    return keys, safe_yaml.loads(raw, f"--set {safe_yaml.clip(format_path(keys), 200)}")


def apply_override(data: dict[str, Any], keys: Sequence[Key], value: Any) -> dict[str, Any]:
    """Return a copy of ``data`` with the nested key path set to ``value`` (the mappings
    and vectors along the path are copied, ``data`` is not changed)."""
    path = safe_yaml.clip(format_path(keys), 200)

    def put(node: Any, i: int) -> Any:
        k, here = keys[i], safe_yaml.clip(format_path(keys[:i]), 200)
        if isinstance(k, int):
            if not isinstance(node, list):
                raise ConfigError(f"--set {path}: {here} is not a vector")
            if k >= len(node):
                raise ConfigError(
                    f"--set {path}: {here} has {len(node)} values (index 0 to {len(node) - 1})"
                )
            out: Any = list(node)
        else:
            if not isinstance(node, dict):
                raise ConfigError(f"--set {path}: {here} is not a section")
            out = dict(node)
            if i + 1 < len(keys) and out.get(k) is None:
                if isinstance(keys[i + 1], int):
                    here = safe_yaml.clip(format_path(keys[: i + 1]), 200)
                    raise ConfigError(f"--set {path}: {here} is not set; set the whole vector")
                out[k] = {}
        out[k] = value if i + 1 == len(keys) else put(out[k], i + 1)
        return out

    if not keys:
        raise ConfigError("--set: empty key")
    return put(data, 0)


def with_values(cfg: Config, values: Mapping[str, Any]) -> Config:
    """A validated copy of ``cfg`` with dotted keys set (``{"loop.pacing": "free"}``)."""
    data = cfg.model_dump(mode="json")
    for key, value in values.items():
        data = apply_override(data, parse_key(key), value)
    return validate(data)


_PRESET_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


def experiment_path(name: str) -> Path:
    """Path of an experiment preset (or of a .yaml file), or a ConfigError listing the
    presets that exist."""
    p = Path(name)
    if p.suffix in {".yaml", ".yml"} and p.exists():
        return p
    cand = config_dir() / "experiments" / f"{name}.yaml"
    if _PRESET_NAME.fullmatch(name) is None or not cand.is_file():
        presets = list_experiments()
        have = f"presets: {', '.join(presets)}" if presets else f"no presets in {cand.parent}"
        raise ConfigError(f"unknown experiment {safe_yaml.clip(name)!r}; {have}")
    return cand


def list_experiments() -> list[str]:
    """Names of the experiment presets in the config directory's experiments/."""
    return sorted(p.stem for p in (config_dir() / "experiments").glob("*.yaml") if p.is_file())


def load(
    experiment: str | None = None,
    overrides: list[str] | None = None,
    base: Path | None = None,
    values: Mapping[str, Any] | None = None,
) -> Config:
    """Load default.yaml, merge an experiment preset, ``--set`` overrides (YAML text) and
    ``values`` (dotted key -> Python value, e.g. ``{"console.host": "::"}``), validate."""
    if base is None:
        base = config_dir() / "default.yaml"
        if not base.is_file():
            src = f"${CONFIG_DIR_ENV}" if os.environ.get(CONFIG_DIR_ENV, "").strip() else "package"
            raise ConfigError(f"{base}: no such file (config directory from the {src})")
    data = read_yaml(base)
    if experiment is not None:
        data = deep_merge(data, read_yaml(experiment_path(experiment)))
    for text in overrides or []:
        keys, value = parse_override(text)
        data = apply_override(data, keys, value)
    for key, value in (values or {}).items():
        data = apply_override(data, parse_key(key), value)
    return validate(data)


def to_yaml(cfg: Config) -> str:
    """The resolved configuration as YAML text, for logs, snapshots and child processes.

    The operator token is redacted (written as null): this text ends up in every session
    log, which any viewer of the console may download."""
    data = cfg.model_dump(mode="json")
    data["console"]["operator_token"] = None
    return yaml.safe_dump(data, sort_keys=False)

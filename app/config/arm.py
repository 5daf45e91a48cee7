"""Config sections of the control loop, the arm and the F/T sensor."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import (
    Field,
    model_validator,
)

from app.config.base import Deg180, Pos_W, Vec6, _Model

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


class AccelerometerConfig(_Model):
    """An accelerometer on the payload at B, its axes S's, sampled by the F/T sensor's
    electronics with each wrench (same clock, same delay: an F/T sensor with a built-in
    accelerometer, or one on the sensor's data acquisition). It gives the inertial
    compensation of a virtual mass lighter than the robot the payload's acceleration of
    the wrench's own instant (app.control.mass_stability). The preset's ATI Gamma has none;
    only the simulated testbed models one."""

    enabled: bool = False
    """False: no accelerometer; B's acceleration comes from the encoders."""
    noise_std_m_s2: Annotated[float, Field(ge=0.0, le=10.0)] = 0.005
    """Standard deviation of the reading's noise per axis [m/s^2] (assumption: a low-noise
    MEMS accelerometer, ~25 ug/sqrt(Hz) over a ~500 Hz anti-alias band)."""
    resolution_m_s2: Annotated[float, Field(ge=1e-9, le=1.0)] = 0.001
    """Quantum of the reading [m/s^2] (assumption)."""
    range_m_s2: Annotated[float, Field(ge=1.0, le=1000.0)] = 78.5
    """Measurement range +/- per axis [m/s^2] (assumption: 8 g)."""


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
    accelerometer: AccelerometerConfig = AccelerometerConfig()
    """Accelerometer at B sampled with the wrench (off: the ATI Gamma has none)."""

    @model_validator(mode="after")
    def _within_range(self) -> SensorConfig:
        for name in ("resolution", "noise_std"):
            for i, (v, r) in enumerate(zip(getattr(self, name), self.range, strict=True)):
                if v > r:
                    raise ValueError(f"{name}[{i}] must be <= range[{i}] = {r}, got {v}")
        return self

"""Config sections of the admittance controller and of safety."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import (
    Field,
)

from app.config.base import GRAVITY_PRESETS, _Model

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

"""The whole configuration: the sections, and checks across them."""

from __future__ import annotations

from typing import Literal

from pydantic import (
    model_validator,
)

from app.config.arm import ArmConfig, LoopConfig, SensorConfig
from app.config.base import ARM_SERVO_PERIOD_S, ARM_WATCHDOG_CYCLES, _Model
from app.config.controller import ControllerConfig, SafetyConfig
from app.config.experiment import ConsoleConfig, ExperimentConfig, LinkConfig
from app.config.hardware import HardwareConfig
from app.config.robot import RobotConfig, SurfaceConfig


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

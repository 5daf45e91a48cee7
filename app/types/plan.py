r"""A teleoperation plan: timed limb targets and the approach they start from (issue 13).

Plain frozen values, resolved once by the loader (:func:`app.experiments.plans.load_plan`):
named postures and per-limb angles are already joint targets [rad] here, one per limb joint
in the models' order (limb 1 yaw, pitch, knee, limb 2 ..., ``3 * robot.limbs.count`` in all).

Timing (what :func:`app.control.plan_schedule.limb_targets_rad` follows): before the first
step the limbs hold the rest posture; a step moves the targets from where the previous
step left them to its ``targets_rad`` over ``[t_start_s, t_start_s + duration_s]``
('linear' or 'cubic' with zero end rates), or, for 'hold', jumps to ``targets_rad`` at
``t_start_s`` and holds them; after a step, its targets are held.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Interpolation = Literal["linear", "cubic", "hold"]
INTERPOLATIONS: tuple[Interpolation, ...] = ("linear", "cubic", "hold")


@dataclass(frozen=True)
class Approach:
    """How the plan starts: the robot's base B free in front of (or resting on) the table."""

    velocity_m_s: tuple[float, float, float]
    """Initial velocity of B in W [m/s] (negative z: towards a level table)."""
    attitude_rpy_deg: tuple[float, float, float]
    """Initial attitude of B, roll, pitch, yaw about W's fixed x, y, z [deg]."""
    angular_velocity_rad_s: tuple[float, float, float]
    """Initial angular velocity of B in W [rad/s]."""
    clearance_m: float = 0.0
    """Gap between the lowest foot and the table at start [m]; 0: resting on it."""


@dataclass(frozen=True)
class PlanStep:
    """One timed step of limb targets."""

    t_start_s: float
    """Start time from the plan's start [s]."""
    duration_s: float
    """How long the step lasts [s] (the ramp, or the hold)."""
    targets_rad: tuple[float, ...]
    """(3 * n_limbs,) joint targets at the end of the step [rad]."""
    interpolation: Interpolation
    label: str = ""
    """What the step does, for the operator ('crouch', 'push off', ...)."""

    @property
    def t_end_s(self) -> float:
        """End time of the step [s]."""
        return self.t_start_s + self.duration_s


@dataclass(frozen=True)
class Plan:
    """A named sequence of limb steps from an approach, on a chosen asteroid."""

    name: str
    description: str
    approach: Approach
    steps: tuple[PlanStep, ...]
    asteroid: str
    """Gravity preset of the emulated body (``controller.gravity.preset``)."""
    horizon_s: float | None = None
    """How long to preview and run [s]; None: until the last step ends."""
    target_radius_m: float = 0.25
    """Radius of the target area around B's start (x, y) the robot must stay in or land
    in [m]."""
    keep_contact: bool = False
    """The robot must keep touching the table from its first contact on (a reach while
    attached); False: it may fly (a hop) but must come back within the target area."""
    attach_tolerance_m: float = 0.005
    """keep_contact plans: how far B may rise above its height at the first contact [m]
    (in micro-gravity nothing holds the feet down; a robot that drifts off fails)."""
    max_contact_force_N: float = 100.0
    """Largest total table contact force the preview accepts [N]."""
    max_tilt_deg: float = 30.0
    """Largest tilt of B from its start attitude the preview accepts [deg]."""
    delay_compensation: str | None = None
    """The testbed's loop-delay compensation while the plan runs
    (``controller.delay_compensation.mode``: off, lead, predictor, passivity); None: the
    configuration's. A landing takes the landing presets' ``predictor``."""

    @property
    def steps_end_s(self) -> float:
        """When the last step ends [s] (0 with no steps)."""
        return max((s.t_end_s for s in self.steps), default=0.0)

    @property
    def duration_s(self) -> float:
        """The plan's length: the horizon, or the end of its last step [s]."""
        return self.horizon_s if self.horizon_s is not None else self.steps_end_s

"""What crosses between the engine process and the console process.

The console never calls into the rig: it sends :class:`Command` objects on a queue and
receives :class:`Snapshot` objects (about 60 Hz) on a pipe. Both are plain picklable
dataclasses of numbers, strings, numpy arrays and typed results (app.types.results); the
pipe pickles them, nothing turns them into dicts on the way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from app.engine.loop import PeriodStats
from app.engine.plan_run import PlanStatus
from app.types.results import LiveImpact

CommandKind = Literal[
    "start",  # start (or resume) the current experiment
    "pause",  # hold: the arm stops, sim time stops
    "reset",  # rebuild the world at the experiment's start state
    "estop",  # emergency stop: zero arm command within one cycle, state FAULT/STOPPED
    "ack_fault",  # the operator acknowledges a FAULT (then "reset" leaves it)
    "set_params",  # payload: {"m": [6], "K": [6], "C": [6], "landing_velocity_m_s": float,
    #           "gravity_m_s2": float, "tilt_deg": float, "friction": float}
    # (any subset); ramped over controller.ramp_time_s
    "set_experiment",  # payload: {"name": str}
    "set_pacing",  # payload: {"pacing": "realtime" | "free"}
    "record",  # payload: {"on": bool}
    "log",  # payload: {"kind": str, "message": str, ...}: a console notice for the log
    "execute",  # payload: {"plan": Plan, "plan_yaml": str, "preview": PreviewResult,
    #           "key": str}: a plan with a passing preview, through the link
    "abort",  # payload: {"why": str}: stop the plan, hold the robot
    "shutdown",
]


@dataclass(frozen=True)
class Command:
    kind: CommandKind
    payload: dict[str, Any] = field(default_factory=dict)
    seq: int = 0
    """Console-side sequence number, echoed in Reply."""


@dataclass(frozen=True)
class Reply:
    """The engine's answer to a command: accepted, or refused with the reason."""

    seq: int
    ok: bool
    message: str = ""


@dataclass(frozen=True)
class ControlParams:
    """The parameters the operator sees and sets (the ``set_params`` payload's keys), as the
    engine holds them now (m, K, C are the controller's targets while a change ramps)."""

    m: tuple[float, ...]
    """(6,) virtual mass and inertia [kg, kg m^2]"""
    K: tuple[float, ...]
    """(6,) virtual stiffness [N/m, N m/rad]"""
    C: tuple[float, ...]
    """(6,) virtual damping [N s/m, N m s/rad]"""
    gravity_m_s2: float
    """Emulated gravity [m/s^2]."""
    landing_velocity_m_s: float
    """[m/s] (applies at the next Reset)."""
    tilt_deg: float
    """Surface tilt [deg] (applies at the next Reset)."""
    friction: float
    """Surface friction coefficient [-] (applies at the next Reset)."""
    ramp_time_s: float
    """How long an m, K, C change ramps [s]."""

    def vector(self, key: str) -> tuple[float, ...]:
        """m, K or C by its payload key."""
        vectors = {"m": self.m, "K": self.K, "C": self.C}
        if key not in vectors:
            raise KeyError(f"no parameter vector {key!r}; one of {sorted(vectors)}")
        return vectors[key]


@dataclass(frozen=True)
class Samples:
    """Decimated per-cycle samples since the previous snapshot (for the live plots)."""

    t_s: np.ndarray
    """(n,) [s]"""
    wrench_comp_B_W: np.ndarray
    """(n, 6) compensated wrench [N, N m]"""
    v_B_W: np.ndarray
    """(n, 6) robot base twist: measured from the arm's kinematics [m/s, rad/s]"""
    p_tip_W: np.ndarray
    """(n, 3) end-tip position [m]"""
    v_ref_W: np.ndarray
    """(n, 3) reference-world base velocity (NaN where no reference runs) [m/s]"""


@dataclass(frozen=True)
class Snapshot:
    """The state the console shows, sent at about 60 Hz."""

    t_s: float
    """Sim time [s]."""
    experiment: str
    running: bool
    pacing: str
    loop_rate_hz: float
    """Achieved control rate over the last second [Hz]."""
    real_time_factor: float
    safety_state: str
    safety_reason: str
    contact: bool
    """Any foot in contact with the surface."""
    q_arm_rad: np.ndarray
    """(7,) arm joint angles for the 3D view."""
    p_B_W: np.ndarray
    """(3,) robot base position [m]"""
    quat_W_B: np.ndarray
    """(4,) robot base orientation (w, x, y, z)"""
    q_limbs_rad: np.ndarray
    """(n_limbs*3,) limb joint angles [rad]"""
    foot_force_W: np.ndarray
    """(n_feet, 3) contact force per foot [N]"""
    foot_pos_W: np.ndarray
    """(n_feet, 3) foot positions [m]"""
    wrench_S: np.ndarray
    """(6,) measured wrench (raw) in S"""
    p_S_W: np.ndarray
    """(3,) sensor position [m]"""
    quat_W_S: np.ndarray
    """(4,) sensor orientation"""
    reference_p_B_W: np.ndarray | None
    reference_quat_W_B: np.ndarray | None
    samples: Samples
    params: ControlParams
    """The operator's parameters as the engine holds them."""
    impacts: tuple[LiveImpact, ...]
    """Impact table rows, one per world (its latest contact), with the eq. (20)-(21)
    predictions."""
    recording: bool
    log_path: str | None
    missed_deadlines: int
    loop_stats: PeriodStats | None = None
    """Period statistics of the paced loop (updated once a second; None before the first)."""
    safety_acknowledged: bool = False
    """In FAULT: the operator acknowledged it (Reset allowed)."""
    events: list[dict[str, Any]] = field(default_factory=list)
    """The newest session events, oldest first: {"t_s", "kind", "message"[, "who"]}."""
    plan: PlanStatus | None = None
    """The plan being executed (or the last one, with its outcome), None before any."""

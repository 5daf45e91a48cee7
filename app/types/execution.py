"""Records of a plan's execution for the session log's ``/preview/*`` channels (issue 13).

Plain frozen values built by the engine's plan run (app.engine.plan_run) and written by
the recorder (app.recording.messages turns each into one message). Session time ``t_s``
is the experiment time of the robot's session; plan time ``t_plan_s`` is 0 at the plan's
start (the two are equal in a run that began when its first command arrived).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class PlanSample:
    """One sample of a predicted base motion (``/preview/predicted/<world>``)."""

    world: str
    """'emulation' or 'reference': which preview predicted it."""
    t_s: float
    """Session time the prediction is for [s]."""
    t_plan_s: float
    """Plan time [s]."""
    p_B_W: np.ndarray
    """(3,) [m]"""
    quat_W_B: np.ndarray
    """(4,) (w, x, y, z)"""
    v_B_W: np.ndarray
    """(3,) [m/s]"""
    w_B_W: np.ndarray
    """(3,) [rad/s]"""


@dataclass(frozen=True)
class PlanError:
    """Executed minus predicted at one instant, while the plan runs (``/preview/error``)."""

    t_s: float
    t_plan_s: float
    position_error_m: float
    attitude_error_rad: float
    velocity_error_m_s: float
    angular_velocity_error_rad_s: float


@dataclass(frozen=True)
class LinkRecord:
    """A packet on the link: sent, arrived, lost or stale (``/preview/link``)."""

    t_s: float
    """When this happened, on the link's clock [s]."""
    direction: str
    """'uplink' (console to robot) or 'downlink' (telemetry)."""
    kind: str
    """'begin', 'step' or 'telemetry'."""
    step: int
    """Plan step index (-1 for begin and telemetry)."""
    status: str
    """'sent', 'arrived', 'lost' or 'stale' (arrived after a later step: ignored)."""
    sent_s: float
    """Send time [s]."""
    delay_s: float | None
    """One-way delay [s] (None: lost, or not known at sending)."""


@dataclass(frozen=True)
class PlanVerdict:
    """A go/no-go checklist (``/preview/verdict``): the preview's, or re-evaluated on what
    happened."""

    t_s: float
    source: str
    """'preview' or 'executed'."""
    verdict: str
    """'go' or 'no-go'."""
    checks: tuple[dict[str, Any], ...]
    """Each {name, passed, value, limit, unit, reason, world}."""


@dataclass(frozen=True)
class PlanComparisonRecord:
    """The summary of predicted against executed at the end of a run
    (``/preview/comparison``): JSON-ready dicts (app.analysis.plan_compare)."""

    t_s: float
    plan: str
    link: dict[str, float]
    """{'delay_s', 'jitter_s', 'loss'} of the link in force."""
    comparison: dict[str, Any]
    status: str
    """'completed', 'aborted: <why>' or 'faulted: <why>'."""
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Attachment:
    """A file stored in the log (e.g. the plan YAML)."""

    name: str
    media_type: str
    data: bytes
    t_s: float = 0.0

r"""What a plan preview predicts: trajectories, events and a go/no-go checklist (issue 13).

msgspec Structs, built by :func:`app.experiments.preview.preview_plan`. Trajectory arrays are
lists of plain floats (one row per sample), so a result is JSON as it is; ``mgemu preview
--json`` prints :meth:`PreviewResult.summary` (metrics, not whole arrays).
"""

from __future__ import annotations

from typing import Any, Literal

import msgspec


class Check(msgspec.Struct, frozen=True):
    """One line of the verdict: a predicted value against its limit."""

    name: str
    """Short name, e.g. 'escape velocity'."""
    passed: bool
    value: float | None
    """The predicted value (None: the check does not apply; it then passes)."""
    limit: float | None
    """The limit it is compared with."""
    unit: str
    reason: str
    """Why it passed or failed, in one sentence with numbers and units."""
    world: str = ""
    """'reference', 'emulation', or '' for the plan itself."""


class Events(msgspec.Struct, frozen=True):
    """Contact events of one world (None: did not happen within the horizon)."""

    touchdown_s: float | None
    """First contact with the table after a flight (or the start, resting on it) [s]."""
    liftoff_s: float | None
    """Last time every foot left the table for good [s] (None: still in contact)."""


class Trajectory(msgspec.Struct, frozen=True):
    """Predicted motion of B (rows: samples)."""

    t_s: list[float]
    p_B_W: list[list[float]]
    """(n, 3) position of B in W [m]."""
    quat_W_B: list[list[float]]
    """(n, 4) attitude (w, x, y, z)."""
    v_B_W: list[list[float]]
    """(n, 3) velocity of B's origin in W [m/s]."""
    w_B_W: list[list[float]]
    """(n, 3) angular velocity in W [rad/s]."""
    q_limbs_rad: list[list[float]]
    """(n, 3 n_limbs) limb joint angles [rad]."""


class WorldPrediction(msgspec.Struct, frozen=True):
    """One world's prediction."""

    world: str
    """'reference' (free-floating, pure MuJoCo) or 'emulation' (the testbed + controller)."""
    trajectory: Trajectory
    events: Events
    metrics: dict[str, float | None]
    """Summary numbers with units in the key (e.g. 'max_speed_m_s')."""
    wall_s: float
    """Wall time the prediction took [s]."""


Verdict = Literal["go", "no-go"]


class PreviewResult(msgspec.Struct, frozen=True):
    """The verdict and what it rests on."""

    plan: str
    verdict: Verdict
    checks: list[Check]
    predicted: dict[str, WorldPrediction]
    """By world name: 'reference', and 'emulation' when it ran."""
    duration_s: float
    """The previewed horizon [s]."""

    def summary(self) -> dict[str, Any]:
        """JSON-ready: verdict, checks, per-world events and metrics (no arrays)."""
        return {
            "plan": self.plan,
            "verdict": self.verdict,
            "duration_s": self.duration_s,
            "checks": msgspec.to_builtins(self.checks),
            "predicted": {
                name: {
                    "events": msgspec.to_builtins(w.events),
                    "metrics": dict(w.metrics),
                    "wall_s": w.wall_s,
                    "samples": len(w.trajectory.t_s),
                }
                for name, w in self.predicted.items()
            },
        }

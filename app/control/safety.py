"""Limit checks and the safety state machine.

States::

    IDLE --arm--> ARMED --start--> RUNNING --pause--> PAUSED --start--> RUNNING
    ARMED/RUNNING/PAUSED --stop--> STOPPED --reset--> IDLE
    any state --estop / fault / a failed check--> FAULT --acknowledge--> FAULT (acknowledged)
    FAULT (acknowledged) --reset--> IDLE

Only RUNNING passes commands; IDLE, ARMED and PAUSED hold the arm (zero command), STOPPED
and FAULT keep it stopped. The checks run in every state (:meth:`SafetySupervisor.check`):
a violation faults from any state. Leaving FAULT takes an explicit operator
:meth:`~SafetySupervisor.acknowledge` (refused while a check still fails), then
:meth:`~SafetySupervisor.reset`. Every transition is recorded as an
:class:`~app.types.telemetry.Event` (kind ``"safety"``) with its reason and who asked.

The supervisor is pure: no I/O, no clock; the caller passes the time ``t_s`` [s].
:meth:`SafetySupervisor.check` runs every control cycle, so it works on Python scalars
and precomputed tuples (a few microseconds), not on numpy temporaries.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from app.control import kernels
from app.errors import SafetyError
from app.types.telemetry import Event

if TYPE_CHECKING:
    from app.config import Config

AXES = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
AXIS_UNITS = ("N", "N", "N", "N m", "N m", "N m")
JOINT_MARGIN_DEG = 0.5
"""Stop this close to a joint position limit [deg] (the IK slows down well before)."""
QD_TOLERANCE = 1e-6
"""Relative tolerance on the joint velocity limits [-] (rounding in the IK's scaling)."""


class SafetyState(Enum):
    IDLE = "IDLE"
    ARMED = "ARMED"
    RUNNING = "RUNNING"
    PAUSED = "PAUSED"
    STOPPED = "STOPPED"
    FAULT = "FAULT"


@dataclass(frozen=True)
class SafetyLimits:
    """Thresholds of the per-cycle checks (all in SI units, joint angles in rad)."""

    wrench_limit_S: tuple[float, ...]
    """(6,) stop when |wrench_S[i]| exceeds this [N, N m] (fraction x sensor range)."""
    wrench_range_S: tuple[float, ...]
    """(6,) sensor range per axis [N, N m] (for the messages)."""
    force_limit_fraction: float
    stale_cycles: int
    """Stop when no new F/T sample arrived for this many cycles."""
    max_lost_fraction: float
    max_tip_speed_m_s: float
    joint_limits_rad: tuple[float, ...]
    """(7,) symmetric joint position limits +/- [rad]."""
    joint_stop_rad: tuple[float, ...]
    """(7,) stop when |q| exceeds this: limit minus JOINT_MARGIN_DEG [rad]."""
    qd_limits_rad_s: tuple[float, ...]
    """(7,) joint velocity limits [rad/s]."""
    workspace_min_W: tuple[float, float, float]
    """Lower corner of the allowed flange box in W [m]."""
    workspace_max_W: tuple[float, float, float]
    """Upper corner of the allowed flange box in W [m]."""

    @classmethod
    def from_config(cls, cfg: Config) -> SafetyLimits:
        """Limits from the ``safety``, ``sensor`` and ``arm`` sections of the config."""
        frac = cfg.safety.force_limit_fraction
        q_lim = tuple(math.radians(d) for d in cfg.arm.joint_limits_deg)
        margin = math.radians(JOINT_MARGIN_DEG)
        lo, hi = cfg.arm.workspace.min_m, cfg.arm.workspace.max_m
        return cls(
            wrench_limit_S=tuple(frac * r for r in cfg.sensor.range),
            wrench_range_S=tuple(float(r) for r in cfg.sensor.range),
            force_limit_fraction=frac,
            stale_cycles=cfg.safety.stale_cycles,
            max_lost_fraction=cfg.safety.max_lost_fraction,
            max_tip_speed_m_s=cfg.safety.max_tip_speed_m_s,
            joint_limits_rad=q_lim,
            joint_stop_rad=tuple(max(q - margin, 0.0) for q in q_lim),
            qd_limits_rad_s=tuple(cfg.arm.joint_velocity_limits_rad_s),
            workspace_min_W=(lo[0], lo[1], lo[2]),
            workspace_max_W=(hi[0], hi[1], hi[2]),
        )

    def kernel_params(self) -> np.ndarray:
        """(SAFETY_SIZE,) the array checks' limits in
        :func:`app.control.kernels.limits_hold`'s layout."""
        qd = [m * (1.0 + QD_TOLERANCE) for m in self.qd_limits_rad_s]
        return np.array(
            [*self.wrench_limit_S, *self.joint_stop_rad, *self.workspace_min_W,
             *self.workspace_max_W, self.max_tip_speed_m_s, *qd]
        )  # fmt: skip


class SafetyInputs(NamedTuple):
    """What one control cycle hands to :meth:`SafetySupervisor.check` (immutable)."""

    wrench_S: np.ndarray
    """(6,) measured raw wrench in S [N, N m]."""
    sample_age_cycles: int
    """Cycles since the last new F/T sample (0: a fresh sample this cycle)."""
    lost_fraction: float
    """Fraction of F/T records lost over the last second [-]."""
    sensor_status: int
    """F/T status word (0 healthy)."""
    arm_status: int
    """Arm servo status word (0 healthy)."""
    q_arm_rad: np.ndarray
    """(7,) measured joint angles [rad]."""
    p_flange_W: np.ndarray
    """(3,) flange position from forward kinematics, in W [m]."""
    tip_speed_cmd_m_s: float
    """Commanded end-tip linear speed [m/s]."""
    qd_cmd_rad_s: np.ndarray
    """(7,) joint velocity command about to be sent [rad/s]."""
    command_acked: bool = True
    """The arm acknowledged the previous command (always True in simulation)."""


_LEGAL: dict[str, tuple[SafetyState, ...]] = {
    "arm": (SafetyState.IDLE,),
    "start": (SafetyState.ARMED, SafetyState.PAUSED),
    "pause": (SafetyState.RUNNING,),
    "stop": (SafetyState.ARMED, SafetyState.RUNNING, SafetyState.PAUSED),
    "acknowledge": (SafetyState.FAULT,),
    "reset": (SafetyState.FAULT, SafetyState.STOPPED),
}
_WITH_REASON = (SafetyState.PAUSED, SafetyState.STOPPED, SafetyState.FAULT)
_ZERO7 = np.zeros(7)
_NUMBER = re.compile(r"[-+]?[0-9][0-9.e+-]*")


def _shape(reason: str) -> str:
    """A reason with its numbers blanked: 'no new F/T sample for 8 cycles' and '... 9
    cycles' are the same kind of fault."""
    return _NUMBER.sub("#", reason)


class SafetySupervisor:
    """The safety state machine plus the per-cycle limit checks."""

    def __init__(self, limits: SafetyLimits, compiled: bool = False) -> None:
        """compiled: the per-cycle array checks by :func:`app.control.kernels.limits_hold`
        (the reference's messages are built only when one fails)."""
        self.limits = limits
        self._kernel_limits = limits.kernel_params() if compiled else None
        if compiled:
            kernels.load()
        self._state = SafetyState.IDLE
        self._reason = ""
        self._acknowledged = False
        self._violation: str | None = None
        self._further: set[str] = set()
        self._events: list[Event] = []

    @property
    def state(self) -> SafetyState:
        return self._state

    @property
    def reason(self) -> str:
        """Why the arm is paused, stopped or faulted ("" in IDLE, ARMED, RUNNING)."""
        return self._reason

    @property
    def acknowledged(self) -> bool:
        """In FAULT: the operator has acknowledged it (Reset is allowed)."""
        return self._acknowledged

    @property
    def violation(self) -> str | None:
        """The limit the latest :meth:`check` found violated, or None when all held."""
        return self._violation

    # ------------------------------------------------------------------ transitions

    def _go(self, t_s: float, to: SafetyState, reason: str, message: str, who: str = "") -> Event:
        frm = self._state
        self._state = to
        self._reason = reason if to in _WITH_REASON else ""
        self._acknowledged = False
        self._further = {_shape(reason)} if to is SafetyState.FAULT else set()
        data: dict[str, object] = {"from": frm.value, "to": to.value, "reason": reason}
        if who:
            data["who"] = who
        ev = Event(t_s=t_s, kind="safety", message=message, data=data)
        self._events.append(ev)
        return ev

    def _require(self, action: str) -> None:
        legal = _LEGAL[action]
        if self._state not in legal:
            allowed = " or ".join(s.value for s in legal)
            hint = ""
            if self._state is SafetyState.FAULT:
                hint = " (acknowledge the fault, then reset)"
            raise SafetyError(
                f"cannot {action} in state {self._state.value}{hint}; "
                f"{action} is allowed from {allowed}"
            )

    def arm(self, t_s: float, who: str = "") -> Event:
        """IDLE -> ARMED: checks run, the arm holds its pose (zero command)."""
        self._require("arm")
        return self._go(t_s, SafetyState.ARMED, "operator armed", "armed", who)

    def start(self, t_s: float, who: str = "") -> Event:
        """ARMED -> RUNNING, or PAUSED -> RUNNING (resume): commands pass the gate."""
        self._require("start")
        resume = self._state is SafetyState.PAUSED
        msg = "resumed" if resume else "running"
        return self._go(t_s, SafetyState.RUNNING, f"operator {msg}", msg, who)

    def pause(self, t_s: float, reason: str = "operator pause", who: str = "") -> Event:
        """RUNNING -> PAUSED: the arm holds its pose, nothing integrates."""
        self._require("pause")
        return self._go(t_s, SafetyState.PAUSED, reason, f"paused: {reason}", who)

    def stop(self, t_s: float, reason: str = "operator stop", who: str = "") -> Event:
        """ARMED/RUNNING/PAUSED -> STOPPED (operator stop or end of the experiment)."""
        self._require("stop")
        return self._go(t_s, SafetyState.STOPPED, reason, f"stopped: {reason}", who)

    def estop(self, t_s: float, who: str = "", why: str = "") -> Event:
        """Any state -> FAULT "emergency stop [by who][: why]". Never refused."""
        reason = "emergency stop" + (f" by {who}" if who else "") + (f": {why}" if why else "")
        return self.fault(t_s, reason, who)

    def fault(self, t_s: float, reason: str, who: str = "") -> Event:
        """Any state -> FAULT. A fault while already in FAULT is logged (once per reason);
        the first reason stays, and a new fault needs a new acknowledgement."""
        if self._state is SafetyState.FAULT:
            data: dict[str, object] = {"from": "FAULT", "to": "FAULT", "reason": reason}
            if who:
                data["who"] = who
            ev = Event(t_s=t_s, kind="safety", message=f"further fault: {reason}", data=data)
            self._acknowledged = False
            if _shape(reason) not in self._further:  # once per kind, not once per cycle
                self._further.add(_shape(reason))
                self._events.append(ev)
            return ev
        return self._go(t_s, SafetyState.FAULT, reason, f"FAULT: {reason}", who)

    def acknowledge(self, t_s: float, who: str = "") -> Event:
        """The operator acknowledges the FAULT (refused while a check still fails)."""
        self._require("acknowledge")
        if self._acknowledged:
            raise SafetyError("the fault is already acknowledged; press Reset")
        if self._violation is not None:
            raise SafetyError(f"cannot acknowledge while a limit is violated: {self._violation}")
        self._acknowledged = True
        data: dict[str, object] = {"from": "FAULT", "to": "FAULT", "reason": self._reason}
        if who:
            data["who"] = who
        ev = Event(t_s=t_s, kind="safety", message=f"fault acknowledged: {self._reason}", data=data)
        self._events.append(ev)
        return ev

    def reset(self, t_s: float, who: str = "") -> Event:
        """STOPPED -> IDLE, or an acknowledged FAULT -> IDLE: the explicit operator reset."""
        self._require("reset")
        if self._state is SafetyState.FAULT and not self._acknowledged:
            raise SafetyError("cannot reset an unacknowledged FAULT; acknowledge it first")
        return self._go(t_s, SafetyState.IDLE, "operator reset", "reset", who)

    def drain_events(self) -> list[Event]:
        """Events since the previous call, oldest first."""
        out, self._events = self._events, []
        return out

    # ------------------------------------------------------------------ per cycle

    def check(self, t_s: float, inputs: SafetyInputs) -> bool:
        """Run every limit check, in every state; a violation goes to FAULT at once.

        Returns True when the command may be sent (state RUNNING and no violation).
        """
        reason = violation(self.limits, inputs, self._kernel_limits)
        self._violation = reason
        if reason is not None:
            self.fault(t_s, reason)
            return False
        return self._state is SafetyState.RUNNING

    def gate(self, qd_cmd_rad_s: np.ndarray) -> np.ndarray:
        """The command if RUNNING and finite, else zeros(7). Never returns NaN."""
        if self._state is not SafetyState.RUNNING:
            return _ZERO7.copy()
        if not all(map(math.isfinite, qd_cmd_rad_s.tolist())):
            return _ZERO7.copy()
        return qd_cmd_rad_s


# ---------------------------------------------------------------------- the checks


def violation(
    lim: SafetyLimits, x: SafetyInputs, kernel_limits: np.ndarray | None = None
) -> str | None:
    """The first violated limit as an operator message, or None when all limits hold.

    kernel_limits: ``lim.kernel_params()``: the array checks compiled first; when they
    all hold only the scalar ones can fail (the same message as without)."""
    if kernel_limits is not None and kernels.limits_hold(
        x.wrench_S, x.q_arm_rad, x.p_flange_W, x.tip_speed_cmd_m_s, x.qd_cmd_rad_s,
        kernel_limits,
    ):  # fmt: skip
        return _check_sensor(lim, x) or _check_acked(x)
    return (
        _check_sensor(lim, x)
        or _check_wrench(lim, x.wrench_S.tolist())
        or _check_joints(lim, x.q_arm_rad.tolist())
        or _check_workspace(lim, x.p_flange_W.tolist())
        or _check_command(lim, x)
    )


def _check_sensor(lim: SafetyLimits, x: SafetyInputs) -> str | None:
    if x.sample_age_cycles >= lim.stale_cycles:
        return f"no new F/T sample for {x.sample_age_cycles} cycles"
    if not x.lost_fraction <= lim.max_lost_fraction:
        return (
            f"{100 * x.lost_fraction:.1f}% of F/T records lost in the last second "
            f"(limit {100 * lim.max_lost_fraction:g}%)"
        )
    if x.sensor_status != 0:
        return f"sensor status 0x{x.sensor_status & 0xFFFFFFFF:08X}"
    if x.arm_status != 0:
        return f"arm status 0x{x.arm_status & 0xFFFFFFFF:08X}"
    return None


def _check_wrench(lim: SafetyLimits, w: list[float]) -> str | None:
    if len(w) != 6:
        return f"F/T wrench has {len(w)} values, expected 6"
    for i in range(6):
        v, m = w[i], lim.wrench_limit_S[i]
        if not -m <= v <= m:
            if math.isnan(v):
                return "NaN in the F/T wrench"
            return (
                f"{AXES[i]} = {v:.1f} {AXIS_UNITS[i]} beyond "
                f"{100 * lim.force_limit_fraction:g}% of the "
                f"±{lim.wrench_range_S[i]:g} {AXIS_UNITS[i]} range"
            )
    return None


def _check_joints(lim: SafetyLimits, q: list[float]) -> str | None:
    if len(q) != 7:
        return f"arm reports {len(q)} joint angles, expected 7"
    for i in range(7):
        v, m = q[i], lim.joint_stop_rad[i]
        if not -m <= v <= m:
            if math.isnan(v):
                return "NaN in the joint angles"
            return (
                f"joint {i + 1} at {math.degrees(v):.1f} deg, "
                f"limit ±{math.degrees(lim.joint_limits_rad[i]):g}"
            )
    return None


def _check_workspace(lim: SafetyLimits, p: list[float]) -> str | None:
    if len(p) != 3:
        return f"flange position has {len(p)} values, expected 3"
    for i, name in enumerate("xyz"):
        v, lo, hi = p[i], lim.workspace_min_W[i], lim.workspace_max_W[i]
        if not lo <= v <= hi:
            if math.isnan(v):
                return "NaN in the flange position"
            if v > hi:
                return f"flange outside the workspace box: {name} = {v:.2f} m > {hi:g} m"
            return f"flange outside the workspace box: {name} = {v:.2f} m < {lo:g} m"
    return None


def _check_command(lim: SafetyLimits, x: SafetyInputs) -> str | None:
    s = x.tip_speed_cmd_m_s
    if not s <= lim.max_tip_speed_m_s:
        if math.isnan(s):
            return "NaN in the commanded tip speed"
        return f"commanded tip speed {s:.2f} m/s > {lim.max_tip_speed_m_s:g} m/s"
    qd = x.qd_cmd_rad_s.tolist()
    if len(qd) != 7:
        return f"joint velocity command has {len(qd)} values, expected 7"
    for i in range(7):
        v, m = qd[i], lim.qd_limits_rad_s[i] * (1.0 + QD_TOLERANCE)
        if not -m <= v <= m:
            if math.isnan(v):
                return "NaN in the joint velocity command"
            return (
                f"joint {i + 1} velocity command {v:.2f} rad/s beyond "
                f"±{lim.qd_limits_rad_s[i]:g} rad/s"
            )
    return _check_acked(x)


def _check_acked(x: SafetyInputs) -> str | None:
    if not x.command_acked:
        return "the arm did not acknowledge the last command"
    return None

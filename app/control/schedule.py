r"""An experiment as inputs over time: settle and tare, launch ramp, emulation, pulses.

Experiment time ``t`` is 0 when the emulation starts (the robot has its landing velocity);
the settle and launch phases happen at negative times. The launch ramp brings the virtual
body smoothly (cosine profile) from rest to the landing velocity, so no inertial force
spike reaches eq. (1); it covers ``v0 * ramp_s / 2`` of travel. The launch then coasts at
the landing velocity for ``experiment.launch_coast_s`` (``v0 * coast_s`` of travel) before
eq. (1) takes over: the arm's tracking error and the limbs' swing from the ramp decay
first. Handed over at the ramp's end, B was 0.23 mm/s ahead of the virtual body (the arm
catching up the ramp's tracking lag), momentum eq. (1) took in through the sensor: the soft
landing's emulated body flew ~0.12 mm/s fast for the whole flight (~5 ms early;
tests/experiments/test_launch_handover.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from app.config import Config

Phase = Literal["settle", "launch", "emulate", "done"]
TARE_WINDOW_S = 0.1
"""Length of the still window at the end of settling whose mean is the sensor bias [s]."""


@dataclass(frozen=True)
class Schedule:
    settle_s: float
    ramp_s: float
    coast_s: float
    """Time at the landing velocity between the ramp and the emulation [s]."""
    duration_s: float
    twist0_W: np.ndarray
    """(6,) initial twist of the emulated body at t = 0 [m/s, rad/s]."""
    pulse_start_s: float
    pulse_end_s: float
    pulse_wrench_W: np.ndarray

    @classmethod
    def from_config(cls, cfg: Config) -> Schedule:
        ex = cfg.experiment
        twist0 = np.asarray(ex.initial_twist_W, float).copy()
        twist0[2] -= ex.landing_velocity_m_s
        moving = bool(np.any(twist0 != 0.0))
        p = ex.pulse
        return cls(
            settle_s=ex.settle_s,
            ramp_s=0.4 if moving else 0.0,
            coast_s=ex.launch_coast_s if moving else 0.0,
            duration_s=ex.duration_s,
            twist0_W=twist0,
            pulse_start_s=p.start_s if p else math.inf,
            pulse_end_s=p.start_s + p.duration_s if p else math.inf,
            pulse_wrench_W=np.asarray(p.wrench_W, float) if p else np.zeros(6),
        )

    @property
    def t_begin(self) -> float:
        """Experiment time of the first cycle [s] (negative)."""
        return -(self.settle_s + self.launch_s)

    @property
    def launch_s(self) -> float:
        """Length of the launch: ramp and coast [s]."""
        return self.ramp_s + self.coast_s

    @property
    def launch_drop_m(self) -> np.ndarray:
        """(3,) displacement of B during the launch, ramp and coast [m]."""
        return self.twist0_W[:3] * (self.ramp_s / 2.0 + self.coast_s)

    def phase(self, t: float) -> Phase:
        if t < -self.launch_s:
            return "settle"
        if t < 0.0:
            return "launch"
        if t < self.duration_s:
            return "emulate"
        return "done"

    def in_tare_window(self, t: float) -> bool:
        """True during the still window at the end of settling."""
        end = -self.launch_s
        return end - TARE_WINDOW_S <= t < end

    def launch_twist(self, t: float) -> np.ndarray:
        """Prescribed twist during the launch: the ramp (cosine from 0 to twist0), then
        twist0 through the coast."""
        s = (t + self.launch_s) / self.ramp_s if self.ramp_s > 0 else 1.0
        s = min(max(s, 0.0), 1.0)
        return self.twist0_W * 0.5 * (1.0 - math.cos(math.pi * s))

    def pulse(self, t: float) -> np.ndarray:
        """External wrench pushing on the robot at time t, in W."""
        if self.pulse_start_s <= t < self.pulse_end_s:
            return self.pulse_wrench_W
        return np.zeros(6)

"""A minimal engine-like 1 kHz loop over a HardwareRig with the safety supervisor.

Two clocks, so that no test depends on how a loaded machine schedules its threads:
:meth:`MiniLoop.run` is clocked by the F/T stream (each cycle waits, event-bounded, for a
new sample: no cycle can go stale through jitter), for healthy streaming and for faults
that arrive *in* samples; :meth:`MiniLoop.run_paced` runs at the period whether samples
come or not, for outages that last until the loop has faulted (so the stale count is
exact however slowly the loop gets to run).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from app.config import Config
from app.control.safety import SafetyInputs, SafetyLimits, SafetyState, SafetySupervisor
from app.hardware.rig import HardwareRig
from app.model.pa10 import PA10Kinematics
from tests._wait import on_samples

QD_CMD = np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


@dataclass
class Cycle:
    age: int
    status: int
    state: SafetyState
    reason: str


class MiniLoop:
    """Reads the rig, checks safety, sends the gated command, once per period."""

    def __init__(self, rig: HardwareRig, cfg: Config, period_s: float = 0.001) -> None:
        self.rig, self.period_s = rig, period_s
        self.kin = PA10Kinematics.from_config(cfg.arm)
        self.sup = SafetySupervisor(SafetyLimits.from_config(cfg))
        self.sup.arm(0.0)
        self.sup.start(0.0)
        self.cycles: list[Cycle] = []
        self._seq: int | None = None
        self._age = 0
        self.silent = False
        """True: skip sending commands (an engine that stalls)."""

    def step(self) -> Cycle:
        s = self.rig.sensor.read()
        assert s is not None
        if s.seq != self._seq:
            self._seq, self._age = s.seq, 0
        else:
            self._age += 1
        a = self.rig.arm.read()
        x = SafetyInputs(
            wrench_S=s.wrench_S,
            sample_age_cycles=self._age,
            lost_fraction=self.rig.sensor.stats().lost_fraction,
            sensor_status=s.status,
            arm_status=a.status,
            q_arm_rad=a.q_rad,
            p_flange_W=self.kin.fk(a.q_rad).p,
            tip_speed_cmd_m_s=0.0,
            qd_cmd_rad_s=QD_CMD,
            command_acked=self.rig.arm.command_acked(),
        )
        self.sup.check(self.rig.clock(), x)
        if not self.silent:
            self.rig.arm.command(self.sup.gate(QD_CMD))
        c = Cycle(self._age, s.status, self.sup.state, self.sup.reason)
        self.cycles.append(c)
        return c

    def run(self, n: int, until_fault: bool = False) -> int:
        """Run up to n cycles, each on a new F/T sample; return the cycles run."""
        done = (lambda: self.sup.state is SafetyState.FAULT) if until_fault else None
        return on_samples(self.rig.sensor, n, self.step, until=done, after_seq=self._seq)

    def run_paced(self, n: int, until_fault: bool = False) -> int:
        """Run up to n cycles at the period (absolute deadlines), new sample or not;
        return the cycles run."""
        next_t = time.perf_counter()
        for i in range(n):
            c = self.step()
            if until_fault and c.state is SafetyState.FAULT:
                return i + 1
            next_t += self.period_s
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        return n

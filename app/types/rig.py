"""The small interfaces between the engine and a rig (simulated or real).

The engine only ever sees what real hardware gives: timestamped joint angles and
velocities, a timestamped F/T wrench, and time. A simulated rig may additionally expose
ground truth through :meth:`Rig.truth`, which the engine records for analysis but never
passes to the controller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from app.types.telemetry import BodyTruth


class WrenchSample(NamedTuple):
    """One F/T record as the sensor delivers it (immutable; a tuple: built every cycle, at
    a third of a frozen dataclass's cost)."""

    t_s: float
    """Sample time [s] (rig clock)."""
    wrench_S: np.ndarray
    """(6,) force [N] and torque [N m] in the sensor frame S, bias not removed."""
    seq: int
    """Sequence number of the record (gaps = lost records)."""
    status: int = 0
    """Device status word; 0 is healthy."""
    accel_S: np.ndarray | None = None
    """(3,) the accelerometer at B sampled with this wrench, in S's axes [m/s^2]: B's
    acceleration minus gravity (at rest it reads g upwards); None: there is none
    (``sensor.accelerometer``)."""


class ArmState(NamedTuple):
    """Joint state of the arm as its servo interface reports it (immutable, as
    :class:`WrenchSample`)."""

    t_s: float
    q_rad: np.ndarray
    """(7,) joint angles [rad]."""
    qd_rad_s: np.ndarray
    """(7,) joint velocities [rad/s]."""
    seq: int = 0
    status: int = 0
    """Servo status word; 0 is healthy (non-zero: braked, fault...)."""
    t_sample_s: float | None = None
    """When the arm took the sample, on its own servo clock [s] (regular, its cycles);
    None: ``t_s`` is that time. ``t_s`` is when the host received it (a network's jitter):
    differences of the angles are timed by this one (:meth:`sample_time_s`)."""

    @property
    def sample_time_s(self) -> float:
        """The sample's time for differencing its angles [s] (``t_sample_s`` or ``t_s``)."""
        return self.t_s if self.t_sample_s is None else self.t_sample_s


@dataclass(frozen=True)
class DriverHealth:
    """What the drivers report about their links, every cycle (all zeros/True when healthy)."""

    ft_lost_fraction: float = 0.0
    """Fraction of F/T records lost (sequence gaps) over the driver's window [0..1]."""
    arm_command_acked: bool = True
    """The arm acknowledged the latest command within its window."""
    ft_status: int = 0
    """First non-zero F/T status word since the previous health() (0: none) (issue 9)."""
    arm_link_fault: str | None = None
    """The arm link's fault by name (non-finite state, session lost, loss budget) (issue 15)."""

    @staticmethod
    def healthy() -> DriverHealth:
        """A rig whose links cannot fail (the simulation)."""
        return DriverHealth()


@dataclass(frozen=True)
class RigTruth:
    """Simulator ground truth, for logging and display only (never the controller)."""

    robot: BodyTruth
    """State of the robot carried by the arm."""
    q_arm_rad: np.ndarray
    """(7,) true arm joint angles [rad] (the encoders report a quantized, noisy copy)."""
    p_feet_W: np.ndarray
    """(n_feet, 3) foot (or probe tip) positions in W [m], the points the foot forces act at."""


@runtime_checkable
class ForceTorqueSensor(Protocol):
    def read(self) -> WrenchSample | None:
        """Latest sample, or None if none has arrived yet."""
        ...

    def tare(self) -> None:
        """Ask the device for a software bias (no-op where the device has none)."""
        ...


@runtime_checkable
class Arm(Protocol):
    def read(self) -> ArmState:
        """Latest joint state."""
        ...

    def command(self, qd_rad_s: np.ndarray) -> None:
        """Send joint velocity commands [rad/s], shape (7,)."""
        ...

    def stop(self) -> None:
        """Zero the velocity command at once; the arm holds still."""
        ...

    def brake(self) -> None:
        """Zero the velocity and latch the brakes until the next session releases them
        (E-STOP). An arm without brakes (a simulation) holds, as stop()."""
        ...

    def release_blocker(self) -> str | None:
        """Why the brakes could not be released now (a live hardware E-STOP or servo
        fault), or None."""
        ...


@runtime_checkable
class Rig(Protocol):
    """A testbed: an arm carrying a payload on an F/T sensor.

    Everything the session and the console use is here; nobody reaches around it. The
    contract test (tests/test_rig_contract.py) runs over every implementation.
    """

    @property
    def sensor(self) -> ForceTorqueSensor: ...

    @property
    def arm(self) -> Arm: ...

    @property
    def simulated(self) -> bool:
        """True: advance() steps a simulation; False: time follows the wall clock."""
        ...

    def reset(self, p_B_W_start: np.ndarray) -> None:
        """Put the rig in its start state with the robot base B at p_B_W_start [m].

        A simulation rebuilds its world there (at rest, time 0); hardware cannot teleport
        the arm and keeps the pose it has (the operator places it before a session).
        """
        ...

    def start(self) -> None:
        """Open connections / build the world; the arm holds its pose."""
        ...

    def advance(self, dt_s: float) -> float:
        """Move rig time on by dt_s (simulation) or do nothing (hardware); return rig time [s]."""
        ...

    def apply_external_wrench_W(self, wrench_W: np.ndarray) -> bool:
        """Push the robot with a test wrench (6,) at B in W [N, N m] until changed.

        Returns False when the rig cannot push physically (hardware): the caller then adds
        the wrench to the virtual dynamics instead.
        """
        ...

    def set_limb_targets(self, q_rad: np.ndarray) -> bool:
        """Command ASTRO's limb servos to joint targets (3 n_limbs,) [rad] (limb 1 yaw,
        pitch, knee, limb 2, ...), held until changed; targets outside the joint limits
        are clipped to them.

        Returns False when the rig cannot (an optional capability): the hardware rigs
        (mgemu does not drive the real robot's limbs), the kinematic rig and the probe have
        no limb servos. A caller running a plan must refuse it then ("not supported").
        """
        ...

    def health(self) -> DriverHealth:
        """The drivers' link health for this cycle (the simulation's links cannot fail)."""
        ...

    def truth(self) -> RigTruth | None:
        """Ground truth for logging and display only (None on hardware). Never fed to the
        controller."""
        ...

    def close(self) -> None:
        """Stop the arm and release the devices."""
        ...

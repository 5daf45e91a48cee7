"""The hardware rig: a Net F/T driver and an arm-bridge driver behind the Rig interface,
and :func:`start_fake_hardware`, the same rig wired to the fake devices on loopback.

Time on hardware follows the wall clock: ``advance()`` does nothing but report the rig
clock (monotonic seconds since the rig was created), the clock both drivers stamp with.

The fake F/T reports the hanging payload's weight seen in S at the fake arm's current
pose, plus Gaussian noise (``sensor.noise_std``)::

    F_S = R_W_S^T (0, 0, -m g),   T_S = c_S x F_S

with m and the centre of mass c_S from ``controller.compensation`` when set, else from
:func:`app.model.astro.payload_properties`. No contact and no arm dynamics: it is a
plumbing test bench, not a simulator.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from app.config import G_EARTH, Config
from app.errors import ConfigError, HardwareError
from app.hardware.arm_bridge import MISSED_CYCLES_TO_BRAKE, ArmBridge
from app.hardware.fake_arm import FakeArm
from app.hardware.fake_netft import FakeNetFT
from app.hardware.netft import NetFTDriver
from app.types.rig import DriverHealth

log = logging.getLogger(__name__)


class HardwareRig:
    """Real devices (or the fakes) as a Rig with ``simulated = False``."""

    simulated = False

    def __init__(
        self,
        sensor: NetFTDriver,
        arm: ArmBridge,
        clock: Callable[[], float],
        on_close: Callable[[], None] | None = None,
    ) -> None:
        self.sensor = sensor
        self.arm = arm
        self.clock = clock
        self._on_close = on_close
        self._started = False
        self.fakes: tuple[FakeNetFT, FakeArm] | None = None
        """The fake devices behind this rig (start_fake_hardware only)."""

    @classmethod
    def from_config(cls, cfg: Config) -> HardwareRig:
        """Drivers for the ``hardware`` config section (nothing is opened yet)."""
        if cfg.sensor.accelerometer.enabled:
            raise ConfigError(
                "sensor.accelerometer.enabled = true: the Net F/T driver reads no "
                "accelerometer (only the simulated testbed has one); set it false"
            )
        clock = _rig_clock()
        return cls(
            NetFTDriver.from_config(cfg.hardware.netft, clock),
            ArmBridge.from_config(cfg.hardware.arm_bridge, clock),
            clock,
        )

    def start(self) -> None:
        """Start the F/T stream, open the arm link, release the brakes; the arm holds still."""
        if self._started:
            return
        self.sensor.start()
        try:
            self.arm.start()
            self.arm.release_brakes()  # a refusal (live E-STOP...) raises, naming it (issue 15)
        except HardwareError:
            self.sensor.close()
            self.arm.close()
            raise
        self._started = True

    def advance(self, dt_s: float) -> float:
        """Nothing to step on hardware; the rig clock [s]."""
        return self.clock()

    def reset(self, p_B_W_start: np.ndarray) -> None:
        """The real arm cannot be teleported: it keeps the pose the operator gave it."""

    def apply_external_wrench_W(self, wrench_W: np.ndarray) -> bool:
        """No actuator pushes the real robot: the caller adds test wrenches virtually."""
        return False

    def set_limb_targets(self, q_rad: np.ndarray) -> bool:
        """Not supported: mgemu does not drive the real robot's limbs."""
        return False

    def health(self) -> DriverHealth:
        """Lost F/T records and the arm's acknowledgements, from the two drivers; F/T status
        faults since the previous call and the arm link's fault (issues 9, 15)."""
        missed = self.sensor.drain_status_faults()
        return DriverHealth(
            ft_lost_fraction=float(self.sensor.stats().lost_fraction),
            arm_command_acked=bool(self.arm.command_acked()),
            ft_status=missed.first_status if missed is not None else 0,
            arm_link_fault=self.arm.link_fault(),
        )

    def truth(self) -> None:
        """Hardware has no ground truth."""
        return None

    def close(self) -> None:
        """Brake the arm, stop the stream (and the fakes, if any). Idempotent."""
        if self._started:  # the arm link's statistics of the session, for the log (issue 15)
            log.info("arm bridge link: %s", self.arm.link_stats().as_dict())
        self.arm.close()
        self.sensor.close()
        self._started = False
        if self._on_close is not None:
            self._on_close()
            self._on_close = None


def _rig_clock() -> Callable[[], float]:
    t0 = time.monotonic()
    return lambda: time.monotonic() - t0


# ---------------------------------------------------------------------- fake hardware


def payload_wrench_fn(
    cfg: Config, fake_arm: FakeArm, seed: int | None = None
) -> Callable[[float], np.ndarray]:
    """wrench_fn(t) for the fake F/T: payload weight in S at the fake arm's pose + noise."""
    from app.model.mount import mount_from_config, payload_in_sensor_frame
    from app.model.pa10 import PA10Kinematics

    mass, com_S = payload_in_sensor_frame(cfg)
    kin = PA10Kinematics.from_config(cfg.arm)
    R_F_S = mount_from_config(cfg).T_F_S.R
    std = np.asarray(cfg.sensor.noise_std)
    rng = np.random.default_rng(cfg.sensor.seed if seed is None else seed)
    g_W = np.array([0.0, 0.0, -mass * G_EARTH])

    def wrench_fn(t_s: float) -> np.ndarray:
        R_W_S = kin.fk(fake_arm.q_rad()).R @ R_F_S
        f_S = R_W_S.T @ g_W
        w = np.concatenate([f_S, np.cross(com_S, f_S)])
        return w + std * rng.standard_normal(6)

    return wrench_fn


def start_fake_hardware(
    cfg: Config, arm_missed_cycles: int = MISSED_CYCLES_TO_BRAKE, in_process: bool = True
) -> tuple[HardwareRig, Callable[[], None]]:
    """Start a fake arm and a fake Net F/T on loopback and a HardwareRig connected to them.

    Returns the started rig and a function that stops everything (rig.close() does too).
    arm_missed_cycles: servo cycles without a command before the fake arm brakes.
    in_process: run the fakes in threads here (tests, fault injection) or in a child
    process of their own (the console: no GIL contention with the control loop).
    """
    addr: dict[str, Any]
    if in_process:
        fake_ft, fake_arm, stop_fakes = _start_fakes_here(cfg, arm_missed_cycles)
        addr = {
            "host": fake_ft.host,
            "rdt_port": fake_ft.rdt_port,
            "http_port": fake_ft.http_port,
            "arm_host": fake_arm.host,
            "arm_port": fake_arm.command_port,
        }
    else:
        from app.hardware.fake_process import start_fake_devices

        addr, stop_fakes = start_fake_devices(cfg, arm_missed_cycles)
    clock = _rig_clock()
    sensor = NetFTDriver(
        addr["host"],
        addr["rdt_port"],
        addr["http_port"],
        timeout_s=cfg.hardware.netft.timeout_s,
        clock=clock,
    )
    arm = ArmBridge.from_config(  # the config's bridge settings, the fake's address (issue 15)
        cfg.hardware.arm_bridge, clock, host=addr["arm_host"], command_port=addr["arm_port"],
        local_port=0,
    )  # fmt: skip
    rig = HardwareRig(sensor, arm, clock, on_close=stop_fakes)
    if in_process:
        rig.fakes = (fake_ft, fake_arm)
    try:
        rig.start()
    except HardwareError:
        stop_fakes()
        raise
    return rig, rig.close


def _start_fakes_here(
    cfg: Config, arm_missed_cycles: int
) -> tuple[FakeNetFT, FakeArm, Callable[[], None]]:
    q0 = np.radians(cfg.arm.home_deg)
    fake_arm = FakeArm(
        q0,
        joint_limits_rad=np.radians(cfg.arm.joint_limits_deg),
        qd_limits_rad_s=cfg.arm.joint_velocity_limits_rad_s,
        missed_cycles_to_brake=arm_missed_cycles,
    ).start()
    fake_ft = FakeNetFT(rate_hz=cfg.sensor.rate_hz, wrench_fn=payload_wrench_fn(cfg, fake_arm))
    fake_ft.start()

    def stop_fakes() -> None:
        fake_ft.stop()
        fake_arm.stop()

    return fake_ft, fake_arm, stop_fakes

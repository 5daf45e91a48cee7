"""E-STOP latches the bridge's brakes against foreign senders; a held E-STOP refuses the
acknowledgement cleanly; NaN from the arm and one-record F/T faults become named FAULTs
(fake devices, the real drivers, real UDP on 127.0.0.1)."""

from __future__ import annotations

import logging
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from app import config
from app.config import Config, with_values
from app.engine import session as session_mod
from app.engine.engine import Engine
from app.engine.messages import Command
from app.engine.session import Session
from app.errors import ConfigError
from app.hardware.arm_bridge import (
    BRAKED,
    KIND_HELLO,
    KIND_RELEASE,
    KIND_VELOCITY,
    ArmBridge,
    pack_command,
)
from app.hardware.fake_arm import FakeArm
from app.hardware.fake_netft import FakeNetFT
from app.hardware.netft import NetFTDriver
from app.hardware.rig import HardwareRig, payload_wrench_fn, start_fake_hardware
from tests._wait import BOUND_S, on_samples, wait_until

from .conftest import ARM_MISSED_CYCLES

pytestmark = pytest.mark.realtime

STATUS = 0x80020000


def _cfg(*overrides: str) -> Config:
    return config.load(
        "astro_landing",
        [
            "rig=fake-hardware",
            "experiment.reference=false",
            "safety.stale_cycles=100",  # plumbing, not timing: this machine may be loaded
            "hardware.arm_bridge.ack_window=200",
            "hardware.netft.timeout_s=1.0",
            "hardware.arm_bridge.timeout_s=1.0",
            *overrides,
        ],
    )


def _foreign_datagrams(nonce: int, first_seq: int, n: int) -> list[bytes]:
    """A foreign sender's attempt: HELLO, RELEASE, then VELOCITY at 0.5 rad/s on S1, with
    seqs a nonce-blind bridge would take as newer than the session's."""
    qd = (0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = [
        pack_command(KIND_HELLO, first_seq, nonce),
        pack_command(KIND_RELEASE, first_seq + 1, nonce),
    ]
    out += [pack_command(KIND_VELOCITY, first_seq + 2 + i, nonce, qd) for i in range(n)]
    return out


@pytest.fixture
def fake_rig() -> Iterator[HardwareRig]:
    cfg = with_values(
        Config(), {"hardware.netft.timeout_s": 1.0, "hardware.arm_bridge.timeout_s": 1.0}
    )
    rig, stop = start_fake_hardware(cfg, arm_missed_cycles=ARM_MISSED_CYCLES)
    yield rig
    stop()


def test_a_foreign_sender_cannot_move_the_arm_after_estop(fake_rig: HardwareRig) -> None:
    """After the host's E-STOP (BRAKE), another sender's HELLO, RELEASE and 200 VELOCITY
    datagrams are all refused: the arm does not move and stays braked, owned by the host."""
    assert fake_rig.fakes is not None
    _, fake_arm = fake_rig.fakes
    arm = fake_rig.arm
    assert isinstance(arm, ArmBridge)
    arm.brake()  # what Engine._cmd_estop does on a bridge
    assert arm.wait_for(lambda s: bool(s.status & BRAKED), BOUND_S) is not None
    q0 = fake_arm.q_rad()
    before = fake_arm.foreign_datagrams
    pkts = _foreign_datagrams(0x5EED, arm.link_stats().last_sent_seq + 1, 200)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for p in pkts:
            s.sendto(p, (fake_arm.host, fake_arm.command_port))
        # bounded wait until the fake has judged every one of them
        wait_until(lambda: fake_arm.foreign_datagrams >= before + len(pkts))
    assert np.array_equal(fake_arm.q_rad(), q0)
    assert fake_arm.status & BRAKED and fake_arm.owner == arm.nonce
    assert arm.link_fault() is None


def test_a_foreign_sender_cannot_move_a_holding_arm(fake_rig: HardwareRig) -> None:
    """Also with the brakes released and the arm holding (STOP), foreign VELOCITY
    datagrams neither move it nor count as the session's."""
    assert fake_rig.fakes is not None
    _, fake_arm = fake_rig.fakes
    arm = fake_rig.arm
    assert isinstance(arm, ArmBridge)
    arm.stop()
    q0 = fake_arm.q_rad()
    before, velocities = fake_arm.foreign_datagrams, fake_arm.commands_received
    pkts = _foreign_datagrams(0x5EED, arm.link_stats().last_sent_seq + 1, 200)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for p in pkts:
            s.sendto(p, (fake_arm.host, fake_arm.command_port))
        wait_until(lambda: fake_arm.foreign_datagrams >= before + len(pkts))
    assert np.array_equal(fake_arm.q_rad(), q0) and fake_arm.status == 0
    assert fake_arm.commands_received == velocities  # none was taken as the session's


# ---------------------------------------------------------------------- the engine


@pytest.fixture
def engine_on_fakes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> Iterator[tuple[Engine, FakeArm]]:
    """An Engine whose rig is the real drivers on one pair of fake devices that outlive
    resets (as a lab's devices do)."""
    cfg = _cfg()
    fake_arm = FakeArm(
        np.radians(cfg.arm.home_deg),
        joint_limits_rad=np.radians(cfg.arm.joint_limits_deg),
        qd_limits_rad_s=cfg.arm.joint_velocity_limits_rad_s,
        missed_cycles_to_brake=ARM_MISSED_CYCLES,
    ).start()
    fake_ft = FakeNetFT(rate_hz=cfg.sensor.rate_hz, wrench_fn=payload_wrench_fn(cfg, fake_arm))
    fake_ft.start()

    def make_rig(c: Config) -> HardwareRig:
        clock = time.monotonic
        sensor = NetFTDriver(fake_ft.host, fake_ft.rdt_port, fake_ft.http_port, timeout_s=1.0)
        arm = ArmBridge.from_config(
            c.hardware.arm_bridge, clock, host=fake_arm.host, command_port=fake_arm.command_port,
            local_port=0,
        )  # fmt: skip
        return HardwareRig(sensor, arm, clock)

    monkeypatch.setattr(session_mod, "make_rig", make_rig)
    eng = Engine(cfg, tmp_path, record=False)
    yield eng, fake_arm
    eng.close()
    fake_ft.stop()
    fake_arm.stop()


def _run(engine: Engine, n: int) -> None:
    """n engine cycles, each on a new F/T sample."""
    on_samples(engine.session.rig.sensor, n, engine.tick)  # type: ignore[attr-defined]


def test_estop_brakes_and_a_held_estop_refuses_the_acknowledgement(
    engine_on_fakes: tuple[Engine, FakeArm],
) -> None:
    """E-STOP sends BRAKE; with the hardware E-STOP held, Acknowledge fault is refused
    with a clear reason and the engine goes on (FAULT, braked); once the E-STOP is freed
    the acknowledgement and Reset open a new session and release the brakes."""
    engine, fake_arm = engine_on_fakes
    assert engine.handle(Command("start")).ok
    _run(engine, 100)
    assert engine.handle(Command("estop")).ok
    wait_until(lambda: fake_arm.status & BRAKED)
    old_nonce = fake_arm.owner
    fake_arm.press_estop()
    arm = engine.session.rig.arm
    wait_until(lambda: arm.release_blocker() is not None)  # type: ignore[attr-defined]
    reply = engine.handle(Command("ack_fault"))
    assert not reply.ok and "cannot acknowledge the fault" in reply.message
    assert "E-STOP is pressed" in reply.message
    assert engine.session.controller.safety.state.name == "FAULT"
    _run(engine, 20)  # the engine goes on: no exception, still braked
    assert fake_arm.status & BRAKED and fake_arm.owner == old_nonce
    fake_arm.press_estop(False)
    wait_until(lambda: arm.release_blocker() is None)  # type: ignore[attr-defined]
    assert engine.handle(Command("ack_fault")).ok
    assert engine.handle(Command("reset")).ok  # acknowledge, then Reset: a new session
    assert fake_arm.owner not in (0, old_nonce) and fake_arm.status == 0


def test_non_finite_joint_angles_fault_by_name(
    engine_on_fakes: tuple[Engine, FakeArm],
) -> None:
    """NaN joint angles from the arm: the next cycle faults with a reason naming the
    joint angles, as a FAULT event; the controller never saw the NaN."""
    engine, fake_arm = engine_on_fakes
    assert engine.handle(Command("start")).ok
    _run(engine, 50)
    fake_arm.corrupt_states(5, joint=2)
    arm = engine.session.rig.arm
    wait_until(lambda: arm.link_fault() is not None)  # type: ignore[attr-defined]
    _run(engine, 2)
    sup = engine.session.controller.safety
    assert sup.state.name == "FAULT" and "joint angles q[2] = nan" in sup.reason
    faults = [e for e in engine.session.events if e.kind == "safety" and "FAULT" in e.message]
    assert faults and "non-finite" in faults[0].message
    assert engine.last is not None and np.all(np.isfinite(engine.last.q_arm_rad))


# ---------------------------------------------------------------------- the session


def _step_on_samples(session: Session, sensor: NetFTDriver, n: int) -> None:
    """n cycles, each on a new F/T sample (no stale data whatever the machine's load)."""
    on_samples(sensor, n, session.step)


def test_a_one_record_status_fault_between_cycles_faults(fake_rig: HardwareRig) -> None:
    """One F/T record with a status word, followed by healthy ones before the next cycle:
    the next cycle still faults on it (the driver counts every status fault)."""
    assert fake_rig.fakes is not None
    fake_ft, _ = fake_rig.fakes
    sensor = fake_rig.sensor
    s = Session(Config(), rig=fake_rig)
    s.start()
    _step_on_samples(s, sensor, 20)
    assert s.controller.safety.state.name == "RUNNING", s.controller.safety.reason
    n = sensor.stats().status_faults
    fake_ft.saturate("Fz", 1, status=STATUS)
    wait_until(lambda: sensor.stats().status_faults > n)
    assert sensor.wait_for_sample(sensor.read().seq, BOUND_S) is not None  # type: ignore[union-attr]
    latest = sensor.read()
    assert latest is not None and latest.status == 0  # the latest sample alone is healthy
    s.step()
    assert s.controller.safety.state.name == "FAULT"
    assert s.controller.safety.reason == f"sensor status 0x{STATUS:08X}"


def test_link_statistics_are_logged_at_close(
    fake_rig: HardwareRig, caplog: pytest.LogCaptureFixture
) -> None:
    """Closing the rig logs the arm link's statistics of the session."""
    s = Session(Config(), rig=fake_rig)
    s.start()
    _step_on_samples(s, fake_rig.sensor, 10)
    s.finish()
    with caplog.at_level(logging.INFO, logger="app.hardware.rig"):
        fake_rig.close()
    lines = [r.getMessage() for r in caplog.records if "arm bridge link" in r.getMessage()]
    assert len(lines) == 1 and "'lost': 0" in lines[0] and "'nonce': '0x" in lines[0]


# ---------------------------------------------------------------------- config


@pytest.mark.parametrize("rig", ["hardware", "fake-hardware"])
def test_hardware_loop_rate_below_the_watchdogs_need_is_refused(rig: str) -> None:
    """On a hardware rig loop.rate_hz below 500 Hz (one command per 2 ms servo cycle) is
    refused naming loop.rate_hz and the bound; the simulator accepts it; 500 passes."""
    with pytest.raises(ConfigError, match=r"loop\.rate_hz: must be >= 500 on rig .*got 100"):
        config.load(overrides=[f"rig={rig}", "loop.rate_hz=100"])
    assert config.load(overrides=["loop.rate_hz=100"]).loop.rate_hz == 100
    assert config.load(overrides=[f"rig={rig}", "loop.rate_hz=500"]).loop.rate_hz == 500

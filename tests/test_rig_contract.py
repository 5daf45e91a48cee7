"""One contract over every Rig: the simulated testbed, the fake-hardware rig (real UDP
drivers against the fake devices on loopback) and the cheap test double the console tests
run on. Whatever the session and the console use is on the protocol, so the rigs cannot
drift apart."""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from app.config import Config, with_values
from app.model.start_pose import default_start
from app.types.rig import (
    Arm,
    ArmState,
    DriverHealth,
    ForceTorqueSensor,
    Rig,
    RigTruth,
    WrenchSample,
)


def _sim() -> Rig:
    from app.sim.testbed import SimRig

    return SimRig(Config())


def _fake_hardware() -> Rig:
    from app.hardware.rig import start_fake_hardware

    # a loaded CI machine must not fault the link
    cfg = with_values(Config(), {"hardware.arm_bridge.ack_window": 200})
    rig, _stop = start_fake_hardware(cfg, arm_missed_cycles=5000, in_process=True)
    return rig


def _kinematic() -> Rig:
    from app.sim.kinematic import KinematicRig

    return KinematicRig(Config())


FACTORIES: dict[str, Callable[[], Rig]] = {
    "sim": _sim,
    "fake-hardware": _fake_hardware,
    "kinematic": _kinematic,
}


@pytest.fixture(params=sorted(FACTORIES))
def rig(request: pytest.FixtureRequest) -> Iterator[Rig]:
    r = FACTORIES[request.param]()
    try:
        yield r
    finally:
        r.close()


def _protocol_methods(proto: type = Rig) -> dict[str, inspect.Signature]:
    out = {}
    for name, member in vars(proto).items():
        if name.startswith("_") or not callable(member):
            continue
        out[name] = inspect.signature(member)
    return out


def _wait_sample(rig: Rig, dt: float) -> WrenchSample:
    deadline = time.monotonic() + 10.0
    while True:
        rig.arm.command(np.zeros(7))
        rig.advance(dt)
        ws = rig.sensor.read()
        if ws is not None:
            return ws
        assert time.monotonic() < deadline, "no F/T sample within 10 s"
        time.sleep(0.001)


def test_every_rig_has_the_whole_protocol_with_its_signatures(rig: Rig) -> None:
    """Each rig implements every protocol method with the protocol's parameter names."""
    assert isinstance(rig, Rig)
    for name, sig in _protocol_methods().items():
        impl = getattr(rig, name)
        got = [p for p in inspect.signature(impl).parameters if p != "self"]
        want = [p for p in sig.parameters if p != "self"]
        assert got[: len(want)] == want, f"{type(rig).__name__}.{name}{got} != {want}"
    for part, proto in ((rig.arm, Arm), (rig.sensor, ForceTorqueSensor)):
        assert isinstance(part, proto)
        for name, sig in _protocol_methods(proto).items():
            got = [p for p in inspect.signature(getattr(part, name)).parameters if p != "self"]
            want = [p for p in sig.parameters if p != "self"]
            assert got[: len(want)] == want, f"{type(part).__name__}.{name}{got} != {want}"


def test_every_rig_reports_typed_state_health_and_truth(rig: Rig) -> None:
    """After reset and start a rig gives typed, finite arm state and F/T samples, typed
    health, and ground truth that is either None (hardware) or has a foot per foot force."""
    cfg = Config()
    rig.reset(default_start(cfg))
    rig.start()
    arm = rig.arm.read()
    assert isinstance(arm, ArmState)
    assert arm.q_rad.shape == (7,) and arm.qd_rad_s.shape == (7,)
    assert np.all(np.isfinite(arm.q_rad))
    ws = _wait_sample(rig, cfg.loop.dt)
    assert isinstance(ws, WrenchSample) and ws.wrench_S.shape == (6,)
    assert np.all(np.isfinite(ws.wrench_S))
    # the payload hangs below the sensor: its weight is what the sensor reads, ~4.6 kg
    assert 20.0 < np.linalg.norm(ws.wrench_S[:3]) < 80.0
    assert isinstance(rig.health(), DriverHealth)
    assert isinstance(rig.apply_external_wrench_W(np.zeros(6)), bool)
    truth = rig.truth()
    if rig.simulated:
        assert isinstance(truth, RigTruth)
        n_feet = truth.robot.foot_force_W.shape[0]
        assert truth.p_feet_W.shape == (n_feet, 3)
        assert truth.q_arm_rad.shape == (7,)
    else:
        assert truth is None


def test_every_rig_holds_still_on_zero_commands_and_stops(rig: Rig) -> None:
    """Zero joint velocity commands keep the arm where it is; stop() and a second close()
    are safe."""
    cfg = Config()
    rig.reset(default_start(cfg))
    rig.start()
    q0 = rig.arm.read().q_rad.copy()
    for _ in range(20):
        rig.arm.command(np.zeros(7))
        rig.advance(cfg.loop.dt)
    assert np.allclose(rig.arm.read().q_rad, q0, atol=2e-3)
    rig.arm.stop()
    rig.arm.brake()
    assert rig.arm.release_blocker() is None  # nothing holds the brakes on here
    rig.close()


def test_simulated_rigs_advance_time_by_whole_cycles(rig: Rig) -> None:
    """advance(dt) moves a simulated rig's clock by exactly dt; hardware reports its clock."""
    cfg = Config()
    rig.reset(default_start(cfg))
    rig.start()
    t0 = rig.advance(cfg.loop.dt)
    t1 = rig.advance(cfg.loop.dt)
    if rig.simulated:
        assert t1 - t0 == pytest.approx(cfg.loop.dt, abs=1e-12)
    else:
        assert t1 >= t0


def test_limb_targets_are_taken_or_refused_clearly(rig: Rig) -> None:
    """set_limb_targets returns True where the rig drives ASTRO's limbs (the simulated
    testbed) and False ("not supported": hardware, the kinematic double) elsewhere."""
    from app.sim.testbed import SimRig

    cfg = Config()
    rig.reset(default_start(cfg))
    rig.start()
    rest = np.radians(np.tile(cfg.robot.limbs.posture_deg, cfg.robot.limbs.count))
    assert rig.set_limb_targets(rest) is isinstance(rig, SimRig)

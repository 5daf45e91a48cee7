"""The engine driving the fake devices over loopback UDP, through the real drivers.

Real UDP and the fake devices' own threads (marker ``realtime``): the engine ticks on the
F/T stream (each cycle on a new sample, event-bounded), so a loaded machine cannot make a
cycle stale; every assertion counts cycles, none measures elapsed time.
"""

import numpy as np
import pytest

from app import config
from app.engine.engine import Engine
from app.engine.messages import Command
from app.errors import ConfigError
from tests._wait import on_samples, wait_until

pytestmark = pytest.mark.realtime


def tick_on_samples(engine: Engine, n: int, until=None) -> int:  # noqa: ANN001
    """Up to n engine cycles, each on a new F/T sample (the sensor's 1 kHz paces them)."""
    return on_samples(engine.session.rig.sensor, n, engine.tick, until)


@pytest.fixture()
def engine(tmp_path):
    cfg = config.load(
        "astro_landing",
        [
            "rig=fake-hardware",
            "experiment.reference=false",
            "hardware.fake_arm_missed_cycles=200",
            "safety.stale_cycles=100",
            "hardware.arm_bridge.ack_window=200",
        ],  # plumbing, not timing: this machine may be loaded
    )
    eng = Engine(cfg, tmp_path, record=True)
    yield eng
    eng.close()


def test_fake_hardware_session_moves_the_arm(engine):
    """Start on the fake rig: the arm holds through settling, then the end tip descends at
    the landing velocity, all through the Net F/T and arm-bridge drivers."""
    assert not engine.session.rig.simulated
    assert engine.handle(Command("start")).ok
    n = 1200  # settle 0.3 s + launch 0.4 s + 0.5 s of emulation
    n -= tick_on_samples(engine, n, until=lambda: engine.last is not None)
    p_start = engine.last.p_tip_W.copy()
    tick_on_samples(engine, n)
    s = engine.session
    assert s.controller.safety.state.name == "RUNNING", s.controller.safety.reason
    v = engine.last.v
    assert v[2] == pytest.approx(-0.13, abs=0.01)
    dz = engine.last.p_tip_W[2] - p_start[2]
    assert dz < -0.05  # ~0.026 m of launch ramp + 0.065 m at 0.13 m/s
    assert np.all(np.isfinite(engine.last.qd_cmd_rad_s))


def test_fake_hardware_estop_stops_the_arm(engine):
    """E-stop on the fake rig: FAULT, the arm is stopped and comes to rest (no command
    moves it), and the world does not step."""
    engine.handle(Command("start"))
    tick_on_samples(engine, 500)
    assert engine.handle(Command("estop")).ok
    t = engine.session.t_s
    arm = engine.session.rig.arm
    # bounded by cycles: until the measured joint rates are zero
    tick_on_samples(engine, 2000, until=lambda: np.abs(arm.read().qd_rad_s).max() < 1e-9)
    assert engine.state == "FAULT" and engine.session.t_s == t
    np.testing.assert_allclose(arm.read().qd_rad_s, np.zeros(7), atol=1e-9)


def test_free_pacing_is_refused_on_hardware(engine, tmp_path):
    """A hardware rig runs in real time only: free pacing is refused, as a command and in
    the config, with the field named."""
    reply = engine.handle(Command("set_pacing", {"pacing": "free"}))
    assert not reply.ok and "refused on the 'fake-hardware' rig" in reply.message
    assert engine.pacing == "realtime"
    cfg = engine.cfg.model_copy(
        update={"loop": engine.cfg.loop.model_copy(update={"pacing": "free"})}
    )
    with pytest.raises(ConfigError, match="loop.pacing='free' is refused"):
        Engine(cfg, tmp_path, record=False)


def test_engine_process_runs_the_fake_rig(tmp_path):
    """`mgemu serve --rig fake-hardware`'s engine process starts the fake devices (its own
    children) and streams snapshots."""
    from app.engine.process import EngineHandle

    cfg = config.load(
        "astro_landing",
        ["rig=fake-hardware", "experiment.reference=false", "safety.stale_cycles=100"],
    )  # plumbing, not timing: this machine may be loaded
    h = EngineHandle(cfg, tmp_path)
    h.start()
    try:
        wait_until(lambda: h.latest_snapshot() is not None or not h.alive, what="a snapshot")
        snap = h.latest_snapshot()
        assert snap is not None, "no snapshot from the engine process (it died)"
        assert snap.safety_state in ("RUNNING", "ARMED", "IDLE")
    finally:
        proc = h._proc
        h.close()
    assert proc is not None and not proc.is_alive()  # close() ended the engine process


def test_the_arm_session_opens_after_the_slow_construction(monkeypatch):
    """A hardware rig's make_rig opens the arm session (HELLO), which the bridge ends when
    the host sends nothing for its 1 s lease; the controller (the compiled cycle, the
    models) is built before it, so a loaded machine cannot spend the lease on that."""
    import app.engine.session as session_mod

    order: list[str] = []
    real_controller, real_make_rig = session_mod.EmulationController, session_mod.make_rig

    def controller(cfg):  # noqa: ANN001, ANN202
        order.append("controller")
        return real_controller(cfg)

    def make_rig(cfg):  # noqa: ANN001, ANN202
        order.append("rig")
        return real_make_rig(cfg)

    monkeypatch.setattr(session_mod, "EmulationController", controller)
    monkeypatch.setattr(session_mod, "make_rig", make_rig)
    session_mod.Session(config.load("astro_landing", ["experiment.reference=false"]))
    assert order == ["controller", "rig"]

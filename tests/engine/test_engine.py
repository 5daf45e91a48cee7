"""The interactive engine (no process, no browser): commands, refusals, e-stop, snapshots."""

import pickle

import numpy as np
import pytest

from app import config
from app.engine.engine import Engine
from app.engine.loop import PeriodStats
from app.engine.messages import Command


@pytest.fixture()
def engine(tmp_path):
    eng = Engine(config.load("astro_landing"), tmp_path, record=False)
    yield eng
    eng.close()


def test_start_advances_sim_time(engine):
    """Start makes sim time advance one control period per tick."""
    t0 = engine.session.t_s
    assert engine.handle(Command("start")).ok
    for _ in range(100):
        engine.tick()
    assert engine.session.t_s == pytest.approx(t0 + 100 * engine.cfg.loop.dt)


def test_idle_holds_and_nothing_integrates(engine):
    """After a reset the state is IDLE: ticks run the checks but the world stays put."""
    assert engine.state == "IDLE" and not engine.running
    t = engine.session.t_s
    for _ in range(20):
        assert not engine.tick()
    assert engine.session.t_s == t and engine.state == "IDLE"
    assert engine.handle(Command("start")).ok
    assert engine.state == "RUNNING" and engine.tick()


def test_pause_holds_and_start_resumes(engine):
    """Pause: PAUSED, ticks do not move the world; Start resumes from the same time."""
    engine.handle(Command("start"))
    engine.tick()
    assert engine.handle(Command("pause", {"client": 2, "role": "operator"})).ok
    assert engine.state == "PAUSED"
    t = engine.session.t_s
    for _ in range(10):
        assert not engine.tick()
    assert engine.session.t_s == t
    assert engine.handle(Command("start")).ok and engine.state == "RUNNING"
    engine.tick()
    assert engine.session.t_s == pytest.approx(t + engine.cfg.loop.dt)


class CountingArm:
    """Wraps a rig's arm, counting velocity commands and stops (stop or brake)."""

    def __init__(self, arm):
        self.arm, self.commands, self.stops = arm, 0, 0

    def read(self):
        return self.arm.read()

    def command(self, qd):
        self.commands += 1
        self.arm.command(qd)

    def stop(self):
        self.stops += 1
        self.arm.stop()

    def brake(self):
        self.stops += 1
        self.arm.brake()

    def release_blocker(self):
        return self.arm.release_blocker()


def test_estop_halts_everything_until_acknowledged_and_reset(engine):
    """E-stop in a run: FAULT with who, the arm gets stop() and then no velocity command at
    all; sim time, the reference world and the schedule freeze; Start and Reset are
    refused until the operator acknowledges; Reset then rebuilds the world in IDLE."""
    engine.handle(Command("start"))
    while engine.session.controller.mode != "emulate":
        engine.tick()
    for _ in range(50):
        engine.tick()
    assert engine.last.reference is not None  # the reference world is running
    arm = CountingArm(engine.session.rig.arm)
    engine.session.rig.arm = arm
    assert engine.handle(Command("estop", {"client": 5, "role": "viewer"})).ok
    t, ref = engine.session.t_s, engine.session.reference.truth().p_B_W.copy()
    for _ in range(100):
        assert not engine.tick()
    assert engine.state == "FAULT"
    assert "by client 5 (viewer)" in engine.session.controller.safety.reason
    assert engine.session.t_s == t
    np.testing.assert_array_equal(engine.session.reference.truth().p_B_W, ref)
    assert arm.stops == 1 and arm.commands == 0
    assert not engine.handle(Command("start")).ok  # no restart without acknowledging
    reply = engine.handle(Command("reset"))
    assert not reply.ok and "Acknowledge" in reply.message
    assert engine.handle(Command("ack_fault", {"client": 1, "role": "operator"})).ok
    assert engine.snapshot().safety_acknowledged
    assert engine.handle(Command("reset", {"client": 1, "role": "operator"})).ok
    assert engine.state == "IDLE" and engine.session.t_s == engine.session.schedule.t_begin
    messages = [e["message"] for e in engine.snapshot().events]
    assert any("emergency stop by client 5 (viewer)" in m for m in messages)
    assert any(m.startswith("ack_fault by client 1 (operator)") for m in messages)
    assert any(m.startswith("reset by client 1 (operator)") for m in messages)


def test_checks_run_while_paused(engine, monkeypatch):
    """A sensor fault while nothing integrates still faults (and the arm is stopped)."""
    sensor = engine.session.rig.sensor
    engine.handle(Command("start"))
    engine.tick()  # a first sample exists
    engine.handle(Command("pause"))
    sample = sensor.read()._replace(status=0x10)
    monkeypatch.setattr(sensor, "read", lambda: sample)
    engine.tick()
    assert engine.state == "FAULT" and "sensor status" in engine.session.controller.safety.reason


def test_every_operator_action_is_an_event_with_its_client(engine):
    """Start, Pause, parameter changes and refusals are events naming the client."""
    who = {"client": 7, "role": "operator"}
    engine.handle(Command("start", who))
    engine.handle(Command("pause", who))
    engine.handle(Command("set_params", {"K": [5.0] * 6} | who))
    engine.handle(Command("ack_fault", who))  # refused: no FAULT
    events = [e for e in engine.snapshot().events if e["kind"] == "operator"]
    assert [e["message"].split(":")[0] for e in events] == [
        "start by client 7 (operator)",
        "pause by client 7 (operator)",
        "set_params by client 7 (operator)",
        "ack_fault refused by client 7 (operator)",
    ]
    assert all(e["client"] == 7 for e in events)


def test_live_mass_reaches_the_passivity_damper(engine):
    """A live m change reaches the passivity damper once the ramp is through."""
    engine.handle(Command("start"))
    m = [9.0, 9.0, 9.0, 0.5, 0.5, 0.5]
    assert engine.handle(Command("set_params", {"m": m})).ok
    while engine.session.controller.mode != "emulate":  # the ramp runs in emulation
        engine.tick()
    n = int(round(engine.cfg.controller.ramp_time_s / engine.cfg.loop.dt)) + 1
    for _ in range(n):
        engine.tick()
    assert engine.session.controller.virtual.inputs.pc.m == pytest.approx(m)


def test_unstable_live_mass_is_refused_with_the_bound(engine):
    """The console's mass slider below the stability bound: the command is refused with the
    reason and the bound in kg; the mass in force stays."""
    before = engine.session.controller.params.m.copy()
    reply = engine.handle(Command("set_params", {"m": [0.8, 0.8, 0.8, 0.5, 0.5, 0.5]}))
    assert not reply.ok
    assert "controller.m[0] = 0.8 kg is unstable: the loop needs m >" in reply.message
    np.testing.assert_array_equal(engine.session.controller.params.m, before)


def test_missed_deadlines_count_per_run(engine):
    """The missed-deadline counter starts at zero with each run."""
    engine.missed_deadlines = 12
    engine.handle(Command("start"))
    assert engine.snapshot().missed_deadlines == 0


def test_refused_parameters_come_back_with_the_reason(tmp_path):
    """An unstable eq. (3) parameter set is refused with the controller's message."""
    cfg = config.load("impedance_case4", ["controller.discretization=explicit"])
    eng = Engine(cfg, tmp_path, record=False)
    try:
        reply = eng.handle(Command("set_params", {"C": [0.0] * 6}, seq=7))
        assert reply.seq == 7 and not reply.ok
        assert "exact" in reply.message
        assert eng.session.controller.params.C[0] == pytest.approx(0.1)
    finally:
        eng.close()


def test_accepted_parameters_reach_the_controller(engine):
    """A K change is accepted and the controller's target K is the new value."""
    reply = engine.handle(Command("set_params", {"K": [5.0] * 6}))
    assert reply.ok, reply.message
    np.testing.assert_array_equal(engine.session.controller.params.K, np.full(6, 5.0))
    assert engine.snapshot().params.K == (5.0,) * 6


def test_snapshot_params_and_loop_stats_are_typed(engine):
    """The snapshot's parameters give m, K, C by payload key (an unknown key is refused with
    the ones that exist) and the loop statistics pass through as the loop measured them."""
    stats = PeriodStats(10, 5.0, 40.0, 90.0, 1, 1)
    snap = engine.snapshot(loop_stats=stats)
    assert snap.loop_stats is stats
    assert snap.params.vector("K") == snap.params.K == tuple(engine.cfg.controller.K)
    assert snap.params.ramp_time_s == engine.cfg.controller.ramp_time_s
    with pytest.raises(KeyError, match=r"\['C', 'K', 'm'\]"):
        snap.params.vector("tilt_deg")


def test_snapshot_carries_plot_samples(engine):
    """Snapshots carry the decimated samples since the previous one, then none."""
    engine.handle(Command("start"))
    for _ in range(100):
        engine.tick()
    snap = engine.snapshot()
    assert len(snap.samples.t_s) == 10  # every 10th cycle
    assert snap.samples.wrench_comp_B_W.shape == (10, 6)
    assert len(engine.snapshot().samples.t_s) == 0


def test_recording_writes_a_log(tmp_path):
    """With recording on, a session log appears in the log directory."""
    eng = Engine(config.load("impedance_case4"), tmp_path, record=True)
    eng.handle(Command("start"))
    for _ in range(50):
        eng.tick()
    eng.close()
    assert eng.logs and eng.logs[0].exists() and eng.logs[0].stat().st_size > 0


def test_impact_table_fills_live_without_keeping_history(engine):
    """A landing in the interactive engine puts one row per world in the impact table
    (with the eq. 20-21 predictions beside it, typed rows that cross the pipe as they are)
    and keeps no per-cycle history in memory."""
    engine.handle(Command("start"))
    while engine.tick():
        pass
    snap = engine.snapshot()
    assert pickle.loads(pickle.dumps(snap)).impacts == snap.impacts
    rows = {r.world: r for r in snap.impacts}
    assert set(rows) == {"emulation", "reference"}
    for r in rows.values():
        assert r.metrics.approach_velocity == pytest.approx(0.13, rel=0.02)
        assert 0.3 < r.metrics.restitution < 0.9
        assert r.predicted_duration_s > 0.0 and r.predicted_peak_force_N > 0.0
    assert engine.session.history.t_s == []


def test_snapshot_foot_positions_are_the_feet(engine):
    """The snapshot's foot positions (where the console draws the foot-force arrows) are
    the simulated feet: below and around the robot base, one per foot, not the origin;
    after touchdown the loaded feet sit on the table top."""
    from app.model.astro import Astro

    snap = engine.snapshot()
    truth = engine.session.rig.truth()
    feet = np.asarray(snap.foot_pos_W)
    n_feet = engine.cfg.robot.limbs.count
    assert feet.shape == (n_feet, 3)
    np.testing.assert_allclose(feet, truth.p_feet_W)
    rest_B = Astro(engine.cfg.robot).rest_feet_B()
    reach = np.linalg.norm(rest_B, axis=1)  # the feet's distance from B at rest [m]
    dist = np.linalg.norm(feet - np.asarray(snap.p_B_W), axis=1)
    np.testing.assert_allclose(dist, reach, atol=0.01)
    assert np.all(feet[:, 2] < snap.p_B_W[2])
    engine.handle(Command("start"))
    while engine.session.t_s < 3.25:  # the landing touches down near 3.2 s
        engine.tick()
    snap = engine.snapshot()
    loaded = np.asarray(snap.foot_force_W)[:, 2] > 1.0
    assert loaded.any()
    top_z = engine.cfg.surface.height_m + engine.cfg.robot.limbs.foot_radius_m
    np.testing.assert_allclose(np.asarray(snap.foot_pos_W)[loaded, 2], top_z, atol=0.01)

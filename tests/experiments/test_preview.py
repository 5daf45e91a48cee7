"""Plan previews (issue 13): the escape hop is refused for its escape velocity, the soft
landing goes in both worlds, the CLI prints the verdict as JSON and exits 4 on no-go, and a
preview never touches a rig (app.experiments.preview)."""

from __future__ import annotations

import json
import socket

import numpy as np
import pytest

from app import cli, config
from app.config import ESCAPE_VELOCITY_M_S, GRAVITY_PRESETS, with_values
from app.control.plan_schedule import limb_targets_rad
from app.engine.session import Session
from app.experiments.plans import load_plan, plan_from_data
from app.experiments.preview import cycle_targets, plan_config, preview_plan, rest_targets_rad
from app.sim.testbed import SimRig

CFG = config.load()


def _by_name(result, world: str) -> dict:
    return {c.name: c for c in result.checks if c.world == world}


def test_hop_escape_is_a_no_go_for_its_escape_velocity():
    """The hard push-off leaves Itokawa faster than its 0.17 m/s escape velocity: no-go,
    the escape check failing with that reason; the other reference checks pass."""
    r = preview_plan(load_plan("hop_escape", CFG), CFG, emulation=False)
    assert r.verdict == "no-go"
    esc = _by_name(r, "reference")["escape velocity"]
    assert not esc.passed
    assert esc.limit == ESCAPE_VELOCITY_M_S["itokawa"] == 0.17
    assert esc.value > 0.17 and "escape velocity 0.17 m/s" in esc.reason
    assert "leave the asteroid" in esc.reason
    assert [c.name for c in r.checks if not c.passed] == ["escape velocity"]
    ev = r.predicted["reference"].events
    assert ev.touchdown_s == 0.0 and ev.liftoff_s is not None and 0.0 < ev.liftoff_s < 0.3


def test_same_hop_on_a_bigger_asteroid_goes():
    """The gentle hop (stance to reach in 1 s) stays below Ryugu's 0.37 m/s: a pass."""
    r = preview_plan(load_plan("hop", CFG), CFG, emulation=False)
    esc = _by_name(r, "reference")["escape velocity"]
    assert esc.passed and 0.0 < esc.value < 0.37


def test_departure_speed_is_the_momentum_the_push_gives():
    """Closed form: after lift-off the com moves at the constant speed it left with (minus
    g t), and its lift-off is in the 'liftoff_s' event."""
    r = preview_plan(load_plan("hop_escape", CFG), CFG, emulation=False)
    tr = r.predicted["reference"]
    m = tr.metrics
    g = GRAVITY_PRESETS["itokawa"]
    t_left = tr.events.liftoff_s
    v_end = m["end_com_vz_m_s"]
    assert v_end == pytest.approx(m["max_com_speed_m_s"] - g * (10.0 - t_left), rel=2e-3)


@pytest.mark.slow
def test_soft_landing_is_a_go_in_both_worlds():
    """The soft landing on Eros passes every check in the reference world and on the
    simulated testbed; the testbed's touchdown is within 20 ms of the free-floating world's
    and its base velocity after touchdown within 5 % (issue 13's aims: +10 ms and 2.5 %
    measured; +99 ms while the predictor read the crouch's reaction with the encoders'
    noise as a stiffness; -27 ms and 5.7 % while the limbs sagged under 1 g and the launch
    handed its tracking transient to eq. (1); 6.5 % with the `lead` delay compensation). A lab
    execution is this emulation preview bit for bit (tests/experiments/test_execute.py)."""
    from app.analysis.plan_compare import Track, compare

    r = preview_plan(load_plan("soft_landing", CFG), CFG)
    failed = [(c.world, c.name, c.reason) for c in r.checks if not c.passed]
    assert r.verdict == "go", failed
    ref, emu = r.predicted["reference"], r.predicted["emulation"]
    assert ref.events.touchdown_s is not None and emu.events.touchdown_s is not None
    c = compare(
        Track.of(ref.trajectory),
        Track.of(emu.trajectory),
        (ref.events.touchdown_s, ref.events.liftoff_s),
        (emu.events.touchdown_s, emu.events.liftoff_s),
        "reference",
    )
    assert c.touchdown.error_s is not None and abs(c.touchdown.error_s) <= 0.020
    vat = c.velocity_after_touchdown
    assert vat.rule == "at lift-off" and vat.relative_error is not None
    assert vat.relative_error < 0.05
    names = {c.name for c in r.checks if c.world == "emulation"}
    assert {"testbed safety", "arm joint limits", "arm workspace", "F/T range"} <= names


def test_cli_preview_json_and_exit_4(capsys: pytest.CaptureFixture[str]):
    """`mgemu preview PLAN --json` prints verdict, checks and predicted metrics (no
    arrays); a no-go exits 4, a go 0."""
    code = cli.main(["preview", "hop_escape", "--json", "--reference-only"])
    out = json.loads(capsys.readouterr().out)
    assert code == 4 and out["verdict"] == "no-go"
    assert {"name", "passed", "value", "limit", "unit", "reason"} <= set(out["checks"][0])
    ref = out["predicted"]["reference"]
    assert "max_com_speed_m_s" in ref["metrics"] and ref["samples"] > 100
    assert cli.main(["preview", "hop", "--reference-only"]) == 0
    text = capsys.readouterr().out
    assert "plan hop: GO" in text and "[ok  ] reference escape velocity" in text
    assert "m/s" in text and "x real time" in text


def test_preview_does_not_touch_a_rig():
    """With cfg.rig = 'hardware' pointing at sockets on loopback, a preview (emulation too)
    sends them nothing, and a live simulated rig beside it is not stepped."""
    udp_ft, udp_arm = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    for s in (udp_ft, udp_arm, tcp):
        s.bind(("127.0.0.1", 0))
    tcp.listen()
    for s in (udp_ft, udp_arm, tcp):
        s.setblocking(False)
    cfg = with_values(
        CFG,
        {
            "rig": "hardware",
            "hardware.netft.host": "127.0.0.1",
            "hardware.netft.rdt_port": udp_ft.getsockname()[1],
            "hardware.netft.http_port": tcp.getsockname()[1],
            "hardware.arm_bridge.host": "127.0.0.1",
            "hardware.arm_bridge.command_port": udp_arm.getsockname()[1],
        },
    )
    live = SimRig(CFG)
    live.start()
    live.advance(0.01)
    before = (live.data.time, live.data.qpos.copy(), live.cycle)
    limb_ctrl = live.data.ctrl[live.ids.limb_servos].copy()  # rest targets + gravity feed-forward
    plan = plan_from_data(
        {"name": "short", "asteroid": "eros", "horizon_s": 0.3,
         "steps": [{"posture": "crouch", "duration_s": 0.2}]},
        cfg,
    )  # fmt: skip
    r = preview_plan(plan, cfg)
    assert set(r.predicted) == {"reference", "emulation"}
    for s in (udp_ft, udp_arm):
        with pytest.raises(BlockingIOError):
            s.recv(2048)
    with pytest.raises(BlockingIOError):
        tcp.accept()
    assert (live.data.time, live.cycle) == (before[0], before[2])
    np.testing.assert_array_equal(live.data.qpos, before[1])
    np.testing.assert_array_equal(live.data.ctrl[live.ids.limb_servos], limb_ctrl)
    for s in (udp_ft, udp_arm, tcp):
        s.close()


@pytest.mark.parametrize("plan_name", ["hop", "soft_landing"])
def test_testbed_start_is_corrected_for_the_limbs_sag(plan_name: str):
    """Without the servos' gravity compensation the limbs sag under 1 g on the testbed
    (below the rest posture the start height is measured on); the emulation's start height
    is raised by that sag, so the lowest foot starts at the plan's clearance (hop:
    touching) as in the reference world. With it (the default) they sag by the emulated
    gravity's share only: under 10 um (Eros: 1.4 um)."""
    from app.experiments.preview import emulation_config, plan_config, sagged_clearance_m

    plan = load_plan(plan_name, CFG)
    off = with_values(CFG, {"robot.limbs.gravity_compensation": False})
    for base, sag_min, sag_max in ((off, 1e-3, 1e-2), (CFG, 0.0, 1e-5)):
        cfg = plan_config(plan, base)
        sag = plan.approach.clearance_m - sagged_clearance_m(SimRig(cfg), cfg)
        assert sag_min <= sag < sag_max
        fixed = emulation_config(plan, cfg)
        gap = sagged_clearance_m(SimRig(fixed), fixed)
        assert gap == pytest.approx(plan.approach.clearance_m, abs=1e-9)


@pytest.mark.parametrize("plan_name", ["soft_landing", "reach"])
def test_cycle_targets_are_the_plan_at_each_cycle(plan_name: str):
    """The emulation preview's targets, evaluated once for all cycles, are the plan's
    targets at each cycle's session time; they are applied at the first cycle at plan time
    >= 0 and wherever they change, and held (unchanged) at every other cycle."""
    plan = load_plan(plan_name, CFG)
    session = Session(plan_config(plan, CFG), keep_history=False)
    rest = rest_targets_rad(CFG)
    targets, changed = cycle_targets(plan, session, rest)
    t = [session.schedule.t_begin + c * session.dt for c in range(len(targets))]
    first = next(c for c, t_c in enumerate(t) if t_c >= 0.0)
    assert not changed[:first].any() and changed[first]
    for c in range(first, len(targets)):
        np.testing.assert_array_equal(targets[c], limb_targets_rad(plan, t[c], rest))
        if c > first:
            assert changed[c] == (not np.array_equal(targets[c], targets[c - 1]))
    assert 0 < changed.sum() < len(targets) / 2  # the holds apply nothing

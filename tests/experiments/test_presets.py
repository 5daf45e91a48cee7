"""Whole experiments on the simulated testbed beside the reference world (slow: seconds each)."""

import json

import pytest

from app import config
from app.cli import main
from app.experiments.runner import run_experiment
from app.recording.reader import read_log

pytestmark = pytest.mark.slow


def test_astro_landing_json_restitution_matches_reference(capsys):
    """`mgemu run astro_landing --json`: both restitutions in [0.3, 0.9], emulation within
    15 % of the reference, impact near the paper's 3.2 s, and one JSON object printed."""
    assert main(["run", "astro_landing", "--json", "--no-log"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["experiment"] == "astro_landing"
    emu, ref = out["emulation"], out["reference"]
    for m in (emu, ref):
        for key in (
            "approach_velocity",
            "rebound_velocity",
            "restitution",
            "peak_force",
            "contact_duration",
            "impact_time",
        ):
            assert isinstance(m[key], float), key
        assert 0.3 <= m["restitution"] <= 0.9
        assert m["approach_velocity"] == pytest.approx(0.13, rel=0.02)
        assert m["impact_time"] == pytest.approx(3.2, abs=0.15)
    assert abs(emu["restitution"] - ref["restitution"]) <= 0.15 * ref["restitution"]


def test_velocity_profile_rebound_within_10_to_15_percent():
    """Fig. 6: the probe rebounds with 85-90 % of its approach velocity (the free-floating
    reference: 0.853), and the emulation within 1 % of it (measured 0.849, -0.5 %: a
    faithful emulation sits on either side of a reference 0.003 above the band's edge)."""
    res = run_experiment(config.load("velocity_profile"))
    e, ref = res.summary.emulation.restitution, res.summary.reference.restitution
    assert e is not None and ref is not None
    assert 0.85 <= ref <= 0.90
    assert e == pytest.approx(ref, rel=0.01)


@pytest.mark.parametrize("name", ["impedance_case1", "impedance_case2"])
def test_impedance_case_matches_closed_form(name):
    """Section 5 cases 1-2 on the whole testbed: damping ratio and period of the free
    response within 3 % of the closed form for the emulated mass and the chosen K, C."""
    res = run_experiment(config.load(name))
    resp = res.summary.response
    assert resp is not None
    emu, cf = resp.emulation, resp.closed_form
    assert emu.damping_ratio == pytest.approx(cf.damping_ratio, rel=0.03)
    assert emu.period_s == pytest.approx(cf.period_s, rel=0.03)


def test_session_log_reads_back(tmp_path):
    """A run's MCAP log has one cycle record per control cycle and the resolved config."""
    cfg = config.load("impedance_case4", ["experiment.duration_s=0.5"])
    out = tmp_path / "run.mcap"
    res = run_experiment(cfg, out)
    log = read_log(out)
    cyc = log.cycles()
    n_expected = round((cfg.experiment.duration_s - (-cfg.experiment.settle_s)) * 1000)
    assert abs(len(cyc.t_s) - n_expected) <= 1
    assert log.config == cfg
    assert res.log_path == out
    kinds = [ev.kind for ev in log.events]
    assert "start" in kinds and "stop" in kinds


def test_bad_override_is_one_clear_line(capsys):
    """A wrong --set value exits with status 2 and names the YAML path, no traceback."""
    assert main(["run", "astro_landing", "--set", "controller.C=[0,0,-1,0,0,0]"]) == 2
    err = capsys.readouterr().err
    assert "controller.C[2]: must be >= 0.0, got -1" in err
    assert "Traceback" not in err


def test_feed_forward_lead_closes_the_loop_delay_gap():
    """The arm's feed-forward lead over the known loop delay (mode 'lead') brings the
    landing's restitution within 3 % of the reference on the ideal arm (exact joint
    readings, no drive lag), and closes part of the gap on the realistic one; mode 'off'
    leaves a larger error on both."""

    def error(*overrides):
        s = run_experiment(config.load("astro_landing", list(overrides))).summary
        e, r = s.emulation.restitution, s.reference.restitution
        assert e is not None and r is not None
        return abs(e - r) / r

    ideal = ("arm.encoders.enabled=false", "arm.servo.velocity_time_constant_s=0")
    with_lead = error("controller.delay_compensation.mode=lead", *ideal)
    without = error("controller.delay_compensation.mode='off'", *ideal)
    assert with_lead <= 0.03
    assert without > with_lead + 0.01
    real_lead = error("controller.delay_compensation.mode=lead")
    real_off = error("controller.delay_compensation.mode='off'")
    assert real_off > real_lead + 0.01


def test_long_sensor_delay_stays_stable_in_free_flight():
    """With 20 ms of sensor delay and the automatic lead, the landing still runs to its end
    without a safety fault (the lead is capped below what destabilizes free flight)."""
    res = run_experiment(
        config.load(
            "astro_landing", ["sensor.delay_s=0.02", "controller.delay_compensation.mode=lead"]
        )
    )
    emu = res.summary.emulation
    assert emu.contact and emu.restitution is not None

"""The landing finder: candidates to configs, verdicts per landing, boundary and best
selection, the whole search with its outputs, and the emulation started at an attitude."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from app import config
from app.errors import ConfigError
from app.experiments import find_landing as fl
from app.experiments import landing_candidates as cand
from app.experiments import landing_coarse as coarse
from app.experiments import landing_confirm as conf
from app.experiments import landing_selection as sel
from app.experiments.distributed import read_rows
from app.experiments.landing_report import render
from app.experiments.search_space import make_space, parse_vary
from app.experiments.tilted_start import AttitudeStartRig
from app.sim.landing_world import landing_world
from app.sim.rollout import roll_landings


@pytest.fixture(scope="module")
def cfg() -> config.Config:
    return config.load("astro_landing")


def _cand(cfg, **kw):
    return cand.candidate_of(cfg, {"posture": "stance", "gravity": "itokawa"} | kw)


def test_candidate_sets_posture_and_config_keys(cfg):
    """A candidate's world has its named posture and any config key it varies."""
    c = _cand(cfg, posture="crouch", **{"surface.stiffness_N_m": 5000.0})
    w = cand.world_config(cfg, c)
    assert w.robot.limbs.posture_deg == cfg.robot.limbs.postures["crouch"]
    assert w.surface.stiffness_N_m == 5000.0


def test_bad_posture_and_gravity_name_the_allowed_values(cfg):
    """An unknown posture lists the postures; an unknown preset lists the presets."""
    with pytest.raises(ConfigError, match="postures: crouch, reach, stance, tuck"):
        cand.world_config(cfg, _cand(cfg, posture="squat"))
    with pytest.raises(ConfigError, match="must be one of"):
        cand.landing_case(cfg, _cand(cfg, gravity="moon"))


def test_landing_case_units(cfg):
    """Yaw rate goes from deg/s to rad/s, the preset to its gravity [m/s^2]."""
    case = cand.landing_case(cfg, _cand(cfg, yaw_rate_deg_s=90.0, gravity="bennu"))
    assert case.yaw_rate_rad_s == pytest.approx(math.pi / 2)
    assert case.gravity_m_s2 == config.GRAVITY_PRESETS["bennu"]


def _rows(xs, safe, margin):
    return [
        {
            "id": str(i),
            "status": "ok",
            "posture": "stance",
            "gravity": "itokawa",
            "approach_velocity": x,
            "safe": s,
            "attached": s,
            "emulable": True,
            "hull_contact": False,
            "reason": "attached" if s else "rests too late",
            "escape_margin": m,
            "peak_force_N": 10.0,
        }
        for i, (x, s, m) in enumerate(zip(xs, safe, margin, strict=True))
    ]


def test_boundary_pairs_and_best_are_chosen_from_the_rows():
    """The closest safe/unsafe pair is the boundary; the best has the largest margin."""
    space = make_space([parse_vary("approach_velocity=0:1"), parse_vary("posture=stance")])
    rows = _rows(
        [0.1, 0.3, 0.45, 0.6, 0.9], [True, True, True, False, False], [0.9, 0.7, 0.5, 0, 0]
    )
    pairs = sel.boundary_pairs(rows, space)
    assert pairs[0][:2] == (2, 3) and pairs[0][2] == pytest.approx(0.15)
    assert sel.best_index(rows) == 0
    picks = sel.select_confirmations(rows, space, 3)
    assert picks == [(0, "best"), (2, "boundary attached"), (3, "boundary not attached")]
    assert sel.boundary_causes(rows, space) == {"rests too late": 3}


def test_coarse_batch_judges_each_landing(cfg):
    """Level landings on Itokawa: slow ones attach on all feet, within the F/T range; a
    fast one does not come to rest within the limit."""
    cands = [_cand(cfg, approach_velocity=v) for v in (0.05, 0.3)]
    world = cand.world_config(cfg, cands[0])
    batch = coarse.CoarseBatch(
        world, tuple(cand.landing_case(world, c) for c in cands), ("itokawa", "itokawa"), 3600.0
    )
    slow, fast = coarse.coarse_batch(batch)
    assert slow["attached"] and slow["safe"] and slow["all_feet"] and slow["emulable"]
    assert slow["restitution"] == pytest.approx(0.55, abs=0.02)
    assert slow["time_to_rest_s"] < 3600.0 and 0 < slow["escape_margin"] < 1
    assert not fast["attached"] and fast["reason"] in ("rests too late", "escapes")
    assert fast["peak_force_N"] > slow["peak_force_N"]


VERDICTS = ("kind", "attached", "reason", "safe", "all_feet", "hull_contact", "feet_max")
VERDICTS += ("ft_ok", "ft_axis", "emulable", "arm_limits")


def test_batched_segmented_rollout_gives_the_plain_verdicts(cfg):
    """Candidates landed together in 100-step segments (decided ones dropped between
    segments) get the verdicts, and to 1e-3 the figures, of each landed alone in one
    rollout over the whole horizon."""
    specs = [(0.05, 0.0, "itokawa"), (0.12, 10.0, "bennu"), (0.2, -15.0, "itokawa")]
    specs += [(0.08, 5.0, "bennu"), (0.3, 0.0, "itokawa")]
    cands = [_cand(cfg, approach_velocity=v, pitch_deg=p, gravity=g) for v, p, g in specs]
    wcfg = cand.world_config(cfg, cands[0])
    cases = tuple(cand.landing_case(wcfg, c) for c in cands)
    gravity = tuple(g for _, _, g in specs)
    batched = coarse.coarse_batch(coarse.CoarseBatch(wcfg, cases, gravity, 3600.0))
    world = landing_world(wcfg)
    horizon = int((coarse.WINDOW_S + 0.5) / world.model.opt.timestep)  # touch-down + window
    for i, row in enumerate(batched):
        one = coarse.CoarseBatch(wcfg, cases[i : i + 1], gravity[i : i + 1], 3600.0)
        out = roll_landings(
            world,
            list(one.cases),
            window_s=coarse.WINDOW_S,
            chunk_steps=horizon,
            coarse_steps=False,
        )
        assert out.case_steps[0] == horizon  # one segment: the plain rollout
        (plain,) = coarse.landing_rows(world, one, out)
        assert {k: row[k] for k in VERDICTS} == {k: plain[k] for k in VERDICTS}, specs[i]
        for k in ("restitution", "escape_margin", "peak_force_N", "ft_fraction"):
            assert row[k] == pytest.approx(plain[k], rel=1e-3, abs=1e-9), (specs[i], k)


def test_emulation_config_flies_briefly_at_the_candidate_velocity(cfg):
    """The confirmation run starts 0.25 s of flight away, with the candidate's velocity."""
    c = _cand(cfg, approach_velocity=0.1, tangential_velocity=0.02, tilt_deg=10.0, gravity="bennu")
    e = conf.emulation_config(cfg, c, {"landing_s": 0.3})
    assert e.experiment.start_height_m == pytest.approx(0.025)
    assert e.experiment.landing_velocity_m_s == 0.0
    n = np.array([math.sin(math.radians(10)), 0.0, math.cos(math.radians(10))])
    v = np.array(e.experiment.initial_twist_W[:3])
    assert v @ n == pytest.approx(-0.1) and np.linalg.norm(v) == pytest.approx(
        math.hypot(0.1, 0.02)
    )
    assert e.controller.gravity.preset == "bennu" and e.surface.tilt_deg == 10.0
    assert e.experiment.duration_s == pytest.approx(0.25 + 0.3 + 0.4)


def test_attitude_rig_holds_the_robot_pitched_at_the_start_height(cfg):
    """The rig starts B at the attitude, its lowest point start_height_m above the table."""
    c = config.load("astro_landing", ["experiment.start_height_m=0.05"])
    case = cand.landing_case(c, _cand(c, pitch_deg=12.0))
    rig = AttitudeStartRig(c, case.attitude_W_B())
    rig.start()
    truth = rig.truth()
    rot = np.zeros(9)
    import mujoco

    mujoco.mju_quat2Mat(rot, truth.robot.quat_W_B)
    np.testing.assert_allclose(rot.reshape(3, 3), case.attitude_W_B(), atol=1e-6)
    lowest = truth.p_feet_W[:, 2].min() - c.robot.limbs.foot_radius_m
    assert lowest == pytest.approx(0.05, abs=2e-3)  # limbs sag a little in 1 g


def test_find_landing_writes_the_map_the_table_and_the_report(cfg, tmp_path: Path):
    """A tiny search: every candidate in the CSV, the safe region, map, result and report;
    the best is confirmed in the emulation with its errors; a rerun skips every candidate."""
    space = cand.default_space(
        cfg,
        [
            parse_vary("approach_velocity=0.04:0.3"),
            parse_vary("pitch_deg=-2:2"),
            parse_vary("posture=stance"),
            parse_vary("gravity=itokawa"),
        ],
        samples=4,
    )
    out = tmp_path / "fl"
    res = fl.find_landing(cfg, space, out, fl.Settings(confirm=1), processes=1, progress=False)
    rows = read_rows(out / "candidates.csv")
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    for name in ("safe_region.csv", "map.png", "result.json", "report.html"):
        assert (out / name).stat().st_size > 100
    assert res.best is not None and res.best["safe"]
    (run,) = res.confirmations
    assert run["role"] == "best" and run["status"] == "ok"
    assert run["attached_emu"] and run["confirmed"] and abs(run["e_error"]) < 0.05
    again = fl.find_landing(cfg, space, out, fl.Settings(confirm=0), processes=1, progress=False)
    assert again.coarse_skipped == 4 and again.coarse_ran == 0
    (out / "report.html").unlink()
    assert (
        render(out).name == "report.html" and "Best strategy" in (out / "report.html").read_text()
    )
    assert json.loads((out / "result.json").read_text())["n_candidates"] == 4


def test_cli_find_landing_prints_the_figures(tmp_path: Path, capsys):
    """`mgemu find-landing` runs the coarse stage and prints its count, time and the best."""
    from app.cli import main

    argv = ["find-landing", "astro_landing", "--vary", "approach_velocity=0.05:0.1"]
    argv += ["--vary", "posture=stance", "--vary", "gravity=itokawa", "--samples", "2"]
    argv += ["--confirm", "0", "--processes", "1", "--quiet", "--out", str(tmp_path)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "coarse stage: 2 candidates" in out and "best strategy" in out
    assert (tmp_path / "report.html").exists()


def test_cli_find_landing_bad_key_is_one_clear_line(tmp_path: Path, capsys):
    """A key that is neither a landing key nor a config field exits 2 naming it."""
    from app.cli import main

    argv = ["find-landing", "astro_landing", "--vary", "nope=0:1", "--out", str(tmp_path)]
    assert main(argv) == 2
    assert "no config field 'nope'" in capsys.readouterr().err

"""The emulation preview's fast path (targets evaluated once and applied where they change,
cycles stepped without records, the testbed's raw state taped and its truth derived after
the run) predicts what the plain path does: a session stepping with step(), reading the
rig's ground truth every cycle and setting the plan's targets at every cycle."""

from __future__ import annotations

import numpy as np
import pytest

from app import config
from app.control.plan_schedule import limb_targets_rad
from app.engine.session import Session
from app.experiments.plans import load_plan
from app.experiments.preview import (
    emulation_config,
    plan_config,
    predict_emulation,
    rest_targets_rad,
)
from app.sim.testbed import SimRig
from app.sim.truth import stack_truths

CFG = config.load()


def _plain_path(plan_name: str):
    """(plan time of each cycle, its records from plan time 0) the plain way."""
    plan = load_plan(plan_name, CFG)
    cfg = emulation_config(plan, plan_config(plan, CFG))
    rig = SimRig(cfg)
    session = Session(cfg, rig=rig, keep_history=False, truth_every_cycle=True)
    rest = rest_targets_rad(cfg)
    session.start()
    recs = []
    while not session.done:
        t = session.t_s
        if t >= 0.0:
            q = limb_targets_rad(plan, t, rest)
            rig.set_limb_targets(q)
            session.controller.set_limb_posture(q)
        rec = session.step()
        if rec.t_s >= 0.0:
            recs.append(rec)
        assert session.controller.safety.state.name != "FAULT"
    return plan, cfg, recs


@pytest.mark.parametrize("plan_name", ["reach", "hop"])
def test_fast_emulation_preview_is_the_plain_run(plan_name: str):
    """Every taped array of the emulation preview equals, bit for bit, the plain run's per
    cycle truth, raw F/T reading and arm angles (reach: the limbs move in contact; hop: a
    push-off and a flight)."""
    plan, cfg, recs = _plain_path(plan_name)
    run = predict_emulation(plan, plan_config(plan, CFG))
    truth = stack_truths([r.truth for r in recs])
    assert run.fault is None and len(run.t_s) == len(recs)
    np.testing.assert_array_equal(run.t_s, np.array([r.t_s for r in recs]) + cfg.loop.dt)
    np.testing.assert_array_equal(run.wrench_S, [r.wrench_raw_S for r in recs])
    np.testing.assert_array_equal(run.p_B_W, truth.p_B_W)
    np.testing.assert_array_equal(run.quat_W_B, truth.quat_W_B)
    np.testing.assert_array_equal(run.v_B_W, truth.twist_B_W[:, :3])
    np.testing.assert_array_equal(run.w_B_W, truth.twist_B_W[:, 3:])
    np.testing.assert_array_equal(run.q_limbs_rad, truth.q_limbs_rad)
    np.testing.assert_array_equal(run.contact_force_W, truth.foot_force_W.sum(axis=1))
    np.testing.assert_array_equal(run.q_arm_rad, [r.q_arm_true_rad for r in recs])
    assert run.in_contact.any()  # the plan did touch the table: the forces were compared

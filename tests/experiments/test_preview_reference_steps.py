"""The reference-world preview takes a control cycle in one physics step while the robot is
clear of the table (app.sim.cycle_rollout): it predicts what the world's own steps predict,
never takes a one-step cycle near the table, and with those off it is one mujoco.rollout of
the world, to the last bit."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from app import config
from app.experiments.plans import list_plans, load_plan
from app.experiments.preview import plan_config, predict_reference, reference_inputs
from app.experiments.preview_checks import events_of, world_checks
from app.sim.cycle_rollout import CHUNK_CYCLES, CLEAR_GAP_M, cycle_models, roll_cycles
from app.sim.landing_world import STATE_SPEC

CFG = config.load()
PLANS = list_plans()


def _plan(name: str):
    plan = load_plan(name, CFG)
    return plan, plan_config(plan, CFG)


def test_shipped_plans_are_found():
    assert {"soft_landing", "hop", "hop_escape", "reach"} <= set(PLANS)


def test_world_steps_throughout_are_one_rollout_of_the_world():
    plan, cfg = _plan("hop")  # on the table at the start, then in flight
    inputs = reference_inputs(plan, cfg)
    n = 3 * CHUNK_CYCLES + 37  # several chunks, the last one short
    ctrl, sub = inputs.ctrl[:n], cfg.loop.physics_substeps
    models = cycle_models(inputs.world, sub)
    chunked = roll_cycles(models, inputs.state0, ctrl, coarse_steps=False)
    m = inputs.world.model
    u = np.repeat(ctrl, sub, axis=0)[None]
    st, se = rollout.rollout(m, mujoco.MjData(m), inputs.state0[None], u)
    assert not chunked.coarse.any()
    assert np.array_equal(chunked.states, st[0, sub - 1 :: sub])
    assert np.array_equal(chunked.sensors, se[0, sub - 1 :: sub])


@pytest.mark.parametrize("plan_name", PLANS)
def test_one_step_cycles_predict_what_the_world_steps_do(plan_name: str):
    plan, cfg = _plan(plan_name)
    fast = predict_reference(plan, cfg)
    fine = predict_reference(plan, cfg, coarse_steps=False)
    assert fast.one_step_cycles is not None
    assert np.array_equal(fast.in_contact, fine.in_contact)
    assert events_of(fast) == events_of(fine)
    np.testing.assert_allclose(fast.p_B_W, fine.p_B_W, rtol=0, atol=1e-6)  # [m]
    np.testing.assert_allclose(fast.v_B_W, fine.v_B_W, rtol=0, atol=1e-6)  # [m/s]
    np.testing.assert_allclose(fast.w_B_W, fine.w_B_W, rtol=0, atol=1e-6)  # [rad/s]
    np.testing.assert_allclose(fast.q_limbs_rad, fine.q_limbs_rad, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.vcom_W, fine.vcom_W, rtol=0, atol=1e-5)  # [m/s]
    checks = zip(
        world_checks(fast, plan, cfg, events_of(fast)),
        world_checks(fine, plan, cfg, events_of(fine)),
        strict=True,
    )
    for a, b in checks:
        assert (a.name, a.passed) == (b.name, b.passed)
        # the F/T wrench ripples within a cycle with the servos' per-cycle targets: a
        # one-step cycle samples it at its start, a fine one in its middle
        assert a.value == pytest.approx(b.value, rel=0.01, abs=1e-6), a.name


@pytest.mark.parametrize(("plan_name", "at_least"), [("soft_landing", 0.9), ("hop_escape", 0.9)])
def test_flights_are_taken_in_one_step_per_cycle(plan_name: str, at_least: float):
    plan, cfg = _plan(plan_name)
    run = predict_reference(plan, cfg)
    assert run.one_step_cycles is not None
    assert run.one_step_cycles.mean() >= at_least
    # and back to the world's steps at every contact
    assert not (run.one_step_cycles & run.in_contact).any()


def _gaps_m(models, states: np.ndarray) -> np.ndarray:
    """Smallest robot-table gap at each state [m] (the models' distance sensors)."""
    d = mujoco.MjData(models.fine)
    out = np.empty(len(states))
    for i, s in enumerate(states):
        mujoco.mj_setState(models.fine, d, s, STATE_SPEC)
        mujoco.mj_forward(models.fine, d)
        out[i] = d.sensordata[models.n_world_sensors :].min()
    return out


@pytest.mark.parametrize("plan_name", ["soft_landing", "hop"])
def test_no_one_step_cycle_starts_or_ends_near_the_table(plan_name: str):
    plan, cfg = _plan(plan_name)
    inputs = reference_inputs(plan, cfg)
    models = cycle_models(inputs.world, cfg.loop.physics_substeps)
    rolled = roll_cycles(models, inputs.state0, inputs.ctrl)
    c = np.flatnonzero(rolled.coarse)
    assert len(c) > 0
    starts = np.vstack([inputs.state0[None], rolled.states])[c]  # the state before cycle c
    assert _gaps_m(models, starts).min() >= CLEAR_GAP_M
    assert _gaps_m(models, rolled.states[c]).min() >= CLEAR_GAP_M
    # the guard is not vacuous: the fine cycles include states nearer than it
    assert _gaps_m(models, rolled.states[~rolled.coarse]).min() < CLEAR_GAP_M


def test_one_step_cycle_sensors_are_read_at_its_start():
    plan, cfg = _plan("soft_landing")
    inputs = reference_inputs(plan, cfg)
    models = cycle_models(inputs.world, cfg.loop.physics_substeps)
    rolled = roll_cycles(models, inputs.state0, inputs.ctrl)
    m = inputs.world.model
    d = mujoco.MjData(m)
    cycles = np.flatnonzero(rolled.coarse[1:])[::97] + 1
    for c in cycles:
        mujoco.mj_setState(m, d, rolled.states[c - 1], STATE_SPEC)
        d.ctrl[:] = inputs.ctrl[c]
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(rolled.sensors[c], d.sensordata, rtol=1e-9, atol=1e-9)

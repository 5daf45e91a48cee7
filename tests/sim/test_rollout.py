"""Batched landings: the rollout world is the reference world, its read-outs are right."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from app.config import Config, with_values
from app.maths.rotations import matrix_to_quat
from app.model.emulated import emulated_body
from app.model.start_pose import default_start
from app.sim.cycle_rollout import cycle_models
from app.sim.landing_world import LandingCase, LandingWorld
from app.sim.reference import ReferenceWorld
from app.sim.rollout import roll_landings
from app.sim.testbed import SimRig
from app.sim.truth import foot_forces_W

G_ITOKAWA = 8.7e-5


def _cfg(gravity: str | None = None, **surface) -> Config:
    values = {"surface.stiffness_N_m": 1.0e4, "surface.damping_Ns_m": 535.0}
    values.update({f"surface.{k}": v for k, v in surface.items()})
    if gravity is not None:
        values["controller.gravity.preset"] = gravity
    return with_values(Config(), values)


@pytest.fixture(scope="module")
def world() -> LandingWorld:
    return LandingWorld(_cfg())


def _case(**kw) -> LandingCase:
    base = dict(
        approach_velocity_m_s=0.13,
        tangential_velocity_m_s=0.0,
        roll_deg=0.0,
        pitch_deg=0.0,
        yaw_rate_rad_s=0.0,
        tilt_deg=0.0,
        friction=0.6,
        gravity_m_s2=G_ITOKAWA,
    )
    return LandingCase(**(base | kw))


def _model_arrays(m: mujoco.MjModel) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(m):
        if name.startswith("_"):
            continue
        val = getattr(m, name)
        if isinstance(val, np.ndarray) and val.dtype.kind in "fiub":
            out[name] = val
    return out


def test_variant_equals_the_model_built_with_those_surface_values(world):
    """Tilt, friction and gravity set on a copy give the builder's model (every array)."""
    cfg = _cfg("bennu", tilt_deg=12.0, friction=0.9)
    body = emulated_body(cfg)
    built = ReferenceWorld(cfg, body.extra_mass_kg, body.extra_inertia_diag).model
    variant = world.variant(12.0, 0.9, cfg.controller.gravity.g_m_s2)
    np.testing.assert_allclose(variant.opt.gravity, built.opt.gravity, rtol=1e-15)
    a, b = _model_arrays(variant), _model_arrays(built)
    sensors = {k for k in a if k.startswith("sensor_") or k in ("nsensordata",)}
    for name in sorted(set(b) - sensors - {"site_pos", "site_quat", "site_size", "site_rgba"}):
        if name.startswith(("site_", "name_", "names", "text_", "nsite")):
            continue
        np.testing.assert_allclose(a[name], b[name], rtol=1e-12, atol=1e-12, err_msg=name)


def test_rollout_follows_the_reference_world_step_for_step():
    """A case rolled out equals ReferenceWorld.step from the same start (tilted, pitched, spun)."""
    cfg = _cfg("itokawa", tilt_deg=12.0)
    world = LandingWorld(_cfg())
    case = _case(tilt_deg=12.0, pitch_deg=8.0, tangential_velocity_m_s=0.03, yaw_rate_rad_s=0.2)
    state0 = world.initial_state(case)
    model = world.variant(12.0, 0.6, G_ITOKAWA)
    body = emulated_body(cfg)
    ref = ReferenceWorld(cfg, body.extra_mass_kg, body.extra_inertia_diag)
    p, rot = world.start_pose(case)
    ref.reset(p, matrix_to_quat(rot), case.twist_W())
    n = 400
    states, _ = rollout.rollout(model, mujoco.MjData(model), state0[None], nstep=n)
    ref.step(n * ref.model.opt.timestep)
    nq = model.nq
    np.testing.assert_allclose(states[0, -1, 1 : 1 + nq], ref.data.qpos, atol=1e-9)
    np.testing.assert_allclose(states[0, -1, 1 + nq : 1 + nq + model.nv], ref.data.qvel, atol=1e-7)
    assert ref.data.ncon > 0  # the comparison went through the contact


def test_foot_contact_read_out_is_the_force_on_each_foot_in_W():
    """The contact sensors give the same per-foot force as reference.foot_forces_W (tilted)."""
    world = LandingWorld(_cfg(tilt_deg=15.0))
    model = world.variant(15.0, 0.6, 0.0)
    case = _case(tilt_deg=15.0, pitch_deg=5.0, tangential_velocity_m_s=0.05)
    states, sens = rollout.rollout(
        model, mujoco.MjData(model), world.initial_state(case)[None], nstep=60
    )
    read = world.read(states, sens)
    data = mujoco.MjData(model)
    # Sensors of an output step are evaluated at the state the step started from.
    mujoco.mj_setState(model, data, states[0, -2], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.sensordata, sens[0, -1], atol=1e-9)
    ids_ref = world.placer.ids
    expected = foot_forces_W(model, data, ids_ref)
    assert np.linalg.norm(expected) > 1.0
    np.testing.assert_allclose(read["foot_force_W"][0, -1], expected, atol=1e-9)


@pytest.mark.parametrize("roll_rad", [0.0, 0.2])
def test_sensor_read_out_at_rest_is_the_testbed_reading_of_the_hanging_payload(roll_rad):
    """Still and in zero g, the predicted F/T reading is the payload's 1 g weight as the
    simulated testbed's sensor reads it (level and rolled)."""
    cfg = _cfg()
    world = LandingWorld(cfg)
    model = world.variant(0.0, 0.6, 0.0)
    case = _case(approach_velocity_m_s=0.0, roll_deg=float(np.degrees(roll_rad)))
    states, sens = rollout.rollout(
        model, mujoco.MjData(model), world.initial_state(case)[None], nstep=2
    )
    predicted = world.read(states, sens)["wrench_S"][0, -1]
    rig = SimRig(cfg)
    rig.reset(default_start(cfg), np.array([np.cos(roll_rad / 2), np.sin(roll_rad / 2), 0.0, 0.0]))
    rig.advance(0.05)
    testbed = rig.true_wrench_S()
    np.testing.assert_allclose(predicted[:3], testbed[:3], atol=2e-3 * np.linalg.norm(testbed[:3]))
    np.testing.assert_allclose(predicted[3:], testbed[3:], atol=5e-3)


def test_flat_landing_leaves_with_the_reference_restitution(world):
    """A level landing at 0.13 m/s leaves the surface on all feet with e ~ 0.55 (the
    astro_landing reference world gives 0.548), pushing the virtual mass up the sensor's -z."""
    out = roll_landings(world, [_case()])
    assert out.kind[0] == "left" and out.feet_max[0] == 6 and not out.hull_contact[0]
    assert out.restitution[0] == pytest.approx(0.548, abs=0.01)
    assert out.v_out_W[0, 2] > 0 and abs(out.v_out_W[0, 0]) < 1e-6
    assert out.peak_force_N[0] > 30.0
    weight = 4.62 * 9.80665
    assert out.peak_wrench_S[0, 2] == pytest.approx(weight, rel=0.05)  # the load partly
    assert out.peak_wrench_S[0, 3] < 1e-6  # cancels the weight; no torque on a level landing


def test_chunking_and_batching_do_not_change_the_outcome(world):
    """The same cases decided in small or large chunks, alone or batched, agree to 1e-6."""
    cases = [_case(), _case(pitch_deg=10.0, approach_velocity_m_s=0.2)]
    a = roll_landings(world, cases, chunk_steps=40)
    b = roll_landings(world, cases[:1], chunk_steps=300)
    np.testing.assert_allclose(a.v_out_W[0], b.v_out_W[0], atol=1e-6)
    assert a.kind[1] in ("left", "window") and a.feet_max[1] < 6


def test_no_approach_speed_means_no_contact(world):
    """A robot that does not move toward the surface never touches it within the window."""
    out = roll_landings(world, [_case(approach_velocity_m_s=0.0)], window_s=0.05)
    assert out.kind[0] == "no contact" and not out.contact[0]


def test_flights_in_coarse_steps_give_the_outcomes_of_the_world_steps(world):
    """Flights clear of the table in 1 ms steps (app.sim.cycle_rollout) land as the world's
    own 0.5 ms steps throughout do: one-foot landings that rock and touch again after
    long flights (the benchmark's), a tilted, rolled, sliding and spinning one, a level
    one, and one still on the slope when its window closes.

    Tolerances: touch-down is exact (the start, 1 mm from the table, is taken in the
    world's steps up to it); contact is always in the world's steps, so what differs is
    RK4's error in the flights (~5e-7 of the limbs' speed at 1 ms): kinds and counts
    equal, restitution and forces to 1e-5 relative (measured <= 1e-7). A landing is
    decided, and its flange box and F/T peaks sampled, at the coarse steps' 1 ms in a
    flight: decision times to one coarse step, the flange box to its speed over it, the
    F/T peaks to 1e-3 N (N m) (measured 5e-4, still on the slope at the window's end). The
    velocity at a window's close is no rebound and is not compared: the two clocks, sums
    of 1 and 0.5 ms steps, may round the close one fine step apart."""
    g_bench = 9.80665e-6
    cases = [
        _case(approach_velocity_m_s=0.051, pitch_deg=14.7, gravity_m_s2=g_bench),
        _case(approach_velocity_m_s=0.177, pitch_deg=12.9, gravity_m_s2=g_bench),
        _case(
            tilt_deg=12.0,
            roll_deg=3.0,
            pitch_deg=8.0,
            tangential_velocity_m_s=0.03,
            yaw_rate_rad_s=0.2,
        ),
        _case(),
        _case(approach_velocity_m_s=0.02, pitch_deg=15.0, tilt_deg=15.0, friction=0.9),
    ]
    fast = roll_landings(world, cases, threads=2, window_s=3.0)
    exact = roll_landings(world, cases, threads=2, window_s=3.0, coarse_steps=False)
    h = world.model.opt.timestep
    world_steps = np.round(fast.t_rolled_s / h)
    assert (fast.case_steps < world_steps)[:3].all()  # flights in coarse steps
    assert fast.case_steps[0] < 0.7 * world_steps[0]  # 2 s of it, then contact again
    assert list(exact.kind) == ["left"] * 4 + ["window"]
    for name in ("contact", "kind", "feet_max", "hull_contact"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(exact, name), err_msg=name)
    np.testing.assert_array_equal(fast.t_touch_s, exact.t_touch_s)
    np.testing.assert_array_equal(fast.v_in_W, exact.v_in_W)
    for name in ("peak_force_N", "peak_foot_force_N"):
        np.testing.assert_allclose(getattr(fast, name), getattr(exact, name), rtol=1e-5)
    left = exact.kind == "left"
    np.testing.assert_allclose(fast.restitution[left], exact.restitution[left], rtol=1e-5)
    np.testing.assert_allclose(fast.v_out_W[left], exact.v_out_W[left], rtol=1e-5, atol=1e-9)
    coarse_s = world.cfg.loop.dt
    np.testing.assert_allclose(fast.t_end_s, exact.t_end_s, atol=coarse_s)
    sweep_m = (exact.peak_flange_speed_m_s * coarse_s)[:, None]
    assert (np.abs(fast.flange_min_W - exact.flange_min_W) <= sweep_m).all()
    assert (np.abs(fast.flange_max_W - exact.flange_max_W) <= sweep_m).all()
    np.testing.assert_allclose(fast.peak_wrench_S, exact.peak_wrench_S, atol=1e-3)
    for name in ("peak_flange_speed_m_s", "peak_rate_rad_s"):
        np.testing.assert_allclose(getattr(fast, name), getattr(exact, name), rtol=1e-4)


def test_no_coarse_steps_outside_rk4s_stability_region_on_the_table():
    """At 250 Hz with 8 physics steps a cycle (0.5 ms steps, 4 ms cycles) a coarse step
    would put the table top's -1760 1/s mode at |s| h = 7, outside RK4's stability region
    (2.785): every step is the world's own, as with coarse_steps=False."""
    cfg = with_values(_cfg(), {"loop.rate_hz": 250.0, "loop.physics_substeps": 8})
    world = LandingWorld(cfg)
    assert world.model.opt.timestep == pytest.approx(5e-4)
    assert not cycle_models(world, 8).coarse_ok
    case = _case(approach_velocity_m_s=0.1, pitch_deg=10.0)
    out = roll_landings(world, [case], window_s=0.5)
    assert out.case_steps[0] == round(out.t_rolled_s[0] / world.model.opt.timestep)
    exact = roll_landings(world, [case], window_s=0.5, coarse_steps=False)
    assert out.restitution[0] == exact.restitution[0]

"""Reference world: free-floating robot conserves momentum, bounces off the table."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from app.config import Config, with_values
from app.errors import ConfigError
from app.model import astro, mjcf
from app.model.emulated import emulated_body, emulated_com_velocity, reference_mass_floor_kg
from app.model.start_pose import default_start
from app.sim.reference import ReferenceWorld


def _world(cfg: Config, extra: float = 1.0) -> ReferenceWorld:
    return ReferenceWorld(cfg, extra, np.full(3, 0.02))


def test_reset_twist_round_trip():
    """truth() reports the pose and twist (v of B's origin, omega in W) given to reset()."""
    cfg = Config()
    world = _world(cfg)
    quat = np.array([np.cos(0.2), 0.0, np.sin(0.2), 0.0])
    twist = np.array([0.01, -0.02, 0.03, 0.1, -0.2, 0.3])
    world.reset(np.array([0.6, 0.1, 0.7]), quat, twist)
    truth = world.truth()
    np.testing.assert_allclose(truth.p_B_W, [0.6, 0.1, 0.7], atol=1e-12)
    assert abs(abs(truth.quat_W_B @ quat) - 1) < 1e-12
    np.testing.assert_allclose(truth.twist_B_W, twist, atol=1e-12)
    rest = np.tile(np.radians(cfg.robot.limbs.posture_deg), cfg.robot.limbs.count)
    np.testing.assert_allclose(truth.q_limbs_rad, rest, atol=1e-12)


def test_com_excludes_the_virtual_mass():
    """com_W is the robot's own com (the welded virtual mass at B does not shift it)."""
    cfg = Config()
    world = _world(cfg, extra=5.0)
    world.reset(np.array([0.6, 0.0, 0.7]), np.array([1.0, 0, 0, 0]), np.zeros(6))
    com_B = astro.payload_properties(cfg.robot).com_B
    np.testing.assert_allclose(world.truth().com_W, np.array([0.6, 0.0, 0.7]) + com_B, atol=1e-12)


def _momenta(world: ReferenceWorld) -> tuple[np.ndarray, np.ndarray]:
    m, d = world.model, world.data
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)
    b = world.ids.base_body
    return m.body_subtreemass[b] * d.subtree_linvel[b], d.subtree_angmom[b].copy()


def test_momentum_conserved_without_gravity_or_contact():
    """In zero g, far from the table, linear momentum holds to 1e-9 and angular to 1e-6 rel."""
    cfg = with_values(Config(), {"controller.gravity.preset": "zero"})
    world = _world(cfg)
    twist = np.array([0.05, -0.02, 0.01, 0.4, -0.3, 0.6])
    world.reset(np.array([0.6, 0.0, 3.0]), np.array([1.0, 0, 0, 0]), twist)
    p0, l0 = _momenta(world)
    q0 = world.truth().q_limbs_rad
    world.step(0.5)
    p1, l1 = _momenta(world)
    assert np.abs(world.truth().q_limbs_rad - q0).max() > 1e-4  # limbs did flex (spin)
    np.testing.assert_allclose(p1, p0, atol=1e-9)
    assert np.linalg.norm(l1 - l0) < 1e-6 * np.linalg.norm(l0)


@pytest.mark.parametrize("payload", ["astro", "probe"])
def test_dropped_robot_bounces(payload):
    """Thrown down at 0.13 m/s onto the table in micro-g, the feet push and v_com turns upward."""
    cfg = with_values(Config(), {"robot.payload": payload, "experiment.start_height_m": 0.005})
    world = _world(cfg)
    world.reset(default_start(cfg), np.array([1.0, 0, 0, 0]), np.array([0, 0, -0.13, 0, 0, 0]))
    max_push, vz = 0.0, []
    for _ in range(300):
        world.step(cfg.loop.dt)
        truth = world.truth()
        max_push = max(max_push, float(truth.foot_force_W[:, 2].sum()))
        vz.append(truth.vcom_W[2])
    assert vz[0] < -0.12
    assert max_push > 10.0
    assert vz[-1] > 0.02  # rebounds (slower than it came in: limbs and contact absorb)
    assert vz[-1] < 0.13


@pytest.mark.parametrize("payload", ["astro", "probe"])
def test_leaving_out_the_drawing_changes_no_state(payload: str):
    """The reference world without the geoms that collide with nothing and the light
    (mjcf.without_drawing) lands a robot, limbs crouching, through the same states to the
    last bit as the drawn world."""
    cfg = with_values(Config(), {"robot.payload": payload, "experiment.start_height_m": 0.005})
    world = _world(cfg)
    drawn = mjcf.compile_spec(
        mjcf.reference_spec(cfg, 1.0, np.full(3, 0.02), drawn=True), "reference world"
    )
    assert drawn.ngeom > world.model.ngeom and drawn.nlight > world.model.nlight == 0
    twist = np.array([0.02, 0.0, -0.13, 0.0, 0.3, 0.1])
    world.reset(default_start(cfg), np.array([1.0, 0, 0, 0]), twist)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(world.model, spec))
    mujoco.mj_getState(world.model, world.data, state0, spec)
    n = 1200  # 0.6 s: touch-down, compression, rebound
    ctrl = np.zeros((1, n, world.model.nu))
    ctrl[..., world.ids.limb_servos] = np.linspace(0.0, 0.3, n)[None, :, None]  # crouching
    runs = [
        rollout.rollout(m, mujoco.MjData(m), state0[None], ctrl, nstep=n)
        for m in (world.model, drawn)
    ]
    (bare, _), (full, _) = runs
    np.testing.assert_array_equal(bare, full)
    table = 1 + world.model.jnt_qposadr[world.model.joint("table_slide").id]
    assert bare[0, :, table].min() < -1e-5  # the feet pressed the table down [m]


def test_step_rejects_partial_physics_steps():
    """step() refuses a dt that is not a whole number of physics steps."""
    from app.errors import EmulatorError

    world = _world(Config())
    with pytest.raises(EmulatorError, match="multiple of the physics step"):
        world.step(0.0007)


def _emulating(m_kg: float, inertial: bool = True) -> Config:
    m = [m_kg, m_kg, m_kg, 0.5, 0.5, 0.5]
    return with_values(Config(), {"controller.m": m, "controller.compensation.inertial": inertial})


@pytest.mark.parametrize("ratio", [2.0, 1.0, 0.75, 0.5])
def test_reference_robot_has_the_virtual_mass(ratio: float):
    """With inertial compensation the reference world's robot weighs m itself, also below
    the robot's own mass (its base lightened), and its centre of mass, put through
    emulated_com_velocity as the testbed's is, moves as the whole world's robot does."""
    m_r = astro.payload_properties(Config().robot).mass_kg
    cfg = _emulating(ratio * m_r)
    body = emulated_body(cfg)
    world = ReferenceWorld(cfg, body.extra_mass_kg, body.extra_inertia_diag)
    assert world.model.body_subtreemass[world.ids.base_body] == pytest.approx(ratio * m_r)
    world.reset(np.array([0.6, 0.0, 0.7]), np.array([1.0, 0, 0, 0]), np.zeros(6))
    world.data.qvel[world.ids.limb_dofs] = 0.5  # limbs swinging: the base moves against them
    b = world.truth()
    v = emulated_com_velocity(body, b.vcom_W, b.twist_B_W[:3])
    mujoco.mj_forward(world.model, world.data)
    mujoco.mj_subtreeVel(world.model, world.data)
    np.testing.assert_allclose(v, world.data.subtree_linvel[world.ids.base_body], atol=1e-12)


def test_lightened_base_keeps_its_shape():
    """Taking mass off the base scales its mass and inertia alike; its CoM stays."""
    m_r = astro.payload_properties(Config().robot).mass_kg
    full = ReferenceWorld(_emulating(m_r), 0.0, np.zeros(3)).model
    cfg = _emulating(0.5 * m_r)
    light = ReferenceWorld(cfg, emulated_body(cfg).extra_mass_kg, np.zeros(3)).model
    b = full.body("astro_base").id
    scale = light.body_mass[b] / full.body_mass[b]
    assert scale == pytest.approx(1.0 - 0.5 * m_r / full.body_mass[b])
    np.testing.assert_allclose(light.body_inertia[b], scale * full.body_inertia[b], rtol=1e-9)
    np.testing.assert_allclose(light.body_ipos[b], full.body_ipos[b], atol=1e-15)


def test_too_light_for_the_reference_is_refused():
    """Below the limbs' mass plus 5 % of the base the reference cannot be built: the error
    names controller.m[2] and the least mass; the emulated body itself is not refused."""
    from app.model.emulated import check_reference_body

    cfg = _emulating(1.0)
    floor = reference_mass_floor_kg(cfg)
    assert floor == pytest.approx(4.62 - 0.95 * 3.0)
    body = emulated_body(cfg)
    assert body.mass_kg == pytest.approx(1.0)
    with pytest.raises(ConfigError, match=rf"controller\.m\[2\] = 1 kg.*m >= {floor:.3g} kg"):
        check_reference_body(cfg, body)
    check_reference_body(_emulating(floor * 1.001), emulated_body(_emulating(floor * 1.001)))

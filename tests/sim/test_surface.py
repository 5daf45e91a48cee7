"""The table is a physical spring-damper: the same K [N/m] in both worlds, whatever lands."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from app import config
from app.analysis.impacts import detect_contacts
from app.config import Config, with_values
from app.errors import ConfigError
from app.experiments.runner import run_experiment
from app.maths.rotations import rot_y
from app.model import mjcf, surface
from app.model.emulated import emulated_body
from app.model.start_pose import default_start
from app.sim.reference import ReferenceWorld
from app.sim.testbed import SimRig


def _slide(model: mujoco.MjModel) -> tuple[int, int]:
    """(qpos address, dof address) of the table's slide joint."""
    j = model.joint("table_slide").id
    return int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])


@pytest.mark.parametrize("tilt", [0.0, 15.0])
def test_table_joint_is_the_configured_spring_along_the_normal(tilt: float) -> None:
    """The top slides along Ry(tilt) e_z on stiffness K and the configured damper
    damping_Ns_m, weighs top_mass_kg, and feet and table share one solref."""
    cfg = with_values(Config(), {"surface.tilt_deg": tilt})
    model = mjcf.testbed_model(cfg)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    j = model.joint("table_slide")
    _, dof = _slide(model)
    axis_W = data.xaxis[j.id]
    np.testing.assert_allclose(axis_W, rot_y(np.radians(tilt))[:, 2], atol=1e-12)
    assert model.jnt_stiffness[j.id] == pytest.approx(cfg.surface.stiffness_N_m)
    assert model.dof_damping[dof] == pytest.approx(cfg.surface.damping_Ns_m)
    assert model.body("table_top").mass[0] == pytest.approx(cfg.surface.top_mass_kg)
    assert model.body_gravcomp[model.body("table_top").id] == 1
    np.testing.assert_allclose(model.geom("table").solref, model.geom("foot1").solref)
    cfg = with_values(cfg, {"surface.damping_Ns_m": 42.0})
    assert surface.surface_params(cfg).damping_Ns_m == 42.0


@pytest.mark.parametrize("m_kg", [2.0, 10.0, 40.0])
def test_table_damping_does_not_change_with_the_virtual_mass(m_kg: float) -> None:
    """The table's damper in the testbed and in the reference world is surface.damping_Ns_m
    whatever the virtual mass m: the damping ratio a body sees, c / (2 sqrt(K M)), falls
    as its mass M grows (a physical table does not know the virtual mass)."""
    base = config.load("astro_landing")
    cfg = with_values(base, {"controller.m": [m_kg, m_kg, m_kg, 0.5, 0.5, 0.5]})
    body = emulated_body(cfg)
    tb = mjcf.testbed_model(cfg)
    ref = mjcf.reference_model(cfg, body.extra_mass_kg, body.extra_inertia_diag)
    for model in (tb, ref):
        _, dof = _slide(model)
        assert model.dof_damping[dof] == pytest.approx(535.0)
    zeta = surface.damping_ratio_for(cfg, body.mass_kg)
    assert zeta == pytest.approx(535.0 / (2 * np.sqrt(1e4 * (4.62 + m_kg))), rel=1e-3)


def _drop_on_reference(extra_kg: float, v_in: float = 0.1) -> tuple[float, float, float]:
    """Undamped probe drop in zero g: (contact duration [s], rebound speed [m/s], peak [N])."""
    cfg = config.load(
        "velocity_profile",
        values={
            "controller.gravity.preset": "zero",
            "surface.damping_Ns_m": 0.0,
            "experiment.start_height_m": 0.001,
        },
    )
    world = ReferenceWorld(cfg, extra_kg, np.zeros(3))
    world.reset(default_start(cfg), np.array([1.0, 0, 0, 0]), np.array([0, 0, -v_in, 0, 0, 0]))
    h = world.model.opt.timestep
    t, force = [], []
    for _ in range(int(0.3 / h)):
        t.append(world.step(h))
        force.append(world.truth().foot_force_W.copy())
    (event,) = detect_contacts(np.array(t), np.array(force))
    return event.duration_s, float(world.truth().vcom_W[2]), float(np.max(force))


@pytest.mark.parametrize("extra_kg", [4.0, 10.0])
def test_reference_probe_contact_time_is_pi_sqrt_m_over_k_for_any_mass(extra_kg: float) -> None:
    """A rigid probe (2 kg + extra) lands on K = 3000 N/m for pi sqrt(m/K) within 5 %, peaks
    at sqrt(m K) v within 5 %, and leaves with m / (m + m_top) of its speed (undamped)."""
    cfg = config.load("velocity_profile")
    K, m_top = cfg.surface.stiffness_N_m, cfg.surface.top_mass_kg
    m = cfg.robot.probe_mass_kg + extra_kg
    duration, v_out, peak = _drop_on_reference(extra_kg)
    assert duration == pytest.approx(np.pi * np.sqrt(m / K), rel=0.05)
    assert peak == pytest.approx(np.sqrt(m * K) * 0.1, rel=0.05)
    assert v_out == pytest.approx(0.1 * m / (m + m_top), rel=0.01)


def test_emulated_probe_contact_time_matches_the_emulated_mass() -> None:
    """velocity_profile on the testbed: emulation and reference both touch for pi sqrt(M/K)
    within 5 % (M the emulated mass) and agree with each other within 5 %."""
    cfg = config.load(
        "velocity_profile", ["experiment.duration_s=0.6", "experiment.start_height_m=0.02"]
    )
    summary = run_experiment(cfg).summary
    expected = np.pi * np.sqrt(emulated_body(cfg).mass_kg / cfg.surface.stiffness_N_m)
    emu = summary.emulation.contact_duration
    ref = summary.reference.contact_duration
    assert emu == pytest.approx(expected, rel=0.05)
    assert ref == pytest.approx(expected, rel=0.05)
    assert emu == pytest.approx(ref, rel=0.05)


def test_robot_pressed_onto_the_table_settles() -> None:
    """ASTRO held 2 mm too low: after 1 s no foot lets go, the top is still and deflected by
    (sum of foot normal forces) / K, and the sensor force holds to 0.05 N over 0.5 s."""
    cfg = with_values(Config(), {"controller.command_latency_s": 0.0})
    rig = SimRig(cfg)
    rig.reset(default_start(cfg) - np.array([0.0, 0.0, cfg.experiment.start_height_m + 0.002]))
    rig.advance(1.0)
    qadr, dof = _slide(rig.model)
    forces, x_top, v_top, f_sensor = [], [], [], []
    for _ in range(500):
        rig.advance(rig.dt)
        forces.append(rig.truth().robot.foot_force_W[:, 2].copy())
        x_top.append(rig.data.qpos[qadr])
        v_top.append(rig.data.qvel[dof])
        f_sensor.append(rig.true_wrench_S()[2])
    fz = np.array(forces)
    assert np.all(fz > 0.05)
    assert np.abs(v_top).max() < 1e-4
    np.testing.assert_allclose(x_top, -fz.sum(axis=1) / cfg.surface.stiffness_N_m, rtol=0.01)
    assert np.ptp(f_sensor) < 0.05


def test_table_top_rests_at_its_height_in_1g() -> None:
    """With nothing on it the top stays at surface.height_m in the testbed's 1 g (< 1 um)."""
    rig = SimRig(Config())
    rig.start()
    rig.advance(0.2)
    qadr, _ = _slide(rig.model)
    assert abs(rig.data.qpos[qadr]) < 1e-6


def test_too_stiff_table_for_its_top_is_refused() -> None:
    """A stiff table on a light top (the foot contact would soften it) fails with the fix."""
    cfg = with_values(Config(), {"surface.stiffness_N_m": 1e6})
    with pytest.raises(ConfigError, match="raise surface.top_mass_kg to >= "):
        mjcf.reference_model(cfg, 0.0, np.zeros(3))

"""Generated MJCF: compiles for every payload/surface, DH kinematics, contact and servo set-up."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from app.config import G_EARTH, Config, with_values
from app.maths.rotations import rot_y
from app.model import mjcf, surface


def _cfg(variant: str) -> Config:
    cfg = Config()
    if variant == "probe":
        cfg = with_values(cfg, {"robot.payload": "probe"})
    elif variant == "tilted":
        cfg = with_values(cfg, {"surface.tilt_deg": 15.0})
    return cfg


def _testbed(cfg: Config) -> mujoco.MjModel:
    return mjcf.testbed_model(cfg)


@pytest.mark.parametrize("variant", ["default", "probe", "tilted"])
def test_models_compile(variant):
    """Testbed and reference models compile with the expected joints (arm or free joint
    first, the table's slide last), actuators (arm servos, one servo per limb joint) and feet."""
    cfg = _cfg(variant)
    n_limb_dofs = 0 if variant == "probe" else 3 * cfg.robot.limbs.count
    tb = _testbed(cfg)
    assert (tb.nv, tb.nu, tb.na) == (7 + n_limb_dofs + 1, 14 + n_limb_dofs, 7)
    ref = mjcf.reference_model(cfg, 1.0, np.full(3, 0.01))
    assert (ref.nv, ref.nu) == (6 + n_limb_dofs + 1, n_limb_dofs)
    for model in (tb, ref):
        assert model.jnt_dofadr[model.joint("table_slide").id] == model.nv - 1
    for model in (tb, ref):
        for i in range(mjcf.n_feet(cfg)):
            assert model.geom(f"foot{i + 1}").contype == 2


def test_timestep_and_gravity():
    """Plant step is 1/(rate*substeps); testbed gravity is 1 g, reference gravity the emulated g."""
    cfg = with_values(Config(), {"controller.gravity.preset": "ryugu"})
    tb = _testbed(cfg)
    ref = mjcf.reference_model(cfg, 0.0, np.zeros(3))
    h = 1.0 / (cfg.loop.rate_hz * cfg.loop.physics_substeps)
    assert tb.opt.timestep == pytest.approx(h) and ref.opt.timestep == pytest.approx(h)
    np.testing.assert_allclose(tb.opt.gravity, [0, 0, -G_EARTH])
    np.testing.assert_allclose(ref.opt.gravity, [0, 0, -1.5e-4])


def _dh_flange(cfg: Config, q: np.ndarray) -> np.ndarray:
    """Independent standard-DH product T = prod Rz(q) Tz(d) Tx(a) Rx(alpha) -> (4, 4)."""
    arm = cfg.arm
    t = np.eye(4)
    t[2, 3] = arm.base_height_m
    for qi, al, a, d in zip(q, np.radians(arm.dh_alpha_deg), arm.dh_a_m, arm.dh_d_m, strict=True):
        ct, st, ca, sa = np.cos(qi), np.sin(qi), np.cos(al), np.sin(al)
        t = t @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0, sa, ca, d],
                [0, 0, 0, 1],
            ]
        )
    return t


def test_flange_site_matches_dh_product():
    """For random joint angles the flange site pose equals the textbook DH product."""
    cfg = with_values(
        Config(),
        {
            "arm.dh_a_m": [0.0, 0.01, 0.0, -0.02, 0.0, 0.0, 0.0],  # exercise a_i too
            "arm.base_height_m": 0.1,
        },
    )
    model = _testbed(cfg)
    data = mujoco.MjData(model)
    lim = np.radians(cfg.arm.joint_limits_deg)
    rng = np.random.default_rng(1)
    site = model.site("flange").id
    for _ in range(20):
        q = rng.uniform(-lim, lim)
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        t = _dh_flange(cfg, q)
        np.testing.assert_allclose(data.site_xpos[site], t[:3, 3], atol=1e-12)
        np.testing.assert_allclose(data.site_xmat[site].reshape(3, 3), t[:3, :3], atol=1e-12)


def test_home_posture_is_qpos0_and_flange_points_down():
    """qpos0 is arm.home_deg and, at home, the flange z axis points straight down."""
    cfg = Config()
    model = _testbed(cfg)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(model.qpos0[:7], np.radians(cfg.arm.home_deg), atol=1e-15)
    z_f = data.site_xmat[model.site("flange").id].reshape(3, 3)[:, 2]
    np.testing.assert_allclose(z_f, [0, 0, -1], atol=1e-12)


def test_contact_solref_is_the_stiff_foot_contact():
    """Feet and table share the foot-contact solref (timeconst in physics steps, dampratio),
    constant impedance and the configured friction mu."""
    cfg = Config()
    model = _testbed(cfg)
    h = mjcf.physics_timestep(cfg)
    expected = [surface.CONTACT_TIMECONST_STEPS * h, surface.CONTACT_DAMPRATIO]
    for name in ("table", "foot1"):
        np.testing.assert_allclose(model.geom(name).solref, expected)
        np.testing.assert_allclose(model.geom(name).solimp, mjcf.CONTACT_SOLIMP)
    assert model.geom("foot1").friction[0] == cfg.surface.friction


def test_tilted_table_top_through_centre():
    """The table top passes through (center, height_m) with normal Ry(tilt) e_z."""
    cfg = _cfg("tilted")
    model = _testbed(cfg)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    g = model.geom("table").id
    rot = data.geom_xmat[g].reshape(3, 3)
    normal = rot_y(np.radians(15.0))[:, 2]
    np.testing.assert_allclose(rot[:, 2], normal, atol=1e-12)
    top = data.geom_xpos[g] + rot @ [0, 0, model.geom_size[g][2]]
    np.testing.assert_allclose(top, [*cfg.surface.center_m, cfg.surface.height_m], atol=1e-12)


def test_arm_and_sensor_never_collide():
    """Every geom of the arm links and the sensor has contype = conaffinity = 0."""
    model = _testbed(Config())
    arm_bodies = {model.body(f"arm_link{i + 1}").id for i in range(7)} | {
        model.body("ft_sensor").id
    }
    for g in range(model.ngeom):
        if model.geom_bodyid[g] in arm_bodies:
            assert model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0


def test_servo_gains_from_inertia_and_bandwidth():
    """kp = J w^2 and kv = 2 zeta J w with J the home mass-matrix diagonal (armature included);
    the servos' bias terms are -kp (position) and -kv (velocity), as MuJoCo's shortcuts set."""
    cfg = Config()
    model = _testbed(cfg)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)  # qpos0 = home
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    inertia = np.diag(full)[:7]
    assert np.all(inertia > np.asarray(cfg.arm.servo.armature_kgm2))
    w = mjcf.servo_natural_frequency(cfg)
    for j in range(7):
        assert model.actuator(f"arm_servo_p{j + 1}").gainprm[0] == pytest.approx(inertia[j] * w**2)
        kv = 2 * cfg.arm.servo.damping_ratio * inertia[j] * w
        assert model.actuator(f"arm_servo_v{j + 1}").gainprm[0] == pytest.approx(kv)
        p, v = model.actuator(f"arm_servo_p{j + 1}"), model.actuator(f"arm_servo_v{j + 1}")
        np.testing.assert_allclose(p.biasprm[:3], [0, -p.gainprm[0], 0])
        np.testing.assert_allclose(v.biasprm[:3], [0, 0, -v.gainprm[0]])


@pytest.mark.parametrize("zeta", [0.5, 1.0, 2.0])
def test_servo_natural_frequency_puts_minus_3db_at_bandwidth(zeta):
    """|H(j 2 pi f_bw)| = 1/sqrt(2) for the designed PI closed loop, for any damping ratio."""
    cfg = with_values(Config(), {"arm.servo.damping_ratio": zeta})
    w = mjcf.servo_natural_frequency(cfg)
    s = 2j * np.pi * cfg.arm.servo.bandwidth_hz
    h = (2 * zeta * w * s + w**2) / (s**2 + 2 * zeta * w * s + w**2)
    assert abs(h) == pytest.approx(1 / np.sqrt(2), rel=1e-12)


def test_gravcomp_on_arm_not_on_payload():
    """Arm links and sensor are gravity-compensated, the payload bodies are not."""
    model = _testbed(Config())

    def gravcomp(name: str) -> float:
        return float(model.body_gravcomp[model.body(name).id])

    for i in range(7):
        assert gravcomp(f"arm_link{i + 1}") == 1
    assert gravcomp("ft_sensor") == 1
    assert gravcomp("astro_base") == 0
    assert gravcomp("limb1_link3") == 0


def test_each_model_is_compiled_once_from_a_spec(monkeypatch):
    """Building the testbed, the console's geometry and the reference world compiles one
    MjSpec each and parses no XML (the servo gains come from the same compiled model)."""
    compiled = []
    real_compile = mujoco.MjSpec.compile

    def counting_compile(spec, *args, **kwargs):
        compiled.append(spec.modelname)
        return real_compile(spec, *args, **kwargs)

    def no_xml(*args, **kwargs):
        raise AssertionError("a model was built from XML text")

    monkeypatch.setattr(mujoco.MjSpec, "compile", counting_compile)
    monkeypatch.setattr(mujoco.MjModel, "from_xml_string", no_xml)
    cfg = Config()
    mjcf.testbed_model(cfg)
    mjcf.geometry_model(cfg)
    mjcf.reference_model(cfg, 1.0, np.full(3, 0.01))
    assert compiled == ["mgemu_testbed", "mgemu_testbed", "mgemu_reference"]


def test_geometry_model_is_the_testbed_without_servos():
    """The console's light model has the testbed's bodies, joints and geoms at the same poses
    and sizes, and no actuators, sensors or keyframes."""
    cfg = Config()
    full, light = _testbed(cfg), mjcf.geometry_model(cfg)
    assert (light.nu, light.nsensor, light.nkey) == (0, 0, 0)
    assert (light.nbody, light.njnt, light.ngeom) == (full.nbody, full.njnt, full.ngeom)
    for key in ("body_pos", "body_quat", "body_parentid", "jnt_qposadr", "qpos0"):
        np.testing.assert_array_equal(getattr(light, key), getattr(full, key), err_msg=key)
    for key in ("geom_pos", "geom_quat", "geom_size", "geom_rgba", "geom_type", "geom_bodyid"):
        np.testing.assert_array_equal(getattr(light, key), getattr(full, key), err_msg=key)

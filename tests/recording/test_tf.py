"""The /tf tree: world -> arm_base -> flange -> sensor -> astro_base from the measured tip."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from app.config import Config, to_yaml
from app.recording import ProcessRecorder, read_log
from tests.recording import synth


def test_tf_chain_puts_the_flange_above_an_upright_tip(tmp_path: Path) -> None:
    """With B upright at p, /tf composes to flange at p + (0, 0, h_S + l_mount) and back to B."""
    rec = synth.cycles(1)[0]
    p = np.array([0.6, -0.1, 0.4])
    rec = dataclasses.replace(rec, p_tip_W=p, quat_W_tip=np.array([1.0, 0.0, 0.0, 0.0]))
    cfg = Config()
    with ProcessRecorder(tmp_path / "tf.mcap", to_yaml(cfg)) as r:
        r.write_cycle(rec)
    tf = read_log(tmp_path / "tf.mcap").series("/tf")
    h, l_m = cfg.sensor.height_m, cfg.robot.mount_length_m
    np.testing.assert_allclose(tf["flange.translation"][0], p + [0, 0, h + l_m], atol=1e-15)
    np.testing.assert_allclose(np.abs(tf["flange.quat_wxyz"][0]), [0, 1, 0, 0])
    np.testing.assert_allclose(tf["sensor.translation"][0], [0, 0, h])
    # flange (pointing down) -> sensor -> astro_base lands back on p
    down = np.diag([1.0, -1.0, -1.0])
    p_back = tf["flange.translation"][0] + down @ (
        tf["sensor.translation"][0] + tf["astro_base.translation"][0]
    )
    np.testing.assert_allclose(p_back, p, atol=1e-15)


def test_tf_chain_composes_to_the_measured_tip_pose(tmp_path: Path) -> None:
    """For a tilted tip, arm_base->flange->sensor->astro_base composes to the measured tip pose."""
    rng = np.random.default_rng(7)
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    rec = dataclasses.replace(synth.cycles(1)[0], p_tip_W=rng.standard_normal(3), quat_W_tip=q)
    data = Config().model_dump(mode="json")
    data["arm"]["base_height_m"] = 0.25
    with ProcessRecorder(tmp_path / "tf.mcap", to_yaml(Config.model_validate(data))) as r:
        r.write_cycle(rec)
    tf = read_log(tmp_path / "tf.mcap").series("/tf")
    p_W, R_W = np.zeros(3), Rotation.identity()
    for frame in ("arm_base", "flange", "sensor", "astro_base"):
        w, x, y, z = tf[f"{frame}.quat_wxyz"][0]
        p_W = p_W + R_W.apply(tf[f"{frame}.translation"][0])
        R_W = R_W * Rotation.from_quat([x, y, z, w])
    # the log stores poses at float32 precision (6e-8 relative): a few roundings of O(1) values
    np.testing.assert_allclose(p_W, rec.p_tip_W, atol=1e-6)
    w, x, y, z = q
    angle = (R_W.inv() * Rotation.from_quat([x, y, z, w])).magnitude()
    assert angle < 1e-6

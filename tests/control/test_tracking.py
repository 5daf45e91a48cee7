"""The controller's tracking stage alone: commanded tip twist and its IK solution."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from app import config
from app.control.tracking import AUTO_LEAD_MAX_S, Tracker, tracking_twist_W
from app.control.virtual_body import VirtualStep
from app.errors import ConfigError
from app.maths.se3 import SE3
from app.model.mount import mount_from_config
from app.model.pa10 import PA10Kinematics

CFG = config.load("astro_landing")
KIN = PA10Kinematics.from_config(CFG.arm)
MOUNT = mount_from_config(CFG)
HOME = np.deg2rad(CFG.arm.home_deg)

small = st.floats(-0.05, 0.05)
vec3 = st.tuples(small, small, small).map(np.array)


def _virtual(T: SE3, twist: np.ndarray, accel: np.ndarray | None = None) -> VirtualStep:
    a = np.zeros(6) if accel is None else accel
    return VirtualStep(T.p, T.quat(), twist, np.zeros(6), a, None)


def test_on_target_the_command_is_the_feed_forward() -> None:
    """With B exactly on the virtual pose the command is v_v + lead a_v, no correction."""
    T = MOUNT.poses(KIN.fk(HOME)).T_W_B
    v = np.array([0.01, 0.0, -0.13, 0.0, 0.02, 0.0])
    a = np.array([0.0, 0.0, 2.0, 0.0, 0.0, 1.0])
    cmd = tracking_twist_W(_virtual(T, v, a), T, 20.0, 0.005)
    np.testing.assert_allclose(cmd, v + 0.005 * a, atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(dp=vec3, dr=vec3, k=st.floats(0.0, 100.0))
def test_offsets_are_pulled_back_proportionally(dp: np.ndarray, dr: np.ndarray, k: float) -> None:
    """A virtual pose offset by (dp, rotation dr in W) commands k (dp, dr) at zero twist."""
    T_W_B = SE3(Rotation.from_rotvec([0.3, -2.0, 0.5]).as_matrix(), [0.6, 0.1, 0.4])
    T_v = SE3(Rotation.from_rotvec(dr).as_matrix() @ T_W_B.R, T_W_B.p + dp)
    cmd = tracking_twist_W(_virtual(T_v, np.zeros(6)), T_W_B, k, 0.01)
    np.testing.assert_allclose(cmd, k * np.concatenate([dp, dr]), atol=1e-12)


def test_tracker_ik_realises_the_commanded_twist() -> None:
    """The joint velocities the tracker returns move B with the commanded twist (J qd)."""
    tracker = Tracker.from_config(CFG, MOUNT.T_F_B)
    q = HOME + np.array([0.1, -0.1, 0.05, 0.2, -0.1, 0.1, 0.0])
    frames = KIN.chain(q)
    T_W_B = MOUNT.poses(frames.T_W_F).T_W_B
    v = np.array([0.0, 0.02, -0.1, 0.05, 0.0, 0.0])
    out = tracker.track(q, frames, _virtual(T_W_B, v), T_W_B)
    np.testing.assert_allclose(out.twist_cmd_W, v, atol=1e-12)  # on target, no acceleration
    J = KIN.jacobian_from_chain(frames, T_W_B.p)
    assert np.linalg.norm(J @ out.ik.qd - out.twist_cmd_W) < 0.02 * np.linalg.norm(v)


@pytest.mark.parametrize(
    ("mode", "expected_s"),
    [("lead", min(CFG.sensor.delay_s + CFG.controller.command_latency_s, AUTO_LEAD_MAX_S)),
     ("'off'", 0.0), ("passivity", 0.0),
     ("predictor", CFG.controller.command_latency_s + CFG.arm.servo.velocity_time_constant_s)],
)  # fmt: skip
def test_only_the_lead_mode_leads(mode: str, expected_s: float) -> None:
    """Lead None: the loop delay (capped) in mode 'lead'; the predictor leads by the arm's
    command-path lag only (latency + drive lag, not the sensor delay it predicts over); no
    lead otherwise ('off' is off)."""
    cfg = config.load("astro_landing", [f"controller.delay_compensation.mode={mode}"])
    assert Tracker.from_config(cfg, MOUNT.T_F_B).lead_s == pytest.approx(expected_s)


def test_off_commands_the_uncompensated_twist() -> None:
    """Mode 'off': the commanded twist is the virtual twist plus the pull onto its pose, with
    no lead on an accelerating virtual body (the uncompensated command)."""
    cfg = config.load("astro_landing", ["controller.delay_compensation.mode='off'"])
    tracker = Tracker.from_config(cfg, MOUNT.T_F_B)
    q = HOME + np.array([0.1, -0.1, 0.05, 0.2, -0.1, 0.1, 0.0])
    frames = KIN.chain(q)
    T_W_B = MOUNT.poses(frames.T_W_F).T_W_B
    v = np.array([0.0, 0.02, -0.1, 0.05, 0.0, 0.0])
    virtual = _virtual(T_W_B, v, np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0]))
    out = tracker.track(q, frames, virtual, T_W_B)
    assert tracker.lead_s == 0.0
    np.testing.assert_allclose(out.twist_cmd_W, v, atol=1e-12)  # on target: v, no 5 m/s^2 lead


def test_a_lead_outside_lead_mode_is_refused() -> None:
    """arm.ik.velocity_lead_s > 0 with another mode is refused, naming the key and the mode."""
    with pytest.raises(ConfigError, match=r"arm\.ik\.velocity_lead_s.*'off'"):
        config.load(
            "astro_landing",
            ["controller.delay_compensation.mode='off'", "arm.ik.velocity_lead_s=0.01"],
        )

"""The emulation controller on synthetic measurements: the stages composed, refusals, safety."""

import numpy as np
import pytest

from app import config
from app.control.admittance import AdmittanceParams
from app.control.emulation import EmulationController
from app.control.wrench import gravity_wrench_S
from app.errors import ControllerError
from app.types.rig import ArmState, DriverHealth, WrenchSample

HEALTHY = DriverHealth.healthy()


@pytest.fixture()
def ctl():
    cfg = config.load("astro_landing")
    c = EmulationController(cfg)
    c.safety.arm(0.0)
    c.safety.start(0.0)
    return c


def _home(cfg):
    return np.deg2rad(cfg.arm.home_deg)


def _arm(q):
    return ArmState(t_s=0.0, q_rad=q, qd_rad_s=np.zeros(7))


def _sample(raw, seq):
    return WrenchSample(t_s=0.0, wrench_S=raw, seq=seq)


def _hanging_raw(ctl, q):
    return gravity_wrench_S(ctl.payload, ctl.poses(q).T_W_S.R)


def test_hanging_payload_compensates_to_zero(ctl):
    """The payload's own weight, as the sensor reads it at home, compensates to zero."""
    q = _home(ctl.cfg)
    ctl.hold(q)
    out = ctl.update(_arm(q), _sample(_hanging_raw(ctl, q), 0), HEALTHY, 0.0)
    np.testing.assert_allclose(out.wrench_comp_B_W, 0.0, atol=1e-9)
    assert out.ok


def test_held_pose_commands_no_motion(ctl):
    """Holding the measured pose with no contact commands (near) zero joint velocity."""
    q = _home(ctl.cfg)
    ctl.hold(q)
    out = ctl.update(_arm(q), _sample(_hanging_raw(ctl, q), 0), HEALTHY, 0.0)
    np.testing.assert_allclose(out.qd_cmd_rad_s, 0.0, atol=1e-9)
    np.testing.assert_allclose(out.T_W_B.p, ctl.poses(q).T_W_B.p, atol=0.0)


def test_upward_contact_force_makes_the_body_rise(ctl):
    """An upward contact wrench under emulation accelerates the virtual body upward, as a
    body of the emulated mass (the predictor's preset: m plus the payload, whose inertia
    eq. (1) supplies itself; the still arm's sensor reads none)."""
    q = _home(ctl.cfg)
    ctl.hold(q)
    ctl.emulate()
    raw = _hanging_raw(ctl, q)
    # A contact force pushing the payload up reads as +z in W at the tool side.
    R_W_S = ctl.poses(q).T_W_S.R
    raw = raw + np.concatenate([R_W_S.T @ np.array([0.0, 0.0, 10.0]), np.zeros(3)])
    for i in range(10):
        out = ctl.update(_arm(q), _sample(raw, i), HEALTHY, 0.0)
    assert out.v_W[2] > 0.0
    assert ctl.cfg.controller.delay_compensation.mode == "predictor"
    expected = 10.0 / (ctl.params.m[2] + ctl.payload.mass_kg) * 10 * ctl.dt
    assert out.v_W[2] == pytest.approx(expected, rel=0.05)
    assert set(out.extra) == {"passivity_net_J", "model_energy_J", "pc_beta_1_s"}


def test_nan_wrench_faults_and_zeroes_the_command(ctl):
    """A NaN in the wrench stops the arm with a reason; nothing NaN reaches the arm."""
    q = _home(ctl.cfg)
    ctl.hold(q)
    ctl.emulate()
    raw = _hanging_raw(ctl, q)
    raw[2] = np.nan
    out = ctl.update(_arm(q), _sample(raw, 0), HEALTHY, 0.0)
    assert not out.ok
    assert ctl.safety.state.name == "FAULT"
    assert "NaN" in ctl.safety.reason
    np.testing.assert_array_equal(out.qd_cmd_rad_s, np.zeros(7))
    assert out.passivity is None and out.extra == {}


def test_no_sample_yet_faults(ctl):
    """Before the sensor delivered anything (wrench None) the cycle faults: no wrench, no motion."""
    q = _home(ctl.cfg)
    ctl.hold(q)
    out = ctl.update(_arm(q), None, HEALTHY, 0.0)
    assert not out.ok and ctl.safety.state.name == "FAULT"
    np.testing.assert_array_equal(out.qd_cmd_rad_s, np.zeros(7))


def test_stale_sensor_faults(ctl):
    """The same sequence number for more than stale_cycles cycles is a fault."""
    q = _home(ctl.cfg)
    ctl.hold(q)
    raw = _hanging_raw(ctl, q)
    for _ in range(ctl.cfg.safety.stale_cycles + 2):
        out = ctl.update(_arm(q), _sample(raw, 7), HEALTHY, 0.0)
    assert ctl.safety.state.name == "FAULT"
    assert "sample" in ctl.safety.reason
    np.testing.assert_array_equal(out.qd_cmd_rad_s, np.zeros(7))


def test_driver_health_reaches_the_safety_gate(ctl):
    """An unacknowledged arm command reported by the drivers faults the cycle."""
    q = _home(ctl.cfg)
    ctl.hold(q)
    sick = DriverHealth(ft_lost_fraction=0.0, arm_command_acked=False)
    out = ctl.update(_arm(q), _sample(_hanging_raw(ctl, q), 0), sick, 0.0)
    assert not out.ok and ctl.safety.state.name == "FAULT"


def test_status_fault_between_cycles_faults(ctl):
    """An F/T status fault the driver saw since the last cycle faults, though the latest
    sample's own status word is healthy."""
    q = _home(ctl.cfg)
    ctl.hold(q)
    seen = DriverHealth(ft_status=0x20)
    out = ctl.update(_arm(q), _sample(_hanging_raw(ctl, q), 0), seen, 0.0)
    assert not out.ok and ctl.safety.state.name == "FAULT"
    np.testing.assert_array_equal(out.qd_cmd_rad_s, np.zeros(7))


def test_arm_link_fault_faults_by_its_name(ctl):
    """An arm-link fault reported in the health faults the supervisor with that reason."""
    q = _home(ctl.cfg)
    ctl.hold(q)
    broken = DriverHealth(arm_link_fault="arm session lost")
    out = ctl.update(_arm(q), _sample(_hanging_raw(ctl, q), 0), broken, 0.0)
    assert not out.ok and ctl.safety.state.name == "FAULT"
    assert "arm session lost" in ctl.safety.reason


def test_unstable_explicit_parameters_are_refused():
    """Live parameters eq. (3) cannot integrate are refused and leave the old ones."""
    cfg = config.load(
        "astro_landing",
        ["controller.discretization=explicit", "controller.C=[0.1,0.1,0.1,0.01,0.01,0.01]"],
    )
    c = EmulationController(cfg)
    before = c.admittance.params
    bad = AdmittanceParams(m=before.m, K=before.K, C=np.zeros(6))
    with pytest.raises(ControllerError, match="exact"):
        c.set_params(bad)
    assert c.admittance.params == before
    assert c.params == before


def test_parameter_change_is_ramped(ctl):
    """A new K reaches the admittance gradually over ramp_time_s, never as a step."""
    q = _home(ctl.cfg)
    ctl.hold(q)
    ctl.emulate()
    raw = _hanging_raw(ctl, q)
    target = AdmittanceParams(m=ctl.params.m, K=np.full(6, 100.0), C=ctl.params.C)
    ctl.set_params(target)
    assert ctl.params == target  # what the session reports: the target, at once
    n = int(round(ctl.cfg.controller.ramp_time_s / ctl.dt))
    seen = []
    for i in range(n):
        ctl.update(_arm(q), _sample(raw, i), HEALTHY, 0.0)
        seen.append(float(ctl.admittance.params.K[2]))
    assert seen[0] < 5.0
    assert 40.0 < seen[n // 2] < 60.0
    assert seen[-1] == pytest.approx(100.0)
    assert np.all(np.diff(seen) >= 0.0)


def _tip_acceleration_after_jittered_arm(ctl, arm_clock: bool) -> np.ndarray:
    """B's smoothed acceleration (the force predictor's) after 60 cycles of an arm turning
    joint 2 at a steady 0.05 rad/s, sampled on its own 2 ms servo clock and received with
    up to +-0.5 ms of network jitter (each sample read by two 1 ms cycles); arm_clock: the
    driver gives the servo's time too (``t_sample_s``), else only the receive time."""
    q0, qd = _home(ctl.cfg), np.zeros(7)
    qd[1] = 0.05
    rng = np.random.default_rng(5)
    raw = _hanging_raw(ctl, q0)
    arm = None
    for k in range(60):
        if k % 2 == 0:
            t_arm = k * 1e-3
            t_rx = t_arm + 1e-3 + rng.uniform(-5e-4, 5e-4)
            arm = ArmState(
                t_s=t_rx, q_rad=q0 + qd * t_arm, qd_rad_s=qd, seq=k // 2 + 1,
                t_sample_s=t_arm if arm_clock else None,
            )  # fmt: skip
        ctl.update(arm, _sample(raw, k), HEALTHY, k * 1e-3)
    assert ctl.tip_estimator is not None
    return ctl.tip_estimator.qdd_rad_s2.copy()


def test_tip_acceleration_is_timed_by_the_arm_clock(ctl):
    """The predictor's tip acceleration differences the angles over the arm's own sample
    times: on a steady joint rate it is B's centripetal acceleration (qd^2 r, about
    1e-3 m/s^2); timed by the receive stamps, +-0.5 ms of jitter reads metres per second
    squared (25 um of apparent position error over a 10 ms window), which the predictor
    would multiply by the payload's 4.6 kg."""
    assert np.abs(_tip_acceleration_after_jittered_arm(ctl, True)).max() < 5e-3
    cfg = ctl.cfg
    jittered = EmulationController(cfg)
    assert np.abs(_tip_acceleration_after_jittered_arm(jittered, False)).max() > 0.1

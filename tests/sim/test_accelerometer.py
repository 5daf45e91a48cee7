"""The accelerometer at B, sampled with the wrench (``sensor.accelerometer``): what it reads
at rest and while the arm launches the robot, against the simulator's own B velocity; the
hardware rig, which has none, refuses it."""

from __future__ import annotations

import numpy as np
import pytest

from app import config
from app.engine.session import Session
from app.errors import ConfigError
from app.hardware.rig import HardwareRig

EXACT = (
    "sensor.accelerometer.enabled=true",
    "sensor.accelerometer.noise_std_m_s2=0",
    "sensor.accelerometer.resolution_m_s2=1e-9",
    "loop.pacing=free",
)


def _session(*overrides: str) -> Session:
    s = Session(config.load("astro_landing", [*EXACT, *overrides]), truth_every_cycle=True)
    s.start()
    return s


def test_at_rest_it_reads_gravity_upwards_in_S() -> None:
    """Still, the reading is -g: 9.81 m/s^2 up in W once turned by the measured R_W_S."""
    s = _session()
    s.step()
    ws = s.rig.sensor.read()
    assert ws is not None and ws.accel_S is not None
    R_W_S = s.controller.poses(s.rig.arm.read().q_rad).T_W_S.R
    np.testing.assert_allclose(R_W_S @ ws.accel_S, [0.0, 0.0, 9.80665], atol=2e-3)


def test_each_sample_is_the_mean_acceleration_of_its_cycle_delayed_like_the_wrench() -> None:
    """Through the launch ramp (B accelerates to the landing velocity) and into free flight:
    the sample of cycle k, turned to W plus g, is B's velocity change over cycle k - D
    divided by dt (D: the wrench's delay), from the ground truth's own B velocity."""
    s = _session()
    cfg = s.cfg
    dt, D = cfg.loop.dt, int(round(cfg.sensor.delay_s / cfg.loop.dt))
    v_B, a_read = [], []
    while s.t_s < 0.3:
        rec = s.step()
        assert rec.truth is not None
        v_B.append(rec.truth.twist_B_W[:3].copy())
        ws = s.rig.sensor.read()
        assert ws is not None and ws.accel_S is not None
        R_W_S = s.rig.data.site_xmat[s.rig.model.site("ft_site").id].reshape(3, 3)
        a_read.append(R_W_S @ ws.accel_S + np.array([0.0, 0.0, -9.80665]))
    v, a = np.array(v_B), np.array(a_read)
    want = (v[1:-D] - v[: -D - 1]) / dt  # cycle k's mean acceleration ...
    got = a[1 + D :]  # ... read D cycles later
    assert np.max(np.abs(np.linalg.norm(want, axis=1))) > 0.05  # the ramp accelerates B
    np.testing.assert_allclose(got, want, atol=2e-3)


def test_the_hardware_rig_refuses_an_accelerometer() -> None:
    """The Net F/T driver reads no accelerometer: the config is refused, naming its path."""
    cfg = config.load("astro_landing", ["sensor.accelerometer.enabled=true"])
    with pytest.raises(ConfigError, match=r"sensor\.accelerometer\.enabled"):
        HardwareRig.from_config(cfg)

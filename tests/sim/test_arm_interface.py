"""The simulated arm's servo interface: encoders and the command path against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.config import Config, with_values
from app.errors import ConfigError
from app.sim.arm_interface import ArmInterface, EncoderModel, ServoCommandPath

DT = 1e-3


def _encoders(**values: float | bool) -> EncoderModel:
    cfg = with_values(Config(), {f"arm.encoders.{k}": v for k, v in values.items()})
    return EncoderModel(cfg.arm.encoders, DT)


def test_angles_are_quantized_to_the_nearest_count() -> None:
    """Reported angles are round(q / r) r, within r / 2 of the truth."""
    enc = _encoders(resolution_rad=1e-3, velocity_noise_rad_s=0.0)
    q = np.array([0.0, 0.0004, 0.0006, -0.0014, 1.23456, -2.0, 3.0])
    enc.reset(q)
    enc.sample(q, np.zeros(7))
    np.testing.assert_allclose(enc.q_rad, np.rint(q / 1e-3) * 1e-3, atol=1e-15)
    assert np.abs(enc.q_rad - q).max() <= 0.5e-3 + 1e-15


def test_velocity_is_the_filtered_difference() -> None:
    """From rest, a constant velocity reads v (1 - (1 - alpha)^k) after k cycles (no
    quantization, no noise): the first-order filter's step response on the difference."""
    enc = _encoders(resolution_rad=0.0, velocity_noise_rad_s=0.0, velocity_filter_hz=50.0)
    alpha = 1.0 - math.exp(-2.0 * math.pi * 50.0 * DT)
    v = np.linspace(-0.3, 0.3, 7)
    enc.reset(np.zeros(7))
    for k in range(1, 30):
        enc.sample(v * k * DT, v)
        np.testing.assert_allclose(enc.qd_rad_s, v * (1.0 - (1.0 - alpha) ** k), atol=1e-12)


def test_quantized_velocity_is_unbiased() -> None:
    """With one count of 6e-6 rad a constant 0.013 rad/s averages to the truth (the
    quantization error of the difference telescopes)."""
    enc = _encoders(velocity_noise_rad_s=0.0)
    v = np.full(7, 0.013)
    enc.reset(np.zeros(7))
    readings = []
    for k in range(1, 3001):
        enc.sample(v * k * DT + 0.1, v)
        if k > 100:
            readings.append(enc.qd_rad_s.copy())
    assert np.mean(readings) == pytest.approx(0.013, rel=2e-3)


def test_velocity_noise_has_the_configured_sigma_and_seed() -> None:
    """At rest the reading is the noise: sigma as configured, the same stream per seed."""

    def run(seed: int) -> np.ndarray:
        enc = _encoders(velocity_noise_rad_s=1e-3, seed=seed)
        enc.reset(np.zeros(7))
        out = np.zeros((4000, 7))
        for k in range(4000):
            enc.sample(np.zeros(7), np.zeros(7))
            out[k] = enc.qd_rad_s
        return out

    a = run(3)
    assert a.std() == pytest.approx(1e-3, rel=0.03)
    np.testing.assert_array_equal(a, run(3))
    assert not np.array_equal(a, run(4))


def test_disabled_encoders_report_the_truth() -> None:
    """enabled: false passes the plant's angles and velocities through exactly."""
    enc = _encoders(enabled=False)
    q, qd = np.linspace(0.1, 0.7, 7), np.linspace(-1.0, 1.0, 7)
    enc.reset(q)
    enc.sample(q, qd)
    np.testing.assert_array_equal(enc.q_rad, q)
    np.testing.assert_array_equal(enc.qd_rad_s, qd)


def test_command_path_latency_then_first_order_lag() -> None:
    """A step command reaches the servo n cycles later, then rises as 1 - exp(-k dt / tau)."""
    tau, n = 0.004, 2
    path = ServoCommandPath(n, tau, DT)
    u = np.full(7, 0.5)
    out = [path.step(u).copy()[0] for _ in range(20)]
    g = 1.0 - math.exp(-DT / tau)
    expected = [0.0] * n + [0.5 * (1.0 - (1.0 - g) ** (k + 1)) for k in range(20 - n)]
    np.testing.assert_allclose(out, expected, atol=1e-15)
    path.clear()
    np.testing.assert_array_equal(path.step(np.zeros(7)), 0.0)


def test_interface_from_config() -> None:
    """The interface takes its latency from controller.command_latency_s and its lag from
    arm.servo.velocity_time_constant_s."""
    cfg = with_values(
        Config(),
        {"controller.command_latency_s": 0.003, "arm.servo.velocity_time_constant_s": 0.0},
    )
    iface = ArmInterface(cfg, cfg.loop.dt)
    assert iface.command_path.latency_cycles == 3
    assert iface.command_path.gain == 1.0


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("arm.encoders.resolution_rad", -1e-6, ">= 0"),
        ("arm.encoders.velocity_filter_hz", 0.0, ">= 1"),
        ("arm.encoders.velocity_noise_rad_s", float("nan"), "arm.encoders.velocity_noise_rad_s"),
        ("arm.servo.velocity_time_constant_s", 0.5, "<= 0.1"),
    ],
)
def test_bad_values_name_their_path_and_range(key: str, value: float, message: str) -> None:
    """A value outside its range is refused with its YAML path and the allowed range."""
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as err:
        with_values(Config(), {key: value})
    assert message in str(err.value)

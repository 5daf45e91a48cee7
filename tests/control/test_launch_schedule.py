"""The launch of a moving start (app.control.schedule): the cosine ramp, then the coast at
the landing velocity; the start drop is the distance the prescribed twist covers."""

from __future__ import annotations

import numpy as np
import pytest

from app.config import Config, with_values
from app.control.schedule import Schedule

CFG = with_values(Config(), {"experiment.landing_velocity_m_s": 0.1, "experiment.settle_s": 0.3})


@pytest.mark.parametrize("coast_s", [0.0, 0.25, 1.0])
def test_the_launch_drop_is_the_prescribed_travel(coast_s: float):
    """The prescribed twist integrated over the launch (midpoints of 1 ms cycles) gives
    launch_drop_m (to 1 um), so B reaches the start pose at t = 0; the coast adds
    v0 * coast_s. (The session samples each cycle's start: v0 dt / 2 less, 50 um here.)"""
    sch = Schedule.from_config(with_values(CFG, {"experiment.launch_coast_s": coast_s}))
    dt = 1e-3
    t = np.arange(int(round(sch.launch_s / dt))) * dt - sch.launch_s
    travel = sum(sch.launch_twist(float(x) + dt / 2)[:3] for x in t) * dt
    np.testing.assert_allclose(travel, sch.launch_drop_m, atol=1e-6)
    assert sch.launch_drop_m[2] == pytest.approx(-0.1 * (0.2 + coast_s))
    assert sch.t_begin == pytest.approx(-(0.3 + 0.4 + coast_s))


def test_the_coast_holds_the_landing_velocity_and_the_phases_follow():
    """After the 0.4 s ramp the twist is v0 through the coast; settle, launch and emulate
    split at -(0.4 + coast) and 0; the tare window ends where the launch starts."""
    sch = Schedule.from_config(with_values(CFG, {"experiment.launch_coast_s": 0.25}))
    assert sch.phase(-0.651) == "settle" and sch.phase(-0.649) == "launch"
    assert sch.phase(-1e-9) == "launch" and sch.phase(0.0) == "emulate"
    assert sch.in_tare_window(-0.66) and not sch.in_tare_window(-0.64)
    for t in (-0.25, -0.1, -0.001):
        np.testing.assert_allclose(sch.launch_twist(t), [0, 0, -0.1, 0, 0, 0])
    mid = sch.launch_twist(-0.65 + 0.2)  # half-way up the cosine ramp
    assert mid[2] == pytest.approx(-0.05)


def test_a_still_start_has_no_launch():
    """No landing velocity: neither ramp nor coast."""
    sch = Schedule.from_config(with_values(Config(), {"experiment.launch_coast_s": 0.25}))
    assert sch.launch_s == 0.0 and not sch.launch_drop_m.any()

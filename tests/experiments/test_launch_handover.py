"""A moving start hands the testbed's payload to eq. (1) moving as the virtual body does:
the launch coasts at the landing velocity (experiment.launch_coast_s) until the arm's
tracking transient has decayed, so the emulated body's centre of mass flies at the commanded
velocity, like the free-floating reference world's (app.control.schedule)."""

from __future__ import annotations

import numpy as np
import pytest

from app import config
from app.experiments.plans import plan_from_data
from app.experiments.preview import plan_config, predict_emulation

CFG = config.load(values={"sensor.noise_std": [0.0] * 6})  # the sensor's noise aside
FLIGHT = {
    "name": "flight",
    "asteroid": "zero",
    "horizon_s": 0.4,
    "approach": {"velocity_m_s": [0.0, 0.0, -0.03], "clearance_m": 0.05},
}


def _com_velocity_error_m_s(coast_s: float) -> np.ndarray:
    """Emulated CoM velocity minus the commanded one over 0.1-0.4 s of free flight [m/s]."""
    plan = plan_from_data(FLIGHT, CFG)
    cfg = config.with_values(plan_config(plan, CFG), {"experiment.launch_coast_s": coast_s})
    run = predict_emulation(plan, cfg)
    keep = run.t_s >= 0.1
    return run.vcom_W[keep] - np.array([0.0, 0.0, -0.03])


@pytest.mark.slow
def test_the_coast_hands_over_the_commanded_velocity():
    """With the default 0.25 s coast the emulated CoM flies within 0.03 mm/s of the
    commanded 30 mm/s (0.007 mm/s on average along z); handed over at the ramp's end (no
    coast) the arm's catch-up, 0.23 mm/s at the handover, was momentum eq. (1) took in: 0.07
    mm/s too fast on average (0.12 mm/s in Eros's gravity, ~5 ms early over the soft
    landing)."""
    err = _com_velocity_error_m_s(CFG.experiment.launch_coast_s)
    assert np.abs(err).max() < 3e-5 and abs(err[:, 2].mean()) < 1e-5
    no_coast = _com_velocity_error_m_s(0.0)
    assert no_coast[:, 2].mean() < -4e-5

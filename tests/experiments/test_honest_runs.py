"""A faulted run says so: `mgemu run` exits 3, the summary lists the faults and is not
valid, and the emulation's metrics stop at the first fault."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.cli import EXIT_FAULTED, main
from app.config import load
from app.experiments.runner import run_experiment

pytestmark = pytest.mark.slow


def test_tilted_landing_faults_exits_3_and_stops_its_metrics_at_the_fault(
    capsys: pytest.CaptureFixture,
) -> None:
    """ASTRO on a 10 deg table tips over after its first impact and trips the sensor's
    torque range: exit status 3, the fault with its time and reason, valid false, the first
    impact (before the fault) measured, and no emulated contact counted after the fault
    (the braked robot resting on the table)."""
    code = main(["run", "astro_landing", "--json", "--no-log", "--set", "surface.tilt_deg=10"])
    assert code == EXIT_FAULTED == 3
    out = json.loads(capsys.readouterr().out)
    faults = out["safety"]["faults"]
    assert out["safety"]["final_state"] == "FAULT"
    assert faults and "N m" in faults[0]["reason"] and 3.5 < faults[0]["t_s"] < 4.5
    assert out["valid"] is False and "safety fault" in out["invalid"][0]
    emu = out["emulation"]
    assert emu["contact"] is True and emu["ended"] is True
    assert emu["impact_time"] + emu["contact_duration"] < faults[0]["t_s"]
    cfg = load("astro_landing", ["surface.tilt_deg=10"], values={"loop.pacing": "free"})
    h = run_experiment(cfg).history
    n = min(len(h.truth), len(h.reference))
    t = np.asarray(h.t_s)[-n:]
    touching = np.array([np.linalg.norm(b.foot_force_W, axis=1).max() > 0.05 for b in h.truth])
    assert touching[-n:][t > faults[0]["t_s"]].mean() > 0.5  # it rests on the table after
    pairs = zip(h.truth[-n:], h.reference[-n:], strict=True)
    dp = np.linalg.norm([a.p_B_W - b.p_B_W for a, b in pairs], axis=1)
    assert dp.max() > 0.05  # the whole run: the braked robot stays, the reference flies on
    assert out["fidelity"]["position_error_max_m"] == pytest.approx(
        dp[t <= faults[0]["t_s"]].max(), rel=1e-6
    )  # the fidelity stops at the fault


def test_a_clean_run_is_valid_and_exits_0(capsys: pytest.CaptureFixture) -> None:
    """The flat landing ends STOPPED without faults, valid, exit status 0; the text
    summary says so."""
    assert main(["run", "astro_landing", "--no-log", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "STOPPED (no faults)" in text
    assert "valid                           yes" in text

"""``experiment.reference: false`` lifts the reference world's least mass (no reference
world is built), not the loop's mass bound: exit codes and messages of ``mgemu run``."""

from __future__ import annotations

import pytest

from app import config
from app.cli import main
from app.control.emulation import EmulationController
from app.control.mass_stability import mass_bound
from app.engine.session import Session
from app.model.emulated import reference_mass_floor_kg

LIGHT = "controller.m=[1.5,1.5,1.5,0.5,0.5,0.5]"
"""Below the reference world's least mass (1.77 kg on astro_landing), above the bound."""
UNSTABLE = "controller.m=[0.6,0.6,0.6,0.5,0.5,0.5]"
"""Below the mass bound (0.76 kg on astro_landing with inertial compensation and the
predictor's same-instant pairing)."""
INERTIAL = "controller.compensation.inertial=true"
OFF = "experiment.reference=false"
LEAD = "controller.delay_compensation.mode=lead"
"""The preset's predictor refuses a body lighter than 2 x the robot's in contact (the
contact bound): the light body runs in ``lead`` mode (free-flight bound 0.48 kg)."""


def _run(capsys: pytest.CaptureFixture[str], *sets: str) -> tuple[int, str]:
    args = ["run", "astro_landing", "--no-log", "--quiet", "--set", "experiment.duration_s=0.05"]
    for s in sets:
        args += ["--set", s]
    rc = main(args)
    return rc, capsys.readouterr().err


def test_the_masses_sit_between_the_bound_and_the_floor() -> None:
    """The two masses used here bracket the bound and the floor as their names say (so the
    tests below test what they claim)."""
    cfg = config.load("astro_landing", [INERTIAL, LIGHT])
    bound = mass_bound(cfg, EmulationController.payload_model(cfg).mass_kg).mass_kg
    assert 0.6 < bound < 1.5 < reference_mass_floor_kg(cfg)
    lead = config.load("astro_landing", [INERTIAL, LIGHT, LEAD])
    bound_lead = mass_bound(lead, EmulationController.payload_model(lead).mass_kg)
    assert bound_lead.mass_kg < 1.5 and bound_lead.contact_mass_kg == 0.0


def test_with_the_reference_a_light_body_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    """With the reference world on, m below its least mass exits 2 naming controller.m[2],
    the least mass and the switch that lifts it."""
    rc, err = _run(capsys, INERTIAL, LIGHT)
    assert rc == 2
    assert "controller.m[2] = 1.5 kg: the reference world cannot represent" in err
    assert "m >= 1.77 kg (or set experiment.reference: false)" in err


def test_without_the_reference_a_light_body_runs(capsys: pytest.CaptureFixture[str]) -> None:
    """With the reference world off, the same m runs (exit 0) and the session has no
    reference world; its emulated body has the mass asked for."""
    rc, err = _run(capsys, INERTIAL, LIGHT, OFF, LEAD)
    assert rc == 0, err
    session = Session(config.load("astro_landing", [INERTIAL, LIGHT, OFF, LEAD]))
    try:
        assert session.reference is None
        assert session.body.mass_kg == pytest.approx(1.5)
    finally:
        session.rig.close()


def test_without_the_reference_the_mass_bound_still_refuses(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """With the reference world off, m below the loop's mass bound still exits 2 with the
    bound's message naming controller.m[0], and nothing about the reference world."""
    rc, err = _run(capsys, INERTIAL, UNSTABLE, OFF)
    assert rc == 2
    assert "controller.m[0] = 0.6 kg is unstable: the loop needs m >" in err
    assert "reference world" not in err


def test_without_the_reference_the_contact_bound_refuses_with_the_predictor(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """With the preset's predictor the same light body, stable in free flight, is refused
    by the contact bound (exit 2): the message names controller.m[0] and the 2 x payload
    mass it needs."""
    rc, err = _run(capsys, INERTIAL, LIGHT, OFF)
    assert rc == 2
    assert "controller.m[0] = 1.5 kg is too light to emulate in contact" in err
    assert "m >= 9.24 kg (2 x the payload's 4.62 kg)" in err

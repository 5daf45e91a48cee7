"""A run is valid only when nothing faulted and its headline metric applies."""

from __future__ import annotations

import math

from app.analysis.validity import invalid_reasons
from app.types.results import (
    DampedResponse,
    ImpactMetrics,
    PulseResponse,
    SafetyFault,
    SafetyReport,
    WorldMetrics,
)

OK = SafetyReport("STOPPED", ())


def _hit(e: float = 0.55, ended: bool = True) -> WorldMetrics:
    return WorldMetrics.of_impact(
        ImpactMetrics(0.13, 0.13 * e, e, 32.0, 0.14, 3.2, 2.0, 2.0, ended)
    )


def test_a_clean_landing_is_valid() -> None:
    """No fault, both worlds touched, the contacts ended, restitution finite: no reason."""
    assert invalid_reasons(OK, _hit(), _hit(), None) == ()


def test_a_fault_makes_the_run_invalid_and_names_time_and_reason() -> None:
    """The first fault's time and reason, and how many followed, are the first reason."""
    faults = (SafetyFault(3.865, "Ty = -2.3 N m beyond 90%"), SafetyFault(3.868, "status"))
    why = invalid_reasons(SafetyReport("FAULT", faults), _hit(), _hit(), None)
    assert len(why) == 1
    assert "3.865 s" in why[0] and "Ty = -2.3 N m" in why[0] and "+1 further fault" in why[0]


def test_metrics_that_do_not_apply_are_named() -> None:
    """Nothing touched, a contact still going at the end, a NaN restitution: each world
    says which."""
    why = invalid_reasons(OK, WorldMetrics.no_contact(), _hit(ended=False), None)
    assert why == (
        "emulation: nothing touched the surface",
        "reference: still in contact at the end, the rebound is not measured",
    )
    why = invalid_reasons(OK, _hit(math.nan), WorldMetrics.not_run(), None)
    assert why == ("emulation: restitution does not apply (no approach toward the surface)",)


def test_a_pulse_experiment_is_judged_on_its_response_fit() -> None:
    """With a pulse, no contact is expected; a missing damping-ratio fit is the reason."""
    none = WorldMetrics.no_contact()
    fitted = PulseResponse("z", DampedResponse(0.1, 1.0), DampedResponse(0.11, 1.01))
    assert invalid_reasons(OK, none, none, fitted) == ()
    unfit = PulseResponse("z", DampedResponse(0.1, 1.0), DampedResponse(None, None))
    assert invalid_reasons(OK, none, none, unfit) == (
        "free response along z: no damping ratio could be fitted",
    )

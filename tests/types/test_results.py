"""The typed results: JSON shapes at the edge, None where a metric does not apply."""

from __future__ import annotations

import json
import math
import pickle

import numpy as np
import pytest

from app.types.results import (
    DampedResponse,
    Fidelity,
    ImpactMetrics,
    PulseResponse,
    RunSummary,
    SafetyFault,
    SafetyReport,
    WorldMetrics,
    to_builtins,
)

HEADLINE = [
    "approach_velocity",
    "rebound_velocity",
    "restitution",
    "peak_force",
    "contact_duration",
    "impact_time",
]

OK = (SafetyReport("STOPPED", ()), True, ())
"""safety, valid, invalid of a run that went well."""


def _impact(restitution: float = 0.8) -> ImpactMetrics:
    return ImpactMetrics(0.1, 0.08, restitution, 19.0, 0.2, 1.5, 2.2, 2.1, True)


def test_world_metrics_have_three_json_shapes() -> None:
    """A world that did not run has the six headline keys, all null; one that ran without
    touching adds contact: false; one that touched has every metric and contact: true."""
    assert to_builtins(WorldMetrics.not_run()) == dict.fromkeys(HEADLINE)
    assert to_builtins(WorldMetrics.no_contact()) == dict.fromkeys(HEADLINE) | {"contact": False}
    hit = to_builtins(WorldMetrics.of_impact(_impact()))
    assert list(hit) == [*HEADLINE, "impulse_Ns", "momentum_change_Ns", "ended", "contact"]
    assert hit["restitution"] == 0.8 and hit["ended"] is True and hit["contact"] is True


def test_nan_stays_nan_in_the_json() -> None:
    """A restitution that cannot be computed (approach <= 0) stays NaN, as it always printed."""
    text = json.dumps(to_builtins(WorldMetrics.of_impact(_impact(math.nan))))
    assert '"restitution": NaN' in text


def test_summary_json_leaves_out_a_missing_response_but_keeps_a_null_fidelity() -> None:
    """fidelity is null when it could not be computed; response is absent when the
    experiment has no pulse, and nested when it has one."""
    s = RunSummary("x", WorldMetrics.not_run(), WorldMetrics.not_run(), 12.0, None, *OK)
    assert list(to_builtins(s)) == [
        "experiment",
        "emulation",
        "reference",
        "emulated_mass_kg",
        "fidelity",
        "safety",
        "valid",
        "invalid",
    ]
    assert to_builtins(s)["fidelity"] is None
    resp = PulseResponse("z", DampedResponse(0.04, 1.7), DampedResponse(None, None))
    with_resp = to_builtins(RunSummary("x", s.emulation, s.reference, 12.0, None, *OK, resp))
    assert with_resp["response"] == {
        "axis": "z",
        "closed_form": {"damping_ratio": 0.04, "period_s": 1.7},
        "emulation": {"damping_ratio": None, "period_s": None},
    }


def test_results_cross_processes_and_numpy_scalars_convert() -> None:
    """A summary survives pickling (sweep workers return it) and numpy scalars in a
    result become plain JSON numbers."""
    f = Fidelity(0.1, 0.2, 0.3, 0.4, 0.0, 0.0, 0.0, (np.float64(-1e-3),), (1, 1))
    s = RunSummary("x", WorldMetrics.of_impact(_impact()), WorldMetrics.no_contact(), 2.0, f, *OK)
    assert pickle.loads(pickle.dumps(s)) == s
    out = json.loads(json.dumps(to_builtins(s)))
    assert out["fidelity"]["energy_error_J"] == [-1e-3]
    assert out["fidelity"]["n_impacts"] == [1, 1]


def test_summary_carries_the_safety_report_and_validity() -> None:
    """A faulted run's summary lists its faults with their times, says it is not valid
    and why, in the JSON as in the struct."""
    faults = (SafetyFault(3.865, "Ty beyond range"), SafetyFault(3.868, "sensor status"))
    safety = SafetyReport("FAULT", faults)
    assert safety.faulted and safety.first_fault_s == 3.865
    assert not SafetyReport("STOPPED", ()).faulted
    s = RunSummary(
        "x",
        WorldMetrics.no_contact(),
        WorldMetrics.no_contact(),
        2.0,
        None,
        safety,
        False,
        ("safety fault at 3.865 s",),
    )
    out = json.loads(json.dumps(to_builtins(s)))
    assert out["safety"] == {
        "final_state": "FAULT",
        "faults": [
            {"t_s": 3.865, "reason": "Ty beyond range"},
            {"t_s": 3.868, "reason": "sensor status"},
        ],
    }
    assert out["valid"] is False and out["invalid"] == ["safety fault at 3.865 s"]


def test_results_are_frozen() -> None:
    """A result cannot be changed after it was made (it is shared between readers)."""
    m = _impact()
    with pytest.raises(AttributeError):
        m.restitution = 1.0  # type: ignore[misc]

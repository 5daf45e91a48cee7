"""Whether a run's summary can be trusted, and why not: one sentence per reason.

A run is valid when nothing faulted and its headline metric applies: the response fit of
an experiment with an external pulse, the first impact's restitution otherwise. Pure
function of the typed results (no config, no I/O).
"""

from __future__ import annotations

import math

from app.types.results import PulseResponse, SafetyReport, WorldMetrics


def _fault_reasons(safety: SafetyReport) -> list[str]:
    if not safety.faults:
        return []
    first = safety.faults[0]
    more = len(safety.faults) - 1
    tail = f" (+{more} further fault{'s' if more > 1 else ''})" if more else ""
    return [
        f"safety fault at {first.t_s:.3f} s: {first.reason}{tail}; the emulation's metrics "
        "stop there"
    ]


def _impact_reasons(world: str, m: WorldMetrics) -> list[str]:
    if m.contact is None:
        return [f"{world}: did not run"] if world == "emulation" else []
    if not m.contact:
        return [f"{world}: nothing touched the surface"]
    out = []
    if m.ended is False:
        out.append(f"{world}: still in contact at the end, the rebound is not measured")
    if m.restitution is None or not math.isfinite(m.restitution):
        out.append(f"{world}: restitution does not apply (no approach toward the surface)")
    return out


def _response_reasons(response: PulseResponse) -> list[str]:
    if response.emulation.damping_ratio is None:
        return [f"free response along {response.axis}: no damping ratio could be fitted"]
    return []


def invalid_reasons(
    safety: SafetyReport,
    emulation: WorldMetrics,
    reference: WorldMetrics,
    response: PulseResponse | None,
) -> tuple[str, ...]:
    """Why the run is not valid (empty: valid). With a pulse response the fit is the
    headline metric, otherwise the first impact of both worlds."""
    reasons = _fault_reasons(safety)
    if response is not None:
        reasons += _response_reasons(response)
    else:
        reasons += _impact_reasons("emulation", emulation)
        reasons += _impact_reasons("reference", reference)
    return tuple(reasons)

r"""Typed results: an impact, a run's summary, a fidelity comparison, a sweep point.

msgspec Structs of plain numbers, built once by their producers (app.analysis, the
engine, app.experiments) and read by attribute everywhere else. They become JSON only at
the edges (``mgemu run --json``, the sweep's JSON file) through :func:`to_builtins`.

A metric that does not apply is marked, never computed as if it did: ``None`` (JSON
``null``) where nothing touched or the world did not run. A field with a default of None
is *left out* of the JSON when None (``omit_defaults``), so the JSON keeps the key tree
scripts already read: e.g. ``contact`` is absent for a world that did not run, and the
contact-only metrics are absent when nothing touched.
"""

from __future__ import annotations

from typing import Any

import msgspec
import numpy as np


class ImpactMetrics(msgspec.Struct, frozen=True):
    """Summary of the first contact event (SI units)."""

    approach_velocity: float
    """Normal speed toward the surface just before contact [m/s] (positive)."""
    rebound_velocity: float
    """Normal speed away from the surface when contact ends [m/s] (at the end if not ended)."""
    restitution: float
    """rebound / approach [-] (NaN when the approach speed is not positive)."""
    peak_force: float
    """Maximum norm of the summed foot forces [N]."""
    contact_duration: float
    """Contact duration [s]."""
    impact_time: float
    """Time of first contact [s]."""
    impulse_Ns: float
    """Normal impulse, integral of the summed normal force [N s]."""
    momentum_change_Ns: float | None
    """m * (normal velocity change) [N s], when the mass is known."""
    ended: bool
    """False when the run ended while still in contact."""


class LiveImpact(msgspec.Struct, frozen=True):
    """One line of the console's impact table: the latest contact of one world, beside
    the eq. (20)-(21) predictions for its approach velocity."""

    world: str
    """'emulation' or 'reference'."""
    metrics: ImpactMetrics
    predicted_duration_s: float
    """pi sqrt(m/K), eq. (20) [s]."""
    predicted_peak_force_N: float
    """Peak of the half-sine contact force, sqrt(m K) v [N]."""
    predicted_mean_force_N: float
    """Mean contact force, eq. (21) [N]."""


class WorldMetrics(msgspec.Struct, frozen=True, omit_defaults=True):
    """Impact metrics of one world (emulation or reference) over a run, on the velocity of
    the whole emulated body's centre of mass. Build it with one of the three constructors."""

    approach_velocity: float | None
    """[m/s]; None: nothing touched (or the world did not run)."""
    rebound_velocity: float | None
    """[m/s]"""
    restitution: float | None
    """[-] (NaN when the approach speed was not positive)."""
    peak_force: float | None
    """[N]"""
    contact_duration: float | None
    """[s]"""
    impact_time: float | None
    """[s]"""
    impulse_Ns: float | None = None
    """[N s]; only when something touched."""
    momentum_change_Ns: float | None = None
    """[N s]; only when something touched."""
    ended: bool | None = None
    """Whether the contact ended before the run did; only when something touched."""
    contact: bool | None = None
    """Whether anything touched; None (left out) when the world did not run."""

    @classmethod
    def not_run(cls) -> WorldMetrics:
        """The world produced no samples (e.g. the experiment has no reference world)."""
        return cls(None, None, None, None, None, None)

    @classmethod
    def no_contact(cls) -> WorldMetrics:
        """The world ran and nothing touched the surface."""
        return cls(None, None, None, None, None, None, contact=False)

    @classmethod
    def of_impact(cls, m: ImpactMetrics) -> WorldMetrics:
        """The world's first contact."""
        return cls(**msgspec.structs.asdict(m), contact=True)


class Fidelity(msgspec.Struct, frozen=True):
    """The emulated run against the reference world; errors are emulation - reference."""

    position_error_rms_m: float
    position_error_max_m: float
    velocity_error_rms_m_s: float
    velocity_error_max_m_s: float
    restitution_error: float
    """e_emulation - e_reference of the first impact [-] (NaN if either did not touch)."""
    contact_time_error_s: float
    """Duration of the first contact, emulation - reference [s]."""
    impact_time_error_s: float
    """Time of the first contact, emulation - reference [s]."""
    energy_error_J: tuple[float, ...]
    """Per paired impact: absorbed energy, emulation - reference [J]."""
    n_impacts: tuple[int, int]
    """Contact events in (emulation, reference)."""


class DampedResponse(msgspec.Struct, frozen=True):
    """Damping ratio and period of a free response; None where it could not be measured."""

    damping_ratio: float | None
    """[-]"""
    period_s: float | None
    """[s]"""


class PulseResponse(msgspec.Struct, frozen=True):
    """The free response after an external wrench pulse, along its main axis."""

    axis: str
    """'x', 'y' or 'z' (the pulse's largest force component)."""
    closed_form: DampedResponse
    """Of the emulated mass with the controller's K and C along that axis."""
    emulation: DampedResponse
    """Measured on the emulated body's base position."""


class LogState(msgspec.Struct, frozen=True):
    """How a session log ended (``"log"`` in ``mgemu run --json``, every key present)."""

    path: str
    complete: bool
    """True when every record was written and the file finalized (summary, index)."""
    reason: str | None
    """Why the log is incomplete (the recorder died, stalled or failed); None if complete."""
    records_written: int
    records_dropped: int


class SafetyFault(msgspec.Struct, frozen=True):
    """One transition to FAULT (or a further fault while in it) during a run."""

    t_s: float
    """Session time of the fault [s]."""
    reason: str


class SafetyReport(msgspec.Struct, frozen=True):
    """How the run's safety supervisor ended, and every fault on the way."""

    final_state: str
    """IDLE | ARMED | RUNNING | PAUSED | STOPPED | FAULT at the end of the run."""
    faults: tuple[SafetyFault, ...]
    """In time order; empty when nothing faulted."""

    @property
    def faulted(self) -> bool:
        return bool(self.faults)

    @property
    def first_fault_s(self) -> float | None:
        """Time of the first fault [s] (None when nothing faulted)."""
        return self.faults[0].t_s if self.faults else None


class RunSummary(msgspec.Struct, frozen=True, omit_defaults=True):
    """The metrics of one headless run, emulation beside reference (``mgemu run --json``).

    After a safety fault the emulated robot is braked (it rests on the table, or hangs):
    the emulation's metrics and the fidelity stop at the first fault, the reference's
    (which never faults) cover the whole run, and ``valid`` is false."""

    experiment: str
    emulation: WorldMetrics
    reference: WorldMetrics
    emulated_mass_kg: float
    """[kg]"""
    fidelity: Fidelity | None
    """None when the run had fewer than two samples of both worlds."""
    safety: SafetyReport
    valid: bool
    """False when the run faulted or its headline metric does not apply (see ``invalid``)."""
    invalid: tuple[str, ...]
    """Why the run is not valid, one sentence each (empty when valid)."""
    response: PulseResponse | None = None
    """Only for experiments with an external wrench pulse (left out otherwise)."""
    log: LogState | None = None
    """How the session log ended; only for runs with a log (left out otherwise)."""


class SweepRow(msgspec.Struct, frozen=True):
    """One point of a parameter sweep: the swept value and its run's summary or error."""

    key: str
    """The swept config key, as given (dotted path or alias)."""
    value: Any
    summary: RunSummary | None
    """None when the point failed (see ``error``)."""
    error: str | None = None
    """The EmulatorError message of a failed point."""
    compare_key: str | None = None
    """For a compared sweep (``--compare``): the config key of the comparison."""
    compare_value: Any = None


def _numpy_to_builtin(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"cannot convert {type(obj).__name__} to JSON")


def to_builtins(obj: Any) -> Any:
    """Structs (and numpy scalars or arrays) -> dicts, lists, floats, ... for ``json.dumps``.

    NaN stays a float (``json.dumps`` writes ``NaN``, as ``mgemu run --json`` always has).
    """
    return msgspec.to_builtins(obj, enc_hook=_numpy_to_builtin)

r"""Status and impact-table text (Markdown) from a snapshot; pure functions.

The impact table puts each measured quantity beside the paper's prediction: contact
duration :math:`\Delta t = \pi\sqrt{m/K}` (eq. 20) and contact force
:math:`F = \tfrac{2}{\pi}\sqrt{mK}\,v` (eq. 21); the purely elastic model predicts a
rebound velocity equal to the approach velocity (ratio 1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from app.engine.messages import Snapshot
from app.types.results import LiveImpact


def _num(v: float | None, fmt: str) -> str:
    return "–" if v is None or not math.isfinite(v) else format(v, fmt)


def _pair(measured: float | None, predicted: float | None, fmt: str) -> str:
    return f"{_num(measured, fmt)} ({_num(predicted, fmt)})"


WORLDS = {"emulation": "emulation (arm)", "reference": "µg reference (sim)"}
"""Impact-table labels of the two worlds: the emulated landing and the ideal reference."""


def impact_table(rows: Sequence[LiveImpact], max_rows: int = 6) -> str:
    """Markdown table: one line per impact, 'measured (eq. 20-21 prediction)' per cell;
    the elastic model predicts a rebound equal to the approach (ratio 1)."""
    head = (
        "| # | world | t [s] | v in [m/s] | v out [m/s] | out/in | F peak [N] | Δt [ms] |\n"
        "|---|---|---|---|---|---|---|---|\n"
    )
    if not rows:
        return "**Impacts** — none yet.\n\n" + head + "| – | – | – | – | – | – | – | – |"
    lines = []
    for i, r in enumerate(rows[-max_rows:], start=max(1, len(rows) - max_rows + 1)):
        m = r.metrics
        lines.append(
            f"| {i} | {WORLDS.get(r.world, r.world)} | "
            f"{_num(m.impact_time, '.3f')} | {_num(m.approach_velocity, '.3f')} | "
            f"{_pair(m.rebound_velocity, m.approach_velocity, '.3f')} | "
            f"{_pair(m.restitution, 1.0, '.2f')} | "
            f"{_pair(m.peak_force, r.predicted_peak_force_N, '.1f')} | "
            f"{_pair(1e3 * m.contact_duration, 1e3 * r.predicted_duration_s, '.0f')} |"
        )
    note = "**Impacts** — measured (prediction: elastic rebound, eq. 20 Δt, eq. 21 F"
    feet = next((r.predicted_feet for r in reversed(rows) if r.predicted_feet), "")
    note += f"; eq. 17 with {feet} feet)\n\n" if feet else ")\n\n"
    return note + head + "\n".join(lines)


def status_text(s: Snapshot, operator_present: bool) -> str:
    """The status block: time, rates, safety, contact, recording, who is in control."""
    reason = f" — {s.safety_reason}" if s.safety_reason else ""
    rec = "off"
    if s.recording:
        rec = "on" + (f" (`{s.log_path.rsplit('/', 1)[-1]}`)" if s.log_path else "")
    state = "running" if s.running else s.safety_state.lower()
    rate = f"{s.loop_rate_hz:.1f} Hz" if s.running else "–"
    rtf = f"{s.real_time_factor:.2f}" if s.running else "–"
    return (
        f"**Sim time** {s.t_s:.3f} s ({state}) · **Experiment** `{s.experiment}`  \n"
        f"**Loop** {rate} · **RTF** {rtf} · "
        f"**Pacing** {s.pacing} · **Missed deadlines (this run)** {s.missed_deadlines}  \n"
        f"**Safety** {s.safety_state}{reason}  \n"
        f"**Contact** {'yes' if s.contact else 'no'} · **Recording** {rec} · "
        f"**Operator** {'connected' if operator_present else 'none'}"
    )


def event_log(events: list[dict[str, Any]], max_rows: int = 15) -> str:
    """Markdown list of the newest session events, newest first."""
    if not events:
        return "**Events** — none yet."
    lines = [
        f"- `{float(e.get('t_s', math.nan)):8.3f} s` **{e.get('kind', '')}** "
        f"{str(e.get('message', '')).replace('|', '/')}"
        for e in reversed(events[-max_rows:])
    ]
    return "**Events** (sim time, newest first)\n\n" + "\n".join(lines)

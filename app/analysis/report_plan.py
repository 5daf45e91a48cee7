r"""The report's section of an executed plan (issue 13): predicted against executed.

Read from the log's ``/preview/*`` channels (app.recording.channels.PREVIEW_TOPICS): the
comparison written at the end of the run, both verdicts (the preview's, and its checks on
what happened), and a figure of the base height, vertical velocity and running position
error, the executed motion (``/truth/robot``) over the predicted ones.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import numpy as np

from app.analysis import report_figures as rf

WORLD_STYLE = {"emulation": ("--", "C1"), "reference": (":", "C2")}


def _ms(x: Any) -> str:
    return "—" if x is None or not np.isfinite(x) else f"{1e3 * float(x):.1f}"


def comparison_rows(comp: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per predicted world: event times, speed after touchdown, error RMS/max."""
    rows = []
    for world, c in comp.items():
        vat = c.get("velocity_after_touchdown", {})
        rel = vat.get("relative_error")
        rows.append(
            {
                "executed vs predicted": world,
                "touchdown error [ms]": _ms(c["touchdown"]["error_s"]),
                "lift-off error [ms]": _ms(c["liftoff"]["error_s"]),
                "speed after touchdown, predicted [m/s]": vat.get("speed_predicted_m_s"),
                "executed [m/s]": vat.get("speed_executed_m_s"),
                "relative error [%]": None if rel is None else 100.0 * rel,
                "position RMS / max [mm]": f"{_ms(c['position_m']['rms'])} / "
                f"{_ms(c['position_m']['max'])}",
                "attitude RMS / max [deg]": f"{np.degrees(c['attitude_rad']['rms']):.3g} / "
                f"{np.degrees(c['attitude_rad']['max']):.3g}",
                "velocity RMS / max [mm/s]": f"{_ms(c['velocity_m_s']['rms'])} / "
                f"{_ms(c['velocity_m_s']['max'])}",
            }
        )
    return rows


def verdict_rows(verdicts: dict[str, list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Each preview check beside the same check on the executed motion."""
    executed = {c["name"]: c for c in verdicts.get("executed", [])}
    rows = []
    for c in verdicts.get("preview", []):
        if c.get("world") != "emulation":
            continue
        e = executed.get(c["name"])
        rows.append(
            {
                "check": c["name"],
                "preview": "pass" if c["passed"] else "FAIL",
                "executed": "—" if e is None else ("pass" if e["passed"] else "FAIL"),
                "on what happened": "—" if e is None else e["reason"],
            }
        )
    return rows


def _last(series: dict[str, np.ndarray], key: str) -> Any:
    return series[key][-1] if key in series and len(series[key]) else None


def fig_plan(
    log: Any, t_exec: np.ndarray, z_exec: np.ndarray, vz_exec: np.ndarray, out: Path, idx: int
) -> Path:
    """Base height and vertical velocity, executed (solid) over each prediction, and the
    running position error."""
    plt = rf.plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(t_exec, z_exec, "-", color="C0", label="executed")
    axes[1].plot(t_exec, vz_exec, "-", color="C0", label="executed")
    for world, (ls, color) in WORLD_STYLE.items():
        topic = f"/preview/predicted/{world}"
        if topic not in log.topics:
            continue
        s = log.series(topic)
        axes[0].plot(s["t_plan_s"], s["p_B_W"][:, 2], ls, color=color, label=f"predicted ({world})")
        axes[1].plot(s["t_plan_s"], s["v_B_W"][:, 2], ls, color=color, label=f"predicted ({world})")
    if "/preview/error" in log.topics:
        e = log.series("/preview/error")
        axes[2].plot(e["t_plan_s"], 1e3 * e["position_error_m"], color="C3")
    axes[0].set_ylabel("base height z [m]")
    axes[1].set_ylabel("base v_z [m/s]")
    axes[2].set_ylabel("|p_exec - p_pred| [mm]")
    axes[2].set_xlabel("plan time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    return rf.save(fig, out / f"plan_{idx}.png")


def plan_section(
    log: Any, t_s: np.ndarray, truth: Any, dt: float, out: Path, idx: int, figure: Any
) -> str:
    """HTML of the plan section ('' when the log has no executed plan). ``figure`` renders
    a figure with its caption (report._figure)."""
    if "/preview/comparison" not in log.topics:
        return ""
    comp = log.series("/preview/comparison")
    plan, status = _last(comp, "plan"), _last(comp, "status")
    link = {k: _last(comp, f"link.{k}") for k in ("delay_s", "jitter_s", "loss")}
    worlds = sorted({k.split(".")[1] for k in comp if k.startswith("comparison.")})
    by_world = {w: _nested(comp, f"comparison.{w}.") for w in worlds}
    verdicts: dict[str, list[dict[str, Any]]] = {}
    if "/preview/verdict" in log.topics:
        v = log.series("/preview/verdict")
        for src, checks in zip(v["source"], v["checks"], strict=True):
            verdicts[str(src)] = list(checks)
    from app.analysis.report import html_table

    parts = [
        f"<h3>Plan {html.escape(str(plan))}: predicted vs executed "
        f"({html.escape(str(status))})</h3>",
        f"<p>link: one-way delay {link['delay_s']} s, jitter {link['jitter_s']} s, "
        f"loss {link['loss']}</p>",
        html_table(comparison_rows(by_world)),
        "<h4>Verdict: the preview's checks, and the same checks on what happened</h4>",
        html_table(verdict_rows(verdicts)),
    ]
    if truth is not None and len(t_s):
        keep = t_s + dt >= 0.0
        t = t_s[keep] + dt  # the state at each cycle's end, as the preview samples it
        path = fig_plan(log, t, truth.p_B_W[keep, 2], truth.twist_B_W[keep, 2], out, idx)
        parts.append(
            figure(
                path, "Executed (solid) vs predicted (dashed: emulation, dotted: reference world)."
            )
        )
    return "\n".join(parts)


def _nested(series: dict[str, np.ndarray], prefix: str) -> dict[str, Any]:
    """The last message's fields under ``prefix`` as nested dicts (flattened keys split on '.')."""
    out: dict[str, Any] = {}
    for key, arr in series.items():
        if not key.startswith(prefix) or not len(arr):
            continue
        node = out
        parts = key[len(prefix) :].split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        val = arr[-1]
        node[parts[-1]] = val.tolist() if isinstance(val, np.ndarray) else _scalar(val)
    return out


def _scalar(v: Any) -> Any:
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not np.isfinite(v):
        return None
    return v

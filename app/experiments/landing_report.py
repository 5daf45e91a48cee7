"""The landing finder's outputs: the safe region (CSV), the map (PNG), result.json and a
self-contained HTML report; :func:`render` rebuilds the map and the report of a result
directory (``mgemu report DIR``).
"""

from __future__ import annotations

import base64
import csv
import html
import json
from pathlib import Path
from typing import Any

import numpy as np

from app.analysis.report import html_table
from app.errors import ConfigError
from app.experiments import distributed as dist
from app.experiments.search_space import Axis, SearchSpace, make_space

RESULT_FILE = "result.json"
CANDIDATES_FILE = "candidates.csv"
CONFIRM_FILE = "confirmations.csv"
SAFE_FILE = "safe_region.csv"
MAP_FILE = "map.png"
REPORT_FILE = "report.html"
_CSS = (
    "body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em}"
    "table{border-collapse:collapse;margin:.5em 0;font-size:12px}"
    "td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}img{max-width:100%}"
    "td:first-child{text-align:left}"
)


def map_axes(space: SearchSpace) -> tuple[str, str | None]:
    """x and y keys of the map: approach velocity and pitch when they are varied."""
    ranges = [a.key for a in space.axes if a.is_range]
    x = "approach_velocity" if "approach_velocity" in ranges else (ranges[0] if ranges else None)
    rest = [k for k in ranges if k != x]
    y = "pitch_deg" if "pitch_deg" in rest else (rest[0] if rest else None)
    if x is None:
        raise ConfigError("the landing map needs at least one varied range (KEY=LO:HI)")
    return x, y


def plot_map(rows: list[dist.Row], space: SearchSpace, result: dict[str, Any], path: Path) -> None:
    """Attached / not attached over the map axes, one panel per gravity preset x posture;
    the boundary (nearest-neighbour classifier, level 0.5) solid, the escape boundary
    (rebound = escape velocity) dashed; confirmed candidates marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.interpolate import griddata

    x_key, y_key = map_axes(space)
    ok = [r for r in rows if r.get("status") == "ok"]
    gravs = sorted({str(r["gravity"]) for r in ok}) or ["-"]
    postures = sorted({str(r["posture"]) for r in ok}) or ["-"]
    fig, axes = plt.subplots(
        len(gravs), len(postures), figsize=(3.6 * len(postures), 3.2 * len(gravs)), squeeze=False
    )
    confirmed = {c["id"]: c for c in result.get("confirmations", [])}
    best_id = (result.get("best") or {}).get("id")
    for gi, g in enumerate(gravs):
        for pi, p in enumerate(postures):
            ax = axes[gi][pi]
            rs = [r for r in ok if r["gravity"] == g and r["posture"] == p]
            x = np.array([float(r[x_key]) for r in rs])
            y = np.array([float(r[y_key]) for r in rs]) if y_key else np.zeros(len(rs))
            safe = np.array([bool(r["safe"]) for r in rs])
            emu = np.array([bool(r["emulable"]) for r in rs])
            att = np.array([bool(r["attached"]) for r in rs])
            styles = (
                (safe & emu, "o", "C2", "safe, testbed can emulate"),
                (safe & ~emu, "o", "none", "safe, beyond the testbed"),
                (att & ~safe, "s", "C1", "attached, not all feet / hull"),
                (~att, "x", "C3", "not attached"),
            )
            for sel, marker, face, label in styles:
                if sel.any():
                    kw: dict[str, Any] = (
                        {"facecolors": "none", "edgecolors": "C2"}
                        if face == "none"
                        else {"c": face}
                    )
                    ax.scatter(x[sel], y[sel], marker=marker, s=14, label=label, **kw)
            bound = np.array([(r.get("escape_margin") or 0.0) >= 0.0 for r in rs])
            for flag, style in ((att, "-"), (bound, "--")):
                if y_key and 0 < flag.sum() < len(rs) and len(rs) >= 4:
                    xs = np.linspace(x.min(), x.max(), 120)
                    ys = np.linspace(y.min(), y.max(), 120)
                    gx, gy = np.meshgrid(xs, ys)
                    span = np.array([np.ptp(x) or 1.0, np.ptp(y) or 1.0])
                    z = griddata(
                        np.column_stack([x, y]) / span,
                        flag.astype(float),
                        np.column_stack([gx.ravel(), gy.ravel()]) / span,
                        method="nearest",
                    ).reshape(gx.shape)
                    ax.contour(
                        gx, gy, z, levels=[0.5], colors="k", linewidths=1.2, linestyles=style
                    )
            for r in rs:
                if r["id"] in confirmed:
                    ax.scatter(
                        [float(r[x_key])],
                        [float(r[y_key]) if y_key else 0.0],
                        marker="*" if r["id"] == best_id else "D",
                        s=90 if r["id"] == best_id else 40,
                        facecolors="none",
                        edgecolors="k",
                        linewidths=1.2,
                    )
            ax.set_title(f"{g} · {p}", fontsize=10)
            ax.set_xlabel(_label(x_key))
            ax.set_ylabel(_label(y_key) if y_key else "")
            ax.grid(alpha=0.3)
    handles, labels = [], []
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=9)
    fig.suptitle(
        "Landing map: solid line = attached / not attached boundary, dashed = escape "
        "velocity; ◇ confirmed, ☆ best"
    )
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _label(key: str | None) -> str:
    units = {
        "approach_velocity": "approach speed (normal) [m/s]",
        "tangential_velocity": "tangential speed [m/s]",
        "pitch_deg": "pitch rel. surface [deg]",
        "roll_deg": "roll rel. surface [deg]",
        "yaw_rate_deg_s": "yaw rate [deg/s]",
        "tilt_deg": "surface tilt [deg]",
        "friction": "friction μ [-]",
    }
    return units.get(key or "", key or "")


def write_safe_region(rows: list[dist.Row], path: Path) -> None:
    """The safe candidates, largest escape margin first, as CSV."""
    safe = [r for r in rows if r.get("status") == "ok" and r.get("safe")]
    safe.sort(key=lambda r: -(r.get("escape_margin") or -1e9))
    cols = list(rows[0]) if rows else []
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(safe)


_BEST_COLS = (
    "posture",
    "gravity",
    "approach_velocity",
    "tangential_velocity",
    "roll_deg",
    "pitch_deg",
    "yaw_rate_deg_s",
    "tilt_deg",
    "friction",
    "v_out_m_s",
    "restitution",
    "escape_velocity_m_s",
    "escape_margin",
    "time_to_rest_s",
    "peak_force_N",
    "ft_fraction",
    "emulable",
)
_CONFIRM_COLS = (
    "role",
    "posture",
    "gravity",
    "approach_velocity",
    "pitch_deg",
    "status",
    "fault",
    "valid",
    "attached_coarse",
    "attached_ref",
    "attached_emu",
    "confirmed",
    "e_coarse",
    "e_ref",
    "e_emu",
    "e_error",
    "v_out_ref_m_s",
    "v_out_emu_m_s",
    "v_out_error_m_s",
    "peak_force_ref_N",
    "peak_force_emu_N",
    "peak_force_error_pct",
    "position_error_rms_m",
    "velocity_error_rms_m_s",
    "error",
)


def _pick(r: dict[str, Any] | None, cols: tuple[str, ...]) -> dict[str, Any]:
    return {k: (r or {}).get(k) for k in cols if k in (r or {})}


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return f"<img src='data:image/png;base64,{data}' alt='{html.escape(path.name)}'>"


def write_html(result: dict[str, Any], out_dir: Path) -> Path:
    """report.html of a result (the map embedded)."""
    s = result["settings"]
    n, wall = result["n_candidates"], result["coarse_wall_s"]
    rate = result["coarse_ran"] / wall if wall > 0 else float("nan")
    axes = "; ".join(
        f"{a['key']} = {a['lo']:g}…{a['hi']:g}" if "lo" in a else f"{a['key']} ∈ {a['values']}"
        for a in result["space"]["axes"]
    )
    causes = ", ".join(f"{k} ({v} pairs)" for k, v in result["boundary_causes"].items()) or "—"
    parts = [
        f"<h1>Landing finder: {html.escape(result['experiment'])}</h1>",
        f"<p>{n} candidates ({html.escape(result['space']['method'])}: {html.escape(axes)}); "
        f"coarse stage in the reference world: {result['coarse_ran']} run now, "
        f"{result['coarse_skipped']} already done, {result['coarse_failed']} failed, "
        f"{wall:.1f} s wall ({rate:.1f} candidates/s) on the {html.escape(result['engine'])} "
        f"engine, {result.get('coarse_cpu_s', 0):.1f} s CPU for "
        f"{result.get('physics_steps', 0)} physics steps. Confirmation runs in the full "
        "emulation: "
        f"{len(result['confirmations'])} in {result['confirm_wall_s']:.1f} s.</p>",
        "<p><b>Attached</b>: rebound slower than the preset's escape velocity, and the hops "
        f"that follow die out within {s['rest_limit_s']:g} s on a slope the friction holds. "
        "<b>Safe</b>: attached, all feet on the surface together, the hull never touching. "
        "<b>Emulable</b>: the predicted F/T reading within the safety fraction of the "
        "sensor range and the arm within its workspace, tip speed and wrist rates.</p>",
        "<h2>Best strategy</h2><p>Criterion: the safe candidate the testbed can emulate with "
        "the largest margin to escape, 1 − |v_out| / v_escape (ties: lower peak force).</p>",
        html_table([_pick(result.get("best"), _BEST_COLS)])
        if result.get("best")
        else "<p><em>no safe candidate</em></p>",
        "<h2>Map</h2>",
        _img(out_dir / MAP_FILE),
        "<p>What decides the boundary (why the not-attached side of the closest "
        f"attached / not attached pairs fails): "
        f"{html.escape(causes)}.</p>",
        "<h2>Per posture and gravity</h2>",
        html_table(result["groups"]),
        "<h2>Confirmation in the full emulation</h2><p>Best and boundary cases run on the "
        "simulated testbed (arm, F/T sensor, admittance control) beside the reference "
        "world; errors are emulation − reference.</p>",
        html_table([_pick(c, _CONFIRM_COLS) for c in result["confirmations"]]),
        f"<p>Files: {CANDIDATES_FILE} (every candidate), {SAFE_FILE} (the safe region), "
        f"{CONFIRM_FILE}, {RESULT_FILE}.</p>",
    ]
    page = (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>mgemu landing finder</title>"
        f"<style>{_CSS}</style></head><body>" + "\n".join(parts) + "</body></html>"
    )
    path = out_dir / REPORT_FILE
    path.write_text(page, encoding="utf-8")
    return path


def write_outputs(result: Any, rows: list[dist.Row], space: SearchSpace, out_dir: Path) -> Path:
    """safe_region.csv, map.png, result.json and report.html in out_dir."""
    from dataclasses import asdict

    data = json.loads(json.dumps(asdict(result), default=str))
    write_safe_region(rows, out_dir / SAFE_FILE)
    plot_map(rows, space, data, out_dir / MAP_FILE)
    (out_dir / RESULT_FILE).write_text(json.dumps(data, indent=1), encoding="utf-8")
    return write_html(data, out_dir)


def space_of(d: dict[str, Any]) -> SearchSpace:
    """The SearchSpace of a result.json 'space' entry."""
    axes = [
        Axis(a["key"], values=tuple(a["values"]))
        if "values" in a
        else Axis(a["key"], float(a["lo"]), float(a["hi"]), a.get("n"))
        for a in d["axes"]
    ]
    return make_space(axes, d["method"], d["samples"], d["seed"], d.get("fixed"))


def is_result(path: Path) -> bool:
    """A landing-finder result directory or its result.json."""
    return (path.is_dir() and (path / RESULT_FILE).exists()) or path.name == RESULT_FILE


def render(path: Path, out_dir: Path | None = None) -> Path:
    """Rebuild map.png and report.html of a result directory (or its result.json)."""
    src = path if path.is_dir() else path.parent
    if not (src / RESULT_FILE).exists():
        raise ConfigError(f"{path}: no {RESULT_FILE} of mgemu find-landing here")
    result = json.loads((src / RESULT_FILE).read_text(encoding="utf-8"))
    rows = dist.read_rows(src / CANDIDATES_FILE)
    out = out_dir or src
    out.mkdir(parents=True, exist_ok=True)
    plot_map(rows, space_of(result["space"]), result, out / MAP_FILE)
    return write_html(result, out)

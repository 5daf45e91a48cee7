r"""Session report: one self-contained HTML page (PNG figures embedded) per set of logs.

``write_report(logs, out_dir)`` takes recorded sessions (``app.recording.reader.SessionLog``
or anything with ``.cycles()``, ``.config`` and ``.path``) and writes ``report.html`` plus
the PNG figures: force, velocity and position against time (emulation beside the
reference world), an executed plan's predicted vs executed motion (app.analysis.report_plan),
the passivity observer, the impact ledger, the eq. (17)-(28) predictions
beside the measurements, the fidelity numbers, and for several runs an overlay and a
v_in / v_out scatter. Figures use matplotlib's Agg backend; every axis carries its unit.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from app.analysis import report_figures as rf
from app.analysis import report_plan
from app.analysis import report_tables as rt
from app.analysis.fidelity import body_ledger, fidelity
from app.analysis.impacts import ImpactRow
from app.analysis.predictions import surface_normal_W
from app.control.passivity import observe_run

_plt = rf.plt

PAPER: dict[str, dict[str, Any]] = {
    "astro_landing": {
        "impact time [s]": 3.2,
        "approach velocity [m/s]": 0.13,
        "rebound velocity [m/s]": 0.07,
        "restitution [-]": 0.07 / 0.13,
        "base rotation after impact [deg]": "small",
        "energy absorbed by the limbs [J]": "yes",
    },
    "velocity_profile": {
        "approach velocity [m/s]": 0.1,
        "restitution [-]": "0.85-0.90",
    },
}
"""What the paper reports (section 5: Fig. 6 velocity test, Fig. 8 ASTRO landing)."""
ENERGY_TOLERANCE_J = 1e-3
"""E_net above this at the end of a run is reported as energy gained [J]."""


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "—" if not math.isfinite(v) else f"{v:.4g}"
    if isinstance(v, tuple):
        return ", ".join(_fmt(x) for x in v)
    return html.escape(str(v))


def html_table(rows: list[dict[str, Any]]) -> str:
    """An HTML table from dict rows (the keys of the first row are the header)."""
    if not rows:
        return "<p><em>none</em></p>"
    head = "".join(f"<th>{html.escape(str(k))}</th>" for k in rows[0])
    body = "".join(
        "<tr>" + "".join(f"<td>{_fmt(r.get(k))}</td>" for k in rows[0]) + "</tr>" for r in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def emulated_com(body: Any, eb: Any) -> Any:
    """The body with ``vcom_W`` replaced by the CoM velocity of the whole emulated body
    (robot + virtual mass at B, :func:`app.model.emulated.emulated_com_velocity`)."""
    if body is None or eb is None or eb.extra_mass_kg == 0.0:
        return body
    from types import SimpleNamespace

    from app.model.emulated import emulated_com_velocity

    keys = ("p_B_W", "quat_W_B", "twist_B_W", "foot_force_W")
    fields = {k: getattr(body, k, None) for k in keys}
    v = emulated_com_velocity(eb, body.vcom_W, np.asarray(body.twist_B_W)[:, :3])
    return SimpleNamespace(**fields, vcom_W=v)


class _Run:
    """Arrays of one log, and what the report derives from them."""

    def __init__(self, log: Any) -> None:
        self.log = log
        self.cfg = log.config
        self.cyc = log.cycles()
        self.name = f"{Path(str(log.path)).stem} ({self.cfg.experiment.name})"
        self.t = np.asarray(self.cyc.t_s, dtype=float)
        self.normal = surface_normal_W(self.cfg.surface.tilt_deg)
        self.mass: float | None = None
        eb = None
        try:
            from app.model.emulated import emulated_body

            eb = emulated_body(self.cfg)
            self.mass = float(eb.mass_kg)
        except Exception:  # noqa: BLE001 - the report must render without the model
            pass
        self.truth = emulated_com(self.cyc.truth, eb)
        self.ref = emulated_com(self.cyc.reference, eb)
        self.i_emul = self._emulation_start()
        self.ledger_emu = self._ledger(self.truth)
        self.ledger_ref = self._ledger(self.ref)

    def _emulation_start(self) -> int:
        """First cycle of eq. (1) (online observer or reference present; else t >= 0)."""
        for arr in (
            (self.cyc.extra or {}).get("passivity_net_J"),
            None if self.ref is None else self.ref.p_B_W[:, 0],
        ):
            if arr is not None and np.isfinite(arr).any():
                return int(np.flatnonzero(np.isfinite(arr))[0])
        return int(np.searchsorted(self.t, 0.0))

    def delay_steps(self) -> int:
        """Observer pairing in cycles, as the engine does it (delay_compensation.delay_s,
        else sensor.delay_s + controller.command_latency_s)."""
        c = self.cfg
        d = c.controller.delay_compensation.delay_s
        d = c.sensor.delay_s + c.controller.command_latency_s if d is None else d
        return int(round(d / c.loop.dt))

    def _ledger(self, body: Any) -> list[ImpactRow]:
        if body is None or body.foot_force_W.shape[1] == 0:
            return []
        return body_ledger(self.t, body, self.normal, self.mass)

    def passivity(self) -> tuple[np.ndarray, np.ndarray]:
        """(E_port, E_net) [J] from emulation start (offline observer over the log)."""
        c = self.cfg.controller
        dt = self.cfg.loop.dt
        i0 = self.i_emul
        W = np.nan_to_num(np.asarray(self.cyc.wrench_comp_B_W, dtype=float))[i0:]
        v = np.nan_to_num(np.asarray(self.cyc.v, dtype=float))[i0:]
        # The twist before this cycle's update is the previous row's v.
        v_before = np.vstack([v[:1], v[:-1]])
        D = self.delay_steps()
        V = v_before
        if D > 0:  # pair each sample with the twist at the instant it was measured
            V = np.vstack([np.repeat(v_before[:1], D, axis=0), v_before[:-D]])
        dx = np.nan_to_num(np.asarray(self.cyc.dx, dtype=float))[i0:]
        dx_before = np.vstack([dx[:1], dx[:-1]])
        m, K = np.asarray(c.m), np.asarray(c.K)
        e_model = 0.5 * ((v_before * v_before) @ m + (dx_before * dx_before) @ K)
        return observe_run(dt, W, V, e_model)


def _fig_overlay(runs: list[_Run], out: Path) -> Path:
    """Normal CoM velocity of every run, aligned on its first impact; reference dashed."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for i, r in enumerate(runs):
        t_hit = r.ledger_emu[0].t_start_s if r.ledger_emu else 0.0
        for body, side, ls in ((r.truth, "emulation", "-"), (r.ref, "reference", "--")):
            if body is not None:
                ax.plot(
                    r.t - t_hit,
                    body.vcom_W @ r.normal,
                    ls,
                    color=f"C{i}",
                    label=f"{r.name}: {side}",
                )
    ax.set_xlim(-0.5, 1.0)
    ax.set_xlabel("time from the first impact [s]")
    ax.set_ylabel("CoM normal velocity [m/s]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return rf.save(fig, out / "overlay_velocity.png")


def _fig_scatter(runs: list[_Run], out: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    top = 0.0
    for side, marker in (("emulation", "o"), ("reference", "s")):
        pts = [
            (row.approach_normal_m_s, row.rebound_normal_m_s)
            for r in runs
            for row in (r.ledger_emu if side == "emulation" else r.ledger_ref)
        ]
        if pts:
            a = np.asarray(pts)
            ax.plot(a[:, 0], a[:, 1], marker, label=side, alpha=0.8)
            top = max(top, float(np.nanmax(a)))
    top = top or 0.2
    ax.plot([0, top], [0, top], "k:", label="e = 1")
    ax.set_xlabel("v_in, approach [m/s]")
    ax.set_ylabel("v_out, rebound [m/s]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return rf.save(fig, out / "vin_vout.png")


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(path.name)}" src="data:image/png;base64,{data}">'


_CSS = (
    "body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}"
    "table{border-collapse:collapse;margin:.5em 0;font-size:13px}"
    "td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}img{max-width:100%}"
    "td:first-child{text-align:left}figure{margin:.5em 0}figcaption{font-size:12px;color:#555}"
)


def _figure(path: Path | None, caption: str) -> str:
    if path is None:
        return ""
    return f"<figure>{_img(path)}<figcaption>{html.escape(caption)}</figcaption></figure>"


def _run_section(run: _Run, out: Path, idx: int) -> str:
    e_port, e_net = run.passivity()
    t_emu = run.t[run.i_emul :]
    e_end = float(e_net[-1]) if e_net.size else math.nan
    paper = PAPER.get(run.cfg.experiment.name, {})
    c = run.cfg
    setup = (
        f"M = {run.mass or math.nan:.3g} kg emulated (virtual m = {c.controller.m[2]:g} kg + "
        f"payload), K = {c.controller.K[2]:g} N/m, C = {c.controller.C[2]:g} N s/m (z); "
        f"sensor delay {c.sensor.delay_s * 1e3:g} ms, command latency "
        f"{c.controller.command_latency_s * 1e3:g} ms, delay compensation "
        f"{c.controller.delay_compensation.mode}; surface tilt {c.surface.tilt_deg:g}°, "
        f"μ = {c.surface.friction:g}."
    )
    parts = [f"<h2>{html.escape(run.name)}</h2>", f"<p>{html.escape(setup)}</p>"]
    parts += ["<h3>Summary</h3>", html_table(rt.headline(run, paper, e_end))]
    parts += [_figure(rf.fig_time(run, out, idx), "Emulation (solid) vs reference world (dashed).")]
    parts += [_figure(rf.fig_impact(run, out, idx), "First impact, zoomed.")]
    parts += ["<h3>Predictions beside measurements</h3>", html_table(rt.predictions(run))]
    parts += ["<h3>Impact ledger: emulation</h3>", html_table(rt.ledger_rows(run.ledger_emu))]
    parts += ["<h3>Impact ledger: reference world</h3>", html_table(rt.ledger_rows(run.ledger_ref))]
    parts += [_figure(rf.fig_energy(run, out, idx), "Kinetic energy; the drop is absorbed.")]
    if c.robot.payload == "astro":
        parts += [_figure(rf.fig_rotation(run, out, idx), "Base rotation since emulation start.")]
    if run.truth is not None and run.ref is not None:
        f = fidelity(run.t, run.truth, run.ref, run.normal, run.mass)
        rows = [msgspec.structs.asdict(f)]
        parts += ["<h3>Fidelity (emulation − reference)</h3>", html_table(rows)]
        parts += [_figure(rf.fig_fidelity(run, out, idx), "Base position and velocity error.")]
    if hasattr(run.log, "topics"):  # a recorded session (not a bare array source)
        dt = c.loop.dt
        parts += [report_plan.plan_section(run.log, run.t, run.cyc.truth, dt, out, idx, _figure)]
    verdict = rt.passivity_verdict(e_net, t_emu, ENERGY_TOLERANCE_J)
    parts += ["<h3>Passivity observer</h3>", f"<p><strong>{html.escape(verdict)}</strong></p>"]
    parts += [_figure(rf.fig_passivity(run, out, idx, e_port, e_net), "Energy through the port.")]
    return "\n".join(parts)


def write_report(logs: list[Any], out_dir: str | Path) -> Path:
    """Write ``report.html`` and its PNG figures into ``out_dir``; returns the HTML path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = [_Run(log) for log in logs]
    body = [f"<h1>mgemu report: {len(runs)} run(s)</h1>"]
    body += [_run_section(r, out, i) for i, r in enumerate(runs)]
    body += ["<h2>All runs</h2>", _img(_fig_overlay(runs, out)), _img(_fig_scatter(runs, out))]
    page = (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>mgemu report</title>"
        f"<style>{_CSS}</style></head><body>" + "\n".join(body) + "</body></html>"
    )
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    return path

"""The Plan panel (issue 13): pick or upload a plan, see its steps, preview it, execute it
through the link, abort it, and watch predicted against executed.

:class:`PlanDesk` is the console's one plan (shared: every client sees the plan, its
preview and the verdict); the operator picks, uploads, previews, executes and aborts.
The preview runs in a worker thread of the console process (never in the engine): the
reference world and a fresh simulated testbed, :func:`app.experiments.preview.preview_plan`,
with the operator's current parameters. It is valid for the plan text and those parameters
(:func:`app.engine.plan_run.preview_key`): a changed slider or another plan invalidates it,
and Execute is only enabled, and only sent, for a passing preview that is still valid (the
engine checks the key again).

:class:`PlanPanel` is one client's view: the steps table (units in the header), the verdict
as a checklist, a timeline slider that poses a translucent ghost of the predicted motion
in that client's own scene (Play runs it), the link status (the robot's live state beside
the operator's delayed view) and the charts of predicted against executed. Every callback
that changes something checks the calling client's id against the operator on the server
(viser's ``disabled`` is cosmetic).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Protocol

import mujoco
import numpy as np
import viser
import viser.uplot as uplot

from app import safe_yaml
from app.config import Config, with_values
from app.engine.messages import ControlParams, Snapshot
from app.engine.plan_run import PlanStatus, preview_key
from app.errors import EmulatorError
from app.experiments.plans import list_plans, plan_from_data, plan_path
from app.experiments.preview import preview_plan
from app.types.plan import Plan
from app.types.preview import PreviewResult, WorldPrediction
from app.ui.body_poses import BodyPoser
from app.ui.commands import CommandSender
from app.ui.gate import RateLimiter
from app.ui.roles import Roles
from app.ui.scene import add_robot_ghost, set_frames

PLAN_GHOST_RGB = (255, 170, 60)
MAX_UPLOAD_BYTES = 256 * 1024
"""Largest plan file the console accepts [bytes]."""


class PlanContext(Protocol):
    """What the plan panel needs from the console."""

    cfg: Config
    roles: Roles
    sender: CommandSender
    gate: RateLimiter

    def run_operator(self, fn: Callable[[], None]) -> None: ...
    def params(self) -> ControlParams: ...
    def snapshot(self) -> Snapshot | None: ...


def preview_config(cfg: Config, p: ControlParams) -> Config:
    """The console's config with the operator's current parameters (what the engine runs)."""
    return with_values(
        cfg,
        {
            "controller.m": list(p.m),
            "controller.K": list(p.K),
            "controller.C": list(p.C),
            "surface.tilt_deg": p.tilt_deg,
            "surface.friction": p.friction,
        },
    )


def key_of(text: str, p: ControlParams) -> str:
    return preview_key(text, p.m, p.K, p.C, p.tilt_deg, p.friction)


def steps_table(plan: Plan) -> str:
    """The plan's steps as a markdown table (limb 1's targets; all limbs move alike in the
    shipped plans' postures)."""
    rows = [
        "| # | start [s] | duration [s] | interpolation | limb 1 yaw/pitch/knee [deg] | label |",
        "|---|---|---|---|---|---|",
    ]
    for i, s in enumerate(plan.steps):
        q = np.degrees(s.targets_rad[:3])
        rows.append(
            f"| {i} | {s.t_start_s:.2f} | {s.duration_s:.2f} | {s.interpolation} | "
            f"{q[0]:.0f} / {q[1]:.0f} / {q[2]:.0f} | {s.label} |"
        )
    a = plan.approach
    head = (
        f"**{plan.name}** on {plan.asteroid}: {plan.description}  \n"
        f"approach v = ({', '.join(f'{v:.3g}' for v in a.velocity_m_s)}) m/s, "
        f"clearance {a.clearance_m:.3g} m, horizon {plan.duration_s:.3g} s"
    )
    return head + "\n\n" + "\n".join(rows)


def verdict_text(preview: PreviewResult | None, valid: bool, busy: bool, error: str) -> str:
    """The verdict as a checklist (every check with its reason)."""
    if error:
        return f"**Preview failed:** {error}"
    if busy:
        return "*Previewing… (reference world, then the emulation)*"
    if preview is None:
        return "*Not previewed yet.*"
    mark = "GO" if preview.verdict == "go" else "NO-GO"
    lines = [f"**Verdict: {mark}**" + ("" if valid else " *(out of date: preview again)*")]
    for c in preview.checks:
        box = "✅" if c.passed else "❌"
        lines.append(f"- {box} {c.name} ({c.world}): {c.reason}")
    return "\n".join(lines)


def status_text(st: PlanStatus | None) -> str:
    """The execution: state, link, the robot's live state beside the operator's view."""
    if st is None:
        return "*No plan executed in this session yet.*"
    link = st.link
    lines = [
        f"**Plan {st.plan}: {st.state}**; link one-way {link['delay_s']:.3g} s "
        f"(jitter {link['jitter_s']:.3g} s, loss {link['loss']:.2g})",
    ]
    if st.t_plan_s is not None:
        lines.append(f"robot at plan time {st.t_plan_s:.2f} s, step {st.step + 1}/{st.n_steps}")
    for label, tel in (("robot (live)", st.live), ("your view (delayed)", st.delayed)):
        if tel is None:
            lines.append(f"- {label}: nothing yet")
        else:
            lines.append(
                f"- {label}: t = {tel.t_s:.2f} s, z = {tel.p_B_W[2]:.4f} m, "
                f"v_z = {tel.v_B_W[2]:+.4f} m/s"
            )
    out = st.outcome
    if out is not None and st.plan and out.comparison:
        world = "emulation" if "emulation" in out.comparison else next(iter(out.comparison))
        c = out.comparison[world]
        td = c.touchdown.error_s
        rel = c.velocity_after_touchdown.relative_error
        lines.append(
            f"executed vs predicted ({world}): position RMS {1e3 * c.position_m.rms:.2f} mm, "
            f"touchdown {'-' if td is None else f'{1e3 * td:+.1f} ms'}, speed after touchdown "
            f"{'-' if rel is None else f'{100 * rel:.1f} %'}; checks on what happened: "
            f"{out.executed_verdict or 'not evaluated'}"
        )
    return "  \n".join(lines)


def _shown_world(pv: PreviewResult | None) -> WorldPrediction | None:
    """The prediction the ghost and charts show: the emulation's, else the reference's."""
    if pv is None:
        return None
    return pv.predicted.get("emulation") or pv.predicted.get("reference")


class PlanDesk:
    """The console's plan and its preview (shared by every client)."""

    def __init__(self, ctx: PlanContext) -> None:
        self.ctx = ctx
        self._lock = threading.Lock()
        self.names = list_plans()
        self.name = ""
        self.text = ""
        self.plan: Plan | None = None
        self.preview: PreviewResult | None = None
        self.preview_for = ""
        """The key the preview is valid for."""
        self.busy = False
        self.error = ""
        self.version = 0
        """Bumped on every change (panels redraw what changed)."""
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="console-preview")
        if self.names:
            self.choose(self.names[0])

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)

    def _set(self, name: str, text: str, source: str) -> None:
        data = safe_yaml.loads(text, source)
        plan = plan_from_data(data, self.ctx.cfg, source)  # ConfigError with the YAML path
        with self._lock:
            self.name, self.text, self.plan = name, text, plan
            self.preview, self.preview_for, self.error = None, "", ""
            self.version += 1

    def choose(self, name: str) -> None:
        """A shipped plan by name."""
        path = plan_path(name)
        self._set(name, path.read_text(), str(path))

    def upload(self, filename: str, content: bytes) -> None:
        """An uploaded plan file (it joins the list under its plan name)."""
        if len(content) > MAX_UPLOAD_BYTES:
            raise EmulatorError(f"{filename}: larger than {MAX_UPLOAD_BYTES // 1024} KiB")
        text = safe_yaml.decode(content, filename)
        self._set(f"{filename} (uploaded)", text, filename)
        with self._lock:
            if self.name not in self.names:
                self.names.append(self.name)

    def current_key(self) -> str:
        return key_of(self.text, self.ctx.params())

    def valid(self) -> bool:
        """A preview exists for the current plan and parameters."""
        return self.preview is not None and self.preview_for == self.current_key()

    def go(self) -> bool:
        """Execute is allowed: a valid, passing preview."""
        return self.valid() and self.preview is not None and self.preview.verdict == "go"

    def start_preview(self) -> None:
        """Preview the current plan with the current parameters (a worker thread)."""
        with self._lock:
            if self.busy or self.plan is None:
                return
            self.busy, self.error = True, ""
            plan, text, params = self.plan, self.text, self.ctx.params()
            self.version += 1
        self._pool.submit(self._preview, plan, text, params)

    def _preview(self, plan: Plan, text: str, params: ControlParams) -> None:
        try:
            result = preview_plan(plan, preview_config(self.ctx.cfg, params))
            error = ""
        except EmulatorError as exc:
            result, error = None, str(exc)
        with self._lock:
            if text == self.text:  # still the plan shown
                self.preview, self.preview_for = result, key_of(text, params)
                self.error = error
            self.busy = False
            self.version += 1

    def execute(self, client_id: int) -> str:
        """Send the plan to the engine if its preview passes and is still valid."""
        with self._lock:
            ok, plan, preview, text = self.go(), self.plan, self.preview, self.text
            key = self.preview_for
        if not ok or plan is None or preview is None:
            return "Execute needs a passing preview of this plan with the current parameters"
        payload = {"role": "operator", "plan": plan, "plan_yaml": text, "preview": preview}
        self.ctx.sender.send("execute", client_id, payload | {"key": key})
        return ""


class PlanPanel:
    """One client's Plan folder and its ghost of the predicted motion."""

    def __init__(
        self,
        client: viser.ClientHandle,
        ctx: PlanContext,
        desk: PlanDesk,
        model: mujoco.MjModel,
        order: float,
    ) -> None:
        self.client, self.ctx, self.desk = client, ctx, desk
        self.poser = BodyPoser(model)
        self.ghost = add_robot_ghost(
            client.scene, model, self.poser.robot_bodies, "/plan_ghost", PLAN_GHOST_RGB, 0.35
        )
        self._version = -1
        self._shown: dict[tuple[int, str], Any] = {}
        self._play_t = 0.0
        self._chart_n = -1
        gui = client.gui
        with gui.add_folder("Plan", order=order):
            self.plan_dd = gui.add_dropdown("Plan", tuple(desk.names or ["(none)"]))
            self.upload = gui.add_upload_button(
                "Upload plan (YAML)", icon=viser.Icon.UPLOAD, mime_type=".yaml,.yml"
            )
            self.steps_md = gui.add_markdown("")
            self.preview_btn = gui.add_button("Preview plan", icon=viser.Icon.EYE)
            self.verdict_md = gui.add_markdown("")
            self.timeline = gui.add_slider(
                "Preview time [s]", min=0.0, max=10.0, step=0.01, initial_value=0.0
            )
            self.play = gui.add_checkbox("Play preview", False)
            self.execute_btn = gui.add_button(
                "Execute plan", color="green", icon=viser.Icon.PLAYER_PLAY
            )
            self.abort_btn = gui.add_button("Abort plan", color="red", icon=viser.Icon.HAND_STOP)
            self.message = gui.add_markdown("")
            self.status_md = gui.add_markdown(status_text(None))
            self.charts = self._build_charts(gui)
        self.plan_dd.on_update(self._operator("choose", self._choose))
        self.upload.on_upload(self._operator("upload", self._upload))
        self.preview_btn.on_click(self._operator("preview", lambda _: self.desk.start_preview()))
        self.execute_btn.on_click(self._operator("execute", self._execute))
        self.abort_btn.on_click(self._operator("abort", self._abort))
        self.timeline.on_update(self._on_timeline)
        self.refresh()

    # ---------------------------------------------------------------- building
    @staticmethod
    def _build_charts(gui: viser.GuiApi) -> dict[str, viser.GuiUplotHandle]:
        def chart(title: str, names: tuple[str, ...], unit: str) -> viser.GuiUplotHandle:
            colors = ("#1f77b4", "#d62728", "#7f7f7f")
            series = [uplot.Series(label="t [s]")] + [
                uplot.Series(label=f"{n} [{unit}]", stroke=c, width=1.5)
                for n, c in zip(names, colors, strict=False)
            ]
            return gui.add_uplot(
                data=tuple(np.arange(2.0) * (i == 0) for i in range(len(names) + 1)),
                series=tuple(series),
                title=title,
                scales={"x": uplot.Scale(time=False, auto=True)},
                axes=(uplot.Axis(label="plan time [s]"), uplot.Axis(label=unit, size=64)),
                legend=uplot.Legend(show=True),
                aspect=1.6,
            )

        return {
            "predicted": chart("Predicted base height (preview)", ("z predicted",), "m"),
            "z": chart("Base height: executed vs predicted", ("z predicted", "z executed"), "m"),
            "vz": chart(
                "Base velocity: executed vs predicted", ("v_z predicted", "v_z executed"), "m/s"
            ),
        }

    # ---------------------------------------------------------------- callbacks
    def _operator(self, name: str, act: Callable[[Any], None]) -> Callable[[Any], Any]:
        """A callback that acts only for this panel's client, when it is the operator."""

        async def callback(event: viser.GuiEvent) -> None:
            cid = event.client_id
            if cid is None or cid != self.client.client_id:
                return
            if not self.ctx.gate.allow(cid, time.monotonic()):
                return
            if not self.ctx.roles.is_operator(cid):
                self._version = -1  # put the viewer's widgets back at the next refresh
                self._shown.clear()
                self.say(f"Viewers cannot {name} plans: unlock control first.")
                return
            value = event.target.value if hasattr(event.target, "value") else None
            self.ctx.run_operator(lambda: self._act(act, value))

        return callback

    def _act(self, act: Callable[[Any], None], value: Any) -> None:
        try:
            act(value)
        except EmulatorError as exc:
            self.say(f"**Refused:** {exc}")

    def _choose(self, name: Any) -> None:
        if str(name) != self.desk.name and str(name) in self.desk.names:
            if str(name).endswith("(uploaded)"):
                self.say("Upload the file again to use it.")
                return
            self.desk.choose(str(name))

    def _upload(self, f: Any) -> None:
        self.desk.upload(str(f.name), bytes(f.content))

    def _execute(self, _: Any) -> None:
        refusal = self.desk.execute(self.client.client_id)
        self.say(f"**Refused:** {refusal}" if refusal else "Plan sent to the robot.")

    def _abort(self, _: Any) -> None:
        payload = {"role": "operator", "why": "operator pressed Abort"}
        self.ctx.sender.send("abort", self.client.client_id, payload)

    async def _on_timeline(self, event: viser.GuiEvent) -> None:
        """Scrubbing is viewing: any client poses its own ghost."""
        if event.client_id == self.client.client_id:
            self._pose_ghost(float(self.timeline.value))

    def say(self, text: str) -> None:
        self.message.content = text

    # ---------------------------------------------------------------- engine -> widgets
    def _pose_ghost(self, t_s: float) -> None:
        world = _shown_world(self.desk.preview)
        if world is None or len(world.trajectory.t_s) == 0:
            for h in self.ghost.values():
                h.visible = False
            return
        tr = world.trajectory
        i = int(np.clip(np.searchsorted(tr.t_s, t_s), 0, len(tr.t_s) - 1))
        snap = self.ctx.snapshot()
        q_arm = snap.q_arm_rad if snap is not None else np.zeros(7)
        poses = self.poser.poses(
            q_arm,
            np.asarray(tr.q_limbs_rad[i]),
            np.asarray(tr.p_B_W[i]),
            np.asarray(tr.quat_W_B[i]),
        )
        with self.client.atomic():
            set_frames(self.ghost, poses)
            for h in self.ghost.values():
                h.visible = True

    def refresh(self) -> None:
        """Show the desk and the engine's plan status (call at the console's status rate)."""
        desk = self.desk
        is_op = self.ctx.roles.is_operator(self.client.client_id)
        if desk.version != self._version:
            self._version = desk.version
            names = tuple(desk.names or ["(none)"])
            if tuple(self.plan_dd.options) != names:
                self.plan_dd.options = names
            if desk.name in names:
                self.plan_dd.value = desk.name  # type: ignore[misc]  # viser: setter exists
            self.steps_md.content = steps_table(desk.plan) if desk.plan else "*No plan.*"
            pv = desk.preview
            if pv is not None:
                self.timeline.max = max(pv.duration_s, 0.01)
                self._chart_predicted(pv)
                self._pose_ghost(float(self.timeline.value))
            else:
                self._pose_ghost(-1.0)
        self._show(
            self.verdict_md,
            "content",
            verdict_text(desk.preview, desk.valid(), desk.busy, desk.error),
        )
        snap = self.ctx.snapshot()
        st = snap.plan if snap is not None else None
        running = st is not None and st.outcome is None
        for w in (self.plan_dd, self.upload, self.preview_btn):
            self._show(w, "disabled", not is_op or desk.busy)
        self._show(self.execute_btn, "disabled", not (is_op and desk.go() and not running))
        self._show(self.abort_btn, "disabled", not (is_op and running))
        self._show(self.status_md, "content", status_text(st))
        self._chart_executed(st)
        self._advance_play()

    def _show(self, widget: Any, prop: str, value: Any) -> None:
        """Set a widget's property only when it changes (each set is a message to the
        browser)."""
        key = (id(widget), prop)
        if self._shown.get(key, object()) != value:
            self._shown[key] = value
            setattr(widget, prop, value)

    def _advance_play(self) -> None:
        now = time.monotonic()
        dt, self._play_t = now - self._play_t, now
        pv = self.desk.preview
        if not self.play.value or pv is None or dt > 1.0:
            return
        t = float(self.timeline.value) + dt
        self.timeline.value = 0.0 if t > pv.duration_s else t  # type: ignore[misc]  # viser: setter exists
        self._pose_ghost(float(self.timeline.value))

    def _chart_predicted(self, pv: PreviewResult) -> None:
        world = _shown_world(pv)
        if world is None or len(world.trajectory.t_s) < 2:
            return
        t = np.asarray(world.trajectory.t_s)
        z = np.asarray(world.trajectory.p_B_W)[:, 2]
        self.charts["predicted"].data = (t, z)

    def _chart_executed(self, st: PlanStatus | None) -> None:
        if st is None or len(st.executed) < 2 or len(st.executed) == self._chart_n:
            return
        self._chart_n = len(st.executed)
        ex, pr = st.executed, st.predicted
        t = ex[:, 0]
        self.charts["z"].data = (t, np.interp(t, pr[:, 0], pr[:, 1]), ex[:, 1])
        self.charts["vz"].data = (t, np.interp(t, pr[:, 0], pr[:, 2]), ex[:, 2])

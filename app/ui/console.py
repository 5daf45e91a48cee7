"""The web console: a viser server showing the engine's snapshots, sending its commands.

:func:`run_console` starts the server and one update thread. The thread polls the engine
handle (~100 Hz), poses the 3D scene (30 Hz), resends the plots (20 Hz) and refreshes the
status, safety banner, impact table, event log and every client's panel (5 Hz). The
console never calls into the rig: it talks to the engine only through
:class:`~app.engine.messages.Command` and :class:`~app.engine.messages.Snapshot`.

Safety around the operator: E-STOP is pinned for every client (:mod:`app.ui.safety_panel`);
operator actions run on a thread of their own; each client's messages are rate limited
(:mod:`app.ui.gate`); unlock tries back off per client; a takeover is announced to both
operators and logged; when the operator's connection drops a run pauses after
``console.operator_grace_s``; a websocket whose Origin is neither the served host nor in
``console.allowed_origins`` is closed before it gets a panel.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, Protocol

import mujoco
import viser

from app.config import Config
from app.engine.messages import Command, ControlParams, Reply, Snapshot
from app.model import mjcf
from app.ui import wire
from app.ui.commands import CommandSender
from app.ui.controls import ControlPanel
from app.ui.downloads import RECORDING_MARK, Downloads
from app.ui.gate import RateLimiter, UnlockThrottle, origin_allowed
from app.ui.plan_panel import PlanDesk, PlanPanel
from app.ui.plot_buffer import RollingWindow
from app.ui.plots import LivePlots
from app.ui.roles import Roles, TokenChoice, resolve_token
from app.ui.safety_panel import Colour, SafetyPanel
from app.ui.scene import TestbedScene
from app.ui.status import event_log, impact_table, status_text

log = logging.getLogger(__name__)
POLL_S, SCENE_S, PLOT_S, STATUS_S = 0.01, 1 / 30, 1 / 20, 0.2


class Engine(Protocol):
    """The methods of app.engine.process.EngineHandle the console uses."""

    def send(self, cmd: Command) -> object: ...
    def latest_snapshot(self) -> Snapshot | None: ...
    def replies(self) -> list[Reply]: ...
    def log_files(self) -> list[Path]: ...


class ConsoleServer:
    """A running console. ``port`` is the bound TCP port; ``stop()`` ends it."""

    def __init__(
        self,
        cfg: Config,
        engine: Engine,
        server: viser.ViserServer,
        token: TokenChoice,
        model: mujoco.MjModel,
    ) -> None:
        self.cfg, self.engine, self.server, self.token = cfg, engine, server, token
        self.roles = Roles(token.token)
        self.sender = CommandSender(engine)
        self.downloads = Downloads()
        wire.install()  # before any client connects: per-connection limit on the wire
        c = cfg.console
        self.gate = RateLimiter(c.client_rate_hz, burst=max(2.0 * c.client_rate_hz, 10.0))
        self.unlock = UnlockThrottle(c.unlock_backoff_s)
        self.operator_pool = ThreadPoolExecutor(1, thread_name_prefix="console-operator")
        """Operator actions run here, one at a time, behind no viewer's traffic."""
        self.panels: dict[int, ControlPanel] = {}
        self.plan_panels: dict[int, PlanPanel] = {}
        self._panels_lock = threading.Lock()
        self.model = model
        self._snap: Snapshot | None = None
        self._params: ControlParams = _config_params(cfg)
        self._operator_lost: tuple[int, float] | None = None
        """(client id, when) of an operator whose connection dropped, until the grace ends."""
        self.refused_origins: list[str] = []
        self.window = RollingWindow(10.0)
        server.gui.configure_theme(dark_mode=False, show_logo=False)
        self.status_md = server.gui.add_markdown("Waiting for the engine…", order=0.02)
        self.safety = SafetyPanel(server, self, self.operator_pool)
        self.scene = TestbedScene(server, model)
        self.plan_desk = PlanDesk(self)
        panel = server.gui.add_panel()
        with panel.add_tab("Live plots", viser.Icon.CHART_LINE):
            self.plots = LivePlots(server.gui, self.window)
        with panel.add_tab("Impacts", viser.Icon.TABLE):
            self.impacts_md = server.gui.add_markdown(impact_table([]))
        with panel.add_tab("Events", viser.Icon.LIST):
            self.events_md = server.gui.add_markdown(event_log([]))
        panel.dock_right()
        panel.set_width(440)
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="console-update", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.port}"

    def stop(self) -> None:
        """Stop the update thread and the web server (the engine is left running)."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.operator_pool.shutdown(wait=False, cancel_futures=True)
        self.plan_desk.close()
        self.server.stop()

    # ---------------------------------------------------------------- ConsoleContext
    def params(self) -> ControlParams:
        return self._params

    def snapshot(self) -> Snapshot | None:
        return self._snap

    def log_names(self) -> list[str]:
        """Names of the session logs; the one being written ends in RECORDING_MARK."""
        snap = self._snap
        live = Path(snap.log_path).name if snap is not None and snap.log_path else None
        return [
            p.name + (RECORDING_MARK if p.name == live else "") for p in self.engine.log_files()
        ]

    def log_path(self, label: str) -> Path | None:
        """The file of a download-list entry (None if the engine has no such log)."""
        name = label.removesuffix(RECORDING_MARK)
        return next((p for p in self.engine.log_files() if p.name == name), None)

    def set_ghost(self, show: bool) -> None:
        self.scene.show_ghost = show

    def ghost_shown(self) -> bool:
        return self.scene.show_ghost

    def on_role_change(self) -> None:
        for p in self._panel_list():
            p.refresh(force=True)

    def viewer_estop(self) -> bool:
        return self.cfg.console.viewer_estop

    def run_operator(self, fn: Callable[[], None]) -> None:
        """Run an operator action on the operator thread (errors are logged, not lost)."""
        self.operator_pool.submit(fn).add_done_callback(_log_failure)

    def notify(self, client_id: int, title: str, body: str, colour: Colour = "red") -> None:
        client = self.server.get_clients().get(client_id)
        if client is not None:
            client.add_notification(title, body, color=colour, auto_close_seconds=8.0)

    def log_event(self, client_id: int | None, kind: str, message: str) -> None:
        """A console notice (takeover, disconnect, refused unlock) for the session log."""
        payload = {"kind": kind, "message": message, "role": "console"}
        self.sender.send("log", -1 if client_id is None else client_id, payload)

    def try_claim(self, client_id: int, token: str) -> None:
        """An unlock try (operator thread): throttled per client; a takeover is announced
        to both clients and logged."""
        panel = self.panels.get(client_id)
        now = time.monotonic()
        wait = self.unlock.wait_s(client_id, now)
        if wait > 0.0:
            if panel is not None:
                panel.say(f"**Too many wrong tokens.** Try again in {wait:.0f} s.")
            return
        ok, before = self.roles.take(client_id, token)
        if not ok:
            wait = self.unlock.failed(client_id, now)
            n = self.unlock.failures(client_id)
            if panel is not None:
                panel.say(f"**Wrong token.** You remain a viewer (next try in {wait:.0f} s).")
            note = f"wrong operator token from client {client_id} (failure {n})"
            self.log_event(client_id, "console", note)
            return
        self.unlock.succeeded(client_id)
        self._operator_lost = None
        if panel is not None:
            panel.token.value = ""  # type: ignore[misc]  # viser: setter exists at runtime
        if before is not None and before != client_id:
            msg = f"client {client_id} took control from client {before}"
            if panel is not None:
                panel.say(f"Control unlocked: you took over from client {before}.")
            old = self.panels.get(before)
            if old is not None:
                old.say(f"**Client {client_id} took control.** You are a viewer now.")
            self.notify(before, "Control taken", f"Client {client_id} took control.", "orange")
            self.notify(client_id, "Took control", f"You took over from client {before}.", "orange")
        else:
            msg = f"client {client_id} unlocked control"
            if panel is not None:
                panel.say("Control unlocked.")
        self.log_event(client_id, "operator", msg)
        self.on_role_change()

    # ---------------------------------------------------------------- clients
    def _panel_list(self) -> list[ControlPanel]:
        with self._panels_lock:
            return list(self.panels.values())

    def _on_connect(self, client: viser.ClientHandle) -> None:
        if not self._origin_ok(client.client_id):
            return
        client.camera.position = (1.9, -1.3, 1.1)
        client.camera.look_at = (0.6, 0.0, 0.35)
        panel = ControlPanel(client, self, order=0.0)
        plan_panel = PlanPanel(client, self, self.plan_desk, self.model, order=0.15)
        with self._panels_lock:
            self.panels[client.client_id] = panel
            self.plan_panels[client.client_id] = plan_panel

    def _origin_ok(self, client_id: int) -> bool:
        """Check the websocket's Origin against its Host and console.allowed_origins;
        close the connection when it fails. viser has no handshake hook, so this reads
        the request from viser's connection table (private API) once the client connects;
        a refused client never gets a panel, so no control callback ever runs for it."""
        ws: Any = getattr(self.server, "_websock_server", None)
        conn = getattr(ws, "_live_connections", {}).get(client_id)
        request = getattr(conn, "request", None)
        if request is None:
            log.warning("console: no websocket request for client %s; Origin unchecked", client_id)
            return True
        origin = request.headers.get("Origin")
        host = request.headers.get("Host")
        if origin_allowed(origin, host, list(self.cfg.console.allowed_origins)):
            return True
        self.refused_origins.append(str(origin))
        log.warning("console: refused client %s from Origin %s (Host %s)", client_id, origin, host)
        loop = getattr(self.server, "_event_loop", None)
        if loop is not None and conn is not None:
            asyncio.run_coroutine_threadsafe(conn.close(1008, "origin not allowed"), loop)
        return False

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        cid = client.client_id
        with self._panels_lock:
            self.panels.pop(cid, None)
            self.plan_panels.pop(cid, None)
        self.gate.forget(cid)
        if self.roles.release(cid):
            self._operator_lost = (cid, time.monotonic())
            grace = self.cfg.console.operator_grace_s
            self.log_event(
                cid, "console", f"operator client {cid} disconnected (pause after {grace:g} s)"
            )
            self.on_role_change()

    def _check_presence(self, now: float) -> None:
        """Pause a run whose operator has been gone for the grace period."""
        lost = self._operator_lost
        if lost is None:
            return
        if self.roles.operator_id is not None:
            self._operator_lost = None  # someone took control again
            return
        cid, t = lost
        if now - t < self.cfg.console.operator_grace_s:
            return
        self._operator_lost = None
        if self._snap is not None and self._snap.running:
            reason = f"operator disconnected (client {cid}, {now - t:.1f} s)"
            self.sender.send("pause", cid, {"role": "console", "reason": reason})

    # ---------------------------------------------------------------- update loop
    def _loop(self) -> None:
        last = {"scene": 0.0, "plot": 0.0, "status": 0.0}
        fresh = False
        while not self._stop.wait(POLL_S):
            snap = self.engine.latest_snapshot()
            if snap is not None and snap is not self._snap:  # the handle repeats its newest
                self._snap, fresh = snap, True
                self._params = snap.params
                self.window.extend(snap.samples)
            self._route_replies()
            now = time.monotonic()
            self._check_presence(now)
            if fresh and now - last["scene"] >= SCENE_S:
                self.scene.update(self._snap)  # type: ignore[arg-type]
                last["scene"], fresh = now, False
            if now - last["plot"] >= PLOT_S:
                self.plots.update()
                last["plot"] = now
            if now - last["status"] >= STATUS_S:
                self._update_status()
                last["status"] = now

    def _route_replies(self) -> None:
        for r in self.sender.collect():
            if not r.reply.ok:
                with self._panels_lock:
                    panel = self.panels.get(r.client_id)
                    plan_panel = self.plan_panels.get(r.client_id)
                if panel is not None:
                    panel.refuse(r.reply.message or f"{r.command.kind} refused")
                if plan_panel is not None and r.command.kind in ("execute", "abort"):
                    plan_panel.say(f"**Refused:** {r.reply.message}")

    def _update_status(self) -> None:
        operator = self.roles.operator_id
        self.safety.update(self._snap, operator)
        if self._snap is not None:
            self.status_md.content = status_text(self._snap, operator is not None)
            self.impacts_md.content = impact_table(self._snap.impacts)
            self.events_md.content = event_log(self._snap.events)
        for p in self._panel_list():
            p.refresh()
        with self._panels_lock:
            plan_panels = list(self.plan_panels.values())
        for pp in plan_panels:
            try:
                pp.refresh()
            except Exception:  # a client's panel must not stop the update thread
                log.exception("console: plan panel refresh failed")


def _log_failure(fut: Future[None]) -> None:
    exc = fut.exception() if not fut.cancelled() else None
    if exc is not None:
        log.error("console: operator action failed", exc_info=exc)


def _config_params(cfg: Config) -> ControlParams:
    """The engine's parameters as the config sets them (shown until a snapshot arrives)."""
    c = cfg.controller
    return ControlParams(
        m=tuple(c.m),
        K=tuple(c.K),
        C=tuple(c.C),
        gravity_m_s2=c.gravity.g_m_s2,
        landing_velocity_m_s=cfg.experiment.landing_velocity_m_s,
        tilt_deg=cfg.surface.tilt_deg,
        friction=cfg.surface.friction,
        ramp_time_s=c.ramp_time_s,
    )


def run_console(
    cfg: Config,
    engine: Engine,
    host: str | None = None,
    port: int | None = None,
    token: str | None = None,
    model: mujoco.MjModel | None = None,
) -> ConsoleServer:
    """Start the console on ``host:port`` (defaults from ``cfg.console``).

    The operator token is ``token``, else $MGEMU_TOKEN, else ``cfg.console.operator_token``,
    else random (loopback only; see :func:`app.ui.roles.resolve_token`). Read it from the
    returned server's ``token.token`` to print it. The 3D view draws ``model``, by default
    the testbed's light geometry model (:func:`app.model.mjcf.geometry_model`: bodies, joints
    and geoms, no servos; the engine runs in its own process with its own model).
    """
    host = cfg.console.host if host is None else host
    port = cfg.console.port if port is None else port
    choice = resolve_token(host, token, cfg.console.operator_token)
    model = mjcf.geometry_model(cfg) if model is None else model
    server = viser.ViserServer(host=host, port=port, label="mgemu console", verbose=False)
    return ConsoleServer(cfg, engine, server, choice, model)

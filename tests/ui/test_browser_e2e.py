"""End to end in headless Chromium against the real engine process: connect, render,
unlock, change K, start, E-stop, and a viewer that cannot change K; a viewer's E-STOP
during a landing halts everything until the operator acknowledges and resets; the
operator's disconnect pauses a run."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from app.config import load
from app.ui.console import ConsoleServer, run_console
from tests._wait import BOUND_S, wait_until
from tests.ui.browser import ARGS, CHROMIUM, WAIT_MS, looks_rendered, pixels

pytestmark = [pytest.mark.browser, pytest.mark.realtime]
TOKEN = "e2e-token-42"


def make_engine(cfg, log_dir: Path):  # noqa: ANN001, ANN201 (the real handle, or its double)
    from app.engine.process import EngineHandle

    return EngineHandle(cfg, log_dir)


@pytest.fixture
def console(tmp_path: Path) -> Iterator[tuple[ConsoleServer, object]]:
    cfg = load("astro_landing")
    engine = make_engine(cfg, tmp_path)
    engine.start()
    con = run_console(cfg, engine, "127.0.0.1", 0, token=TOKEN)
    try:
        yield con, engine
    finally:
        con.stop()
        engine.close()


FROZEN_SNAPSHOTS = 10
"""Snapshots the engine publishes while a halt is checked for motion (events, not time)."""


def next_snapshots(con: ConsoleServer, n: int) -> list:  # type: ignore[type-arg]
    """The next ``n`` snapshots the console receives (distinct objects; polling may skip
    some, so at least ``n`` were published), event-bounded."""
    seen = [con.snapshot()]

    def more() -> bool:
        s = con.snapshot()
        if s is not seen[-1]:
            seen.append(s)
        return len(seen) > n

    wait_until(more, poll_s=0.002, what=f"{n} new snapshots from the engine")
    return seen[1:]


def by_label(page, text: str):  # noqa: ANN001, ANN201
    """The row of the viser widget labelled ``text`` (label and input side by side)."""
    label = page.locator("label", has_text=text).first
    return label.locator("xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]")


def k_of(con: ConsoleServer) -> list[float]:
    snap = con.snapshot()
    return [] if snap is None else list(snap.params.K)


def test_console_in_browsers(console: tuple[ConsoleServer, object], tmp_path: Path) -> None:
    """The operator page renders the testbed, unlocks, sets K, starts and E-stops the arm;
    a viewer's page cannot change K."""
    sync_api = pytest.importorskip("playwright.sync_api")
    con, engine = console
    wait_until(lambda: con.snapshot() is not None, what="a snapshot from the engine")
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        op = browser.new_context(viewport={"width": 1100, "height": 720}).new_page()
        op.set_default_timeout(WAIT_MS)  # a loaded CI machine
        op.goto(con.url)
        op.get_by_text("Unlock control").wait_for(timeout=WAIT_MS)
        # meshes arrive and render; a loaded machine may take a while (bounded wait)
        wait_until(
            lambda: looks_rendered(
                pixels(op.screenshot(path=str(tmp_path / "operator.png")))[120:650, 20:420]
            ),
            WAIT_MS / 1000,
            what="the 3D view to render (still blank)",
        )

        by_label(op, "Operator token").locator("input").fill(TOKEN)
        op.get_by_text("Unlock control").click()
        op.get_by_text("You are the operator").wait_for(timeout=WAIT_MS)

        track = by_label(op, "Stiffness K [N/m]").locator(".mantine-Slider-track")
        box = track.bounding_box()
        assert box is not None
        track.click(position={"x": 0.25 * box["width"], "y": box["height"] / 2})
        wait_until(lambda: k_of(con)[:1] and k_of(con)[0] > 100.0, what="K > 100 N/m at the engine")
        k_set = k_of(con)
        assert k_set[0] == k_set[1] == k_set[2] and k_set[3:] == [0.0, 0.0, 0.0]

        t0 = con.snapshot().t_s  # type: ignore[union-attr]
        op.get_by_role("button", name="Start").click()
        wait_until(
            lambda: con.snapshot().t_s > t0 + 0.5,  # type: ignore[union-attr]
            what=lambda: (
                f"sim time past {t0 + 0.5:.2f} s (stuck at {con.snapshot().t_s}; engine "  # type: ignore[union-attr]
                f"alive: {getattr(engine, 'alive', '?')}; sent "
                f"{[c.kind for c in con.sender.sent]}; "
                f"{[p.message.content for p in con.panels.values()]}; "
                f"loop {con.snapshot().loop_rate_hz:.0f} Hz)"  # type: ignore[union-attr]
            ),
        )

        op.get_by_role("button", name="EMERGENCY STOP").click()
        wait_until(lambda: con.snapshot().safety_state == "FAULT")  # type: ignore[union-attr]
        later = next_snapshots(con, 2 * FROZEN_SNAPSHOTS)[FROZEN_SNAPSHOTS:]  # braked by then
        q = np.array([s.q_arm_rad for s in later])
        assert np.abs(q - q[0]).max() < 1e-4, "the arm still moves after the E-stop"

        viewer = browser.new_context(viewport={"width": 1100, "height": 720}).new_page()
        viewer.set_default_timeout(WAIT_MS)  # a loaded CI machine
        viewer.goto(con.url)
        viewer.get_by_text("You are a viewer").wait_for(timeout=WAIT_MS)
        vtrack = by_label(viewer, "Stiffness K [N/m]").locator(".mantine-Slider-track")
        vbox = vtrack.bounding_box()
        assert vbox is not None
        vtrack.click(position={"x": 0.9 * vbox["width"], "y": vbox["height"] / 2}, force=True)
        # sentinel: the viewer's next message arrives after the click's (one websocket, in
        # order); then the operator pool runs a no-op after anything the click queued
        by_label(viewer, "Operator token").locator("input").fill("sentinel")
        wait_until(
            lambda: any(p.token.value == "sentinel" for p in con.panels.values()),
            what="the viewer's sentinel message",
        )
        con.operator_pool.submit(lambda: None).result(timeout=BOUND_S)
        assert k_of(con) == k_set
        browser.close()


def snap_of(con: ConsoleServer):  # noqa: ANN201
    snap = con.snapshot()
    assert snap is not None
    return snap


def velocity_chart_range(page, uuid: str):  # noqa: ANN001, ANN201
    """(x-scale min, max, first t, last t) of a uPlot chart in the page (viser testpoint)."""
    return page.evaluate(
        """(uuid) => {
            const tp = window.__viserTestpoints && window.__viserTestpoints.uplots;
            const c = tp && tp[uuid] && tp[uuid].chart;
            if (!c || !c.data || !c.data[0] || c.data[0].length < 2) return null;
            const t = c.data[0];
            return [c.scales.x.min, c.scales.x.max, t[0], t[t.length - 1]];
        }""",
        uuid,
    )


@pytest.fixture
def light_console(tmp_path: Path) -> Iterator[tuple[ConsoleServer, object]]:
    """The real engine process on the simulated rig, the console drawing the small test
    model (two software-rendered pages on a loaded machine stay responsive)."""
    import mujoco

    from tests.ui.tiny_model import tiny_testbed_xml

    cfg = load("astro_landing")
    engine = make_engine(cfg, tmp_path)
    engine.start()
    model = mujoco.MjModel.from_xml_string(tiny_testbed_xml(cfg.robot.limbs.count))
    con = run_console(cfg, engine, "127.0.0.1", 0, token=TOKEN, model=model)
    try:
        yield con, engine
    finally:
        con.stop()
        engine.close()


def test_viewer_estop_during_a_landing(light_console: tuple[ConsoleServer, object]) -> None:
    """A viewer's pinned E-STOP during a landing halts everything (the next snapshots
    show the same sim time); the banner turns FAULT; the operator acknowledges and resets;
    the Esc key stops too; the operator's disconnect pauses a run; the velocity chart of a
    page opened before Start spans its data."""
    sync_api = pytest.importorskip("playwright.sync_api")
    con, _engine = light_console
    wait_until(lambda: con.snapshot() is not None, what="a snapshot from the engine")
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        viewer = browser.new_context(viewport={"width": 1000, "height": 700}).new_page()
        viewer.set_default_timeout(WAIT_MS)  # a loaded CI machine
        viewer.goto(con.url)  # opened before Start
        viewer.get_by_text("You are a viewer").wait_for(timeout=WAIT_MS)
        op_ctx = browser.new_context(viewport={"width": 1000, "height": 700})
        op = op_ctx.new_page()
        op.set_default_timeout(WAIT_MS)  # a loaded CI machine
        op.goto(con.url)
        op.get_by_text("Unlock control").wait_for(timeout=WAIT_MS)
        by_label(op, "Operator token").locator("input").fill(TOKEN)
        op.get_by_text("Unlock control").click()
        op.get_by_text("You are the operator").wait_for(timeout=WAIT_MS)
        op.locator('[data-safety-state="IDLE"]').wait_for(timeout=WAIT_MS)

        op.get_by_role("button", name="Start").click()
        wait_until(lambda: snap_of(con).running)
        op.locator('[data-safety-state="RUNNING"]').wait_for(timeout=WAIT_MS)
        wait_until(lambda: snap_of(con).contact, 180.0, what="the landing (contact)")
        viewer.get_by_role("button", name="EMERGENCY STOP").click()
        wait_until(lambda: snap_of(con).safety_state == "FAULT")
        assert "(viewer)" in snap_of(con).safety_reason
        s0 = snap_of(con)
        for s1 in next_snapshots(con, FROZEN_SNAPSHOTS):
            assert s1.t_s == s0.t_s, "sim time moved after the E-STOP"
            assert s1.reference_p_B_W is not None
            np.testing.assert_array_equal(s1.reference_p_B_W, s0.reference_p_B_W)
        op.locator('[data-safety-state="FAULT"]').wait_for(timeout=WAIT_MS)
        viewer.locator('[data-safety-state="FAULT"]').wait_for(timeout=WAIT_MS)

        uuid = con.plots.handles[2]._impl.uuid  # the Fig. 8 velocity chart
        rng = velocity_chart_range(viewer, uuid)
        assert rng is not None, "no velocity chart data in the viewer's page"
        x_min, x_max, t_first, t_last = rng
        span = t_last - t_first
        assert x_min <= t_first + 0.05 * span and x_max >= t_last - 0.05 * span, rng
        assert x_max - x_min <= 1.5 * span, rng

        op.get_by_role("button", name="Reset").click()  # refused: not acknowledged
        op.get_by_text("Acknowledge fault", exact=False).first.wait_for(timeout=WAIT_MS)
        assert snap_of(con).safety_state == "FAULT"
        op.get_by_role("button", name="Acknowledge fault").click()
        wait_until(lambda: snap_of(con).safety_acknowledged)
        op.get_by_role("button", name="Reset").click()
        wait_until(lambda: snap_of(con).safety_state == "IDLE")
        op.locator('[data-safety-state="IDLE"]').wait_for(timeout=WAIT_MS)

        op.get_by_role("button", name="Start").click()
        wait_until(lambda: snap_of(con).running)
        viewer.locator("body").click(position={"x": 600, "y": 400})  # focus the 3D view
        viewer.keyboard.press("Escape")
        wait_until(lambda: snap_of(con).safety_state == "FAULT", what="FAULT after Esc")
        assert "(viewer)" in snap_of(con).safety_reason
        op.get_by_role("button", name="Acknowledge fault").click()
        wait_until(lambda: snap_of(con).safety_acknowledged)
        op.get_by_role("button", name="Reset").click()
        wait_until(lambda: snap_of(con).safety_state == "IDLE")

        op.get_by_role("button", name="Start").click()
        wait_until(lambda: snap_of(con).running)
        op_ctx.close()  # the operator's browser goes away
        wait_until(lambda: snap_of(con).safety_state == "PAUSED")
        assert "operator disconnected" in snap_of(con).safety_reason
        viewer.locator('[data-safety-state="PAUSED"]').wait_for(timeout=WAIT_MS)
        browser.close()

"""The Plan panel end to end in headless Chromium against the real engine process: the
operator uploads a plan, previews it, sees the verdict checklist, executes it through the
link, and the page's charts hold the predicted and the executed motion; a viewer sees the
verdict but cannot execute."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from app.config import load, with_values
from app.experiments.execute import PLAN_SUPPORT
from app.ui.console import ConsoleServer, run_console
from tests._wait import wait_until
from tests.ui.browser import ARGS, CHROMIUM
from tests.ui.raw_client import RawClient
from tests.ui.test_browser_e2e import TOKEN, by_label, snap_of

pytestmark = pytest.mark.browser
PLAN = Path(__file__).parents[1] / "experiments" / "data" / "quick_landing.yaml"


@pytest.fixture
def plan_console(tmp_path: Path) -> Iterator[ConsoleServer]:
    """The real engine process (with plan support, a 0.1 s link) and the console drawing
    the small test model."""
    import mujoco

    from app.engine.process import EngineHandle
    from tests.ui.tiny_model import tiny_testbed_xml

    cfg = with_values(load("astro_landing"), {"link.preset": "custom", "link.delay_s": 0.1})
    engine = EngineHandle(cfg, tmp_path, plan_support=PLAN_SUPPORT)
    engine.start()
    model = mujoco.MjModel.from_xml_string(tiny_testbed_xml(cfg.robot.limbs.count))
    con = run_console(cfg, engine, "127.0.0.1", 0, token=TOKEN, model=model)
    try:
        yield con
    finally:
        con.stop()
        engine.close()


def chart_data(page, uuid: str):  # noqa: ANN001, ANN201
    """The data arrays of a uPlot chart in the page (viser testpoint), or None."""
    return page.evaluate(
        """(uuid) => {
            const tp = window.__viserTestpoints && window.__viserTestpoints.uplots;
            const c = tp && tp[uuid] && tp[uuid].chart;
            return c && c.data ? c.data.map((s) => Array.from(s)) : null;
        }""",
        uuid,
    )


def test_preview_verdict_execute_and_plots(plan_console: ConsoleServer) -> None:
    """Upload -> Preview -> 'Verdict: GO' checklist -> Execute -> the run completes and
    the page's charts carry the predicted and the executed base height; a viewer's
    Execute does nothing."""
    sync_api = pytest.importorskip("playwright.sync_api")
    con = plan_console
    wait_until(lambda: con.snapshot() is not None, what="a snapshot from the engine")
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        op = browser.new_context(viewport={"width": 1100, "height": 900}).new_page()
        op.set_default_timeout(90_000)  # a loaded machine
        op.goto(con.url)
        op.get_by_text("Unlock control").wait_for()
        by_label(op, "Operator token").locator("input").fill(TOKEN)
        op.get_by_text("Unlock control").click()
        op.get_by_text("You are the operator").wait_for()

        op.locator("input[type=file]").first.set_input_files(str(PLAN))
        op.get_by_text("quick_landing", exact=False).first.wait_for()
        wait_until(
            lambda: con.plan_desk.plan is not None and con.plan_desk.plan.name == "quick_landing",
            what="the uploaded plan on the desk",
        )
        op.get_by_text("crouch", exact=False).first.wait_for()  # the steps table

        op.get_by_role("button", name="Preview plan").click()
        op.get_by_text("Verdict: GO").wait_for(timeout=300_000)  # two worlds, a busy machine
        op.get_by_text("escape velocity", exact=False).first.wait_for()

        viewer = browser.new_context(viewport={"width": 1100, "height": 900}).new_page()
        viewer.set_default_timeout(90_000)
        viewer.goto(con.url)
        viewer.get_by_text("You are a viewer").wait_for()
        viewer.get_by_text("Verdict: GO").wait_for()  # viewers see the verdict
        assert viewer.get_by_role("button", name="Execute plan").is_disabled()
        # The server refuses a viewer's Execute even when crafted by hand (a disabled
        # button's callback still fires for a message sent on the wire).
        before = set(con.plan_panels)
        raw = RawClient(con.port)
        wait_until(lambda: set(con.plan_panels) - before, what="the raw client's panel")
        raw_panel = con.plan_panels[(set(con.plan_panels) - before).pop()]
        raw.set_value(raw_panel.execute_btn._impl.uuid, True)
        wait_until(
            lambda: "Viewers cannot execute plans" in raw_panel.message.content,
            what="the refusal of a viewer's Execute",
        )
        assert snap_of(con).plan is None, "a viewer executed"
        raw.close()

        panel = next(iter(p for c, p in con.plan_panels.items() if con.roles.is_operator(c)))
        pred = chart_data(op, panel.charts["predicted"]._impl.uuid)
        assert pred is not None and len(pred[0]) > 50, pred  # the predicted base height

        op.get_by_role("button", name="Execute plan").click()
        wait_until(lambda: snap_of(con).plan is not None, what="the plan executing")
        wait_until(
            lambda: snap_of(con).plan.outcome is not None,  # type: ignore[union-attr]
            timeout_s=300.0,
            what="the plan's outcome",
        )
        out = snap_of(con).plan.outcome  # type: ignore[union-attr]
        assert out.status == "completed", out.status
        op.get_by_text("quick_landing: completed", exact=False).first.wait_for()

        def executed() -> object:
            d = chart_data(op, panel.charts["z"]._impl.uuid)
            return d is not None and len(d) == 3 and len(d[0]) > 50 and d

        wait_until(executed, what="executed chart data in the page")
        t, z_pred, z_exec = chart_data(op, panel.charts["z"]._impl.uuid)
        assert max(abs(a - b) for a, b in zip(z_pred, z_exec, strict=True)) < 0.01
        assert t[-1] > 0.9  # the whole 1 s plan
        browser.close()

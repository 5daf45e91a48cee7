"""The interactive engine executing a plan: through the link (the run starts when begin
arrives, on the link's simulated clock), refused without a valid passing preview, and
aborted with the robot held and the reason logged."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest

from app import config
from app.engine.engine import Engine
from app.engine.messages import Command
from app.engine.plan_run import preview_key
from app.experiments.execute import PLAN_SUPPORT
from app.experiments.plans import load_plan
from app.experiments.preview import preview_plan
from app.recording.reader import read_log
from app.types.preview import PreviewResult

PLAN = Path(__file__).parents[1] / "experiments" / "data" / "quick_landing.yaml"
DELAY_S = 0.05


@pytest.fixture(scope="module")
def preview() -> PreviewResult:
    cfg = config.load()
    return preview_plan(load_plan(PLAN, cfg), cfg)


@pytest.fixture()
def engine(tmp_path: Path):  # noqa: ANN201
    cfg = config.load(
        values={"link.preset": "custom", "link.delay_s": DELAY_S, "loop.pacing": "free"}
    )
    eng = Engine(cfg, tmp_path, record=True, plan_support=PLAN_SUPPORT)
    yield eng
    eng.close()


def _payload(eng: Engine, preview: PreviewResult, **over: object) -> dict[str, object]:
    text = PLAN.read_text()
    c = eng._control_params()
    key = preview_key(text, c.m, c.K, c.C, c.tilt_deg, c.friction)
    p = {"plan": load_plan(PLAN, eng.cfg), "plan_yaml": text, "preview": preview, "key": key}
    return {"client": 1, "role": "operator", **p, **over}


def test_the_run_starts_when_begin_arrives_and_completes(engine: Engine, preview) -> None:  # noqa: ANN001
    """The world stays IDLE for the link's delay (50 cycles of 1 ms), then runs the plan
    to its end; the outcome matches the preview and the log holds it."""
    r = engine.handle(Command("execute", _payload(engine, preview)))
    assert r.ok, r.message
    run = engine.plan_run
    assert run is not None and engine.state == "IDLE"
    waited = 0
    while not engine.tick():  # the tick begin arrives on starts the run and steps it
        assert engine.state == "IDLE"
        waited += 1
    assert waited == round(DELAY_S / engine.cfg.loop.dt)
    assert engine.state == "RUNNING" and run.state == "running"
    while run.active:
        engine.tick()
    out = run.outcome
    assert out is not None and out.status == "completed", out
    assert out.comparison["emulation"].position_m.max == 0.0  # a constant delay: as previewed
    snap = engine.snapshot()
    assert snap.plan is not None and snap.plan.outcome == out
    assert snap.plan.delayed is not None and snap.plan.live is not None
    assert snap.plan.delayed.t_s < snap.plan.live.t_s  # the operator's view is older
    log_path = engine.log_path
    engine.close()
    assert log_path is not None and "/preview/comparison" in read_log(log_path).topics


def test_execute_needs_a_valid_passing_preview(engine: Engine, preview) -> None:  # noqa: ANN001
    """A no-go preview, or one for other parameters (a changed K), is refused."""
    no_go = msgspec.structs.replace(preview, verdict="no-go")
    r = engine.handle(Command("execute", _payload(engine, preview) | {"preview": no_go}))
    assert not r.ok and "no passing preview" in r.message
    stale = _payload(engine, preview)
    assert engine.handle(Command("set_params", {"K": [10.0, 10.0, 10.0, 0, 0, 0]})).ok
    r = engine.handle(Command("execute", stale))
    assert not r.ok and "parameters changed" in r.message
    assert engine.plan_run is None


def test_abort_stops_the_plan_and_holds_the_robot(engine: Engine, preview) -> None:  # noqa: ANN001
    """Abort mid-run: the plan ends 'aborted: why', safety PAUSED (the arm holds), the
    world no longer moves, and the session log has the reason."""
    assert engine.handle(Command("execute", _payload(engine, preview))).ok
    run = engine.plan_run
    assert run is not None
    while engine.session.t_s < 0.2:
        engine.tick()
    r = engine.handle(Command("abort", {"client": 1, "role": "operator", "why": "test"}))
    assert r.ok, r.message
    assert run.outcome is not None and run.outcome.status.startswith("aborted: test")
    assert engine.state == "PAUSED"
    t = engine.session.t_s
    for _ in range(5):
        assert not engine.tick()
    assert engine.session.t_s == t
    assert any("aborted: test" in e.message for e in engine.session.events)
    assert not engine.handle(Command("abort", {})).ok  # nothing left to abort


def test_a_rig_without_limb_servos_refuses_plans(tmp_path: Path, preview) -> None:  # noqa: ANN001
    """The kinematic rig (as the hardware rigs) drives no limbs: execute says so."""
    cfg = config.load(values={"rig": "kinematic"})
    eng = Engine(cfg, tmp_path, record=False, plan_support=PLAN_SUPPORT)
    try:
        r = eng.handle(Command("execute", _payload(eng, preview)))
        assert not r.ok and "not supported on the 'kinematic' rig" in r.message
        assert eng.plan_run is None
    finally:
        eng.close()

"""Executing a plan through the link: the lab link reproduces the preview exactly, a
jittered link moves each step by the difference of its delay and begin's, a no-go is
refused (exit 4), and the log holds the /preview/* channels and the plan (read back)."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import pytest
import yaml

from app import config, safe_yaml
from app.analysis.report import write_report
from app.cli import NO_GO_EXIT, main
from app.engine.plan_run import PlanOutcome
from app.experiments.execute import NoGo, execute_plan
from app.experiments.plans import load_plan, plan_from_data, plan_path
from app.experiments.preview import preview_plan
from app.recording import channels as ch
from app.recording.reader import read_log
from app.types.preview import PreviewResult

PLAN = Path(__file__).parent / "data" / "quick_landing.yaml"
CFG = config.load()


@pytest.fixture(scope="module")
def preview() -> PreviewResult:
    return preview_plan(load_plan(PLAN, CFG), CFG)


def _execute(cfg: config.Config, preview: PreviewResult, out: Path | None) -> PlanOutcome:
    outcome, _, state = execute_plan(load_plan(PLAN, cfg), PLAN.read_text(), cfg, out, preview)
    if out is not None:
        assert state is not None and state.complete, state
    return outcome


def test_a_lab_execution_is_its_emulation_preview_and_is_logged(
    preview: PreviewResult, tmp_path: Path
) -> None:
    """Zero delay: the executed motion is the emulation preview's, bit for bit (errors 0,
    same touchdown); the log has every /preview/* channel, the plan attachment, begin
    and both steps arrived with zero delay, and the comparison as written; the report
    has its predicted-vs-executed section and figure."""
    assert preview.verdict == "go"
    out = tmp_path / "lab.mcap"
    res = _execute(CFG, preview, out)
    assert res.status == "completed" and res.executed_verdict == "go"
    c = res.comparison["emulation"]
    assert c.position_m.max == 0.0 and c.velocity_m_s.max == 0.0
    assert c.touchdown.error_s == 0.0 and c.touchdown.predicted_s is not None
    assert c.velocity_after_touchdown.relative_error == 0.0
    assert res.step_start_delay_s == [0.0, 0.0]
    assert "reference" in res.comparison  # the µg world's prediction, compared too

    log = read_log(out)
    assert set(ch.PREVIEW_TOPICS) <= set(log.topics)
    assert log.attachments[ch.PLAN_ATTACHMENT].decode() == PLAN.read_text()
    link = log.series("/preview/link")
    arrived = [
        (k, s)
        for k, s, st in zip(link["kind"], link["step"], link["status"], strict=True)
        if st == "arrived"
    ]
    assert arrived == [("begin", -1), ("step", 0), ("step", 1)]
    assert (link["delay_s"] == 0.0).all()
    verdicts = log.series("/preview/verdict")
    assert list(verdicts["source"]) == ["preview", "executed"]
    comp = log.series("/preview/comparison")
    assert comp["status"][0] == "completed"
    assert comp["comparison.emulation.touchdown.error_s"][0] == 0.0
    err = log.series("/preview/error")
    assert len(err["t_s"]) >= 90 and float(err["position_error_m"].max()) == 0.0
    pred = log.series("/preview/predicted/emulation")
    assert len(pred["t_s"]) == len(preview.predicted["emulation"].trajectory.t_s)

    html = write_report([log], tmp_path / "report").read_text()  # mgemu report's section
    assert "quick_landing: predicted vs executed (completed)" in html
    assert (tmp_path / "report" / "plan_0.png").is_file()


def test_jitter_moves_each_step_by_its_delay_minus_begins(preview: PreviewResult) -> None:
    """delay 0.3 s + U(0, 0.08) s: the robot's run starts when begin arrives and each step
    starts late by (d_k - d_begin), to within one control cycle; the plan still completes."""
    cfg = config.with_values(
        CFG,
        {"link.preset": "custom", "link.delay_s": 0.3, "link.jitter_s": 0.08, "link.seed": 5},
    )
    res = _execute(cfg, preview, None)
    assert res.status == "completed"
    from app.control.link import Link, LinkParams

    link: Link[int] = Link(LinkParams(0.3, 0.08), seed=5)  # the same draws, in send order
    d = [link.send(0.0, i).delay_s for i in range(3)]  # begin, step 0, step 1
    dt = cfg.loop.dt
    for k, shift in enumerate(res.step_start_delay_s):
        assert shift is not None
        assert abs(shift - (d[k + 1] - d[0])) <= dt + 1e-12, (k, shift, d)
    assert any(abs(s or 0.0) > dt for s in res.step_start_delay_s)  # the jitter shows


def test_a_no_go_is_not_executed(tmp_path: Path) -> None:
    """A plan whose preview fails (contact force limit below what landing takes) raises
    NoGo before anything runs; ``mgemu execute`` exits 4 with the failing check."""
    text = PLAN.read_text() + "max_contact_force_N: 0.5\n"
    path = tmp_path / "no_go.yaml"
    path.write_text(text)
    plan = load_plan(path, CFG)
    pv = preview_plan(plan, CFG, emulation=False)
    assert pv.verdict == "no-go"
    out = tmp_path / "never.mcap"
    with pytest.raises(NoGo, match="contact force"):
        execute_plan(plan, text, CFG, out, pv)
    assert not out.exists()
    assert main(["execute", str(path), "--out", str(out), "--quiet"]) == NO_GO_EXIT
    assert not out.exists()


def test_the_outcome_is_json() -> None:
    """PlanOutcome goes to JSON (``mgemu execute --json``) and back."""
    out = PlanOutcome(
        "p",
        "completed",
        {"delay_s": 0.0, "jitter_s": 0.0, "loss": 0.0},
        "go",
        None,
        [],
        {},
        None,
        {},
        [],
        [],
        [None, 0.0],
    )
    back = msgspec.json.decode(msgspec.json.encode(out), type=PlanOutcome)
    assert back == out and math.isfinite(back.link["delay_s"])


def test_the_asteroid_links_jitter_moves_the_soft_landing_as_little_as_the_physics() -> None:
    """The shipped soft landing, cut to 2.5 s (touchdown ~1.53 s, lift-off ~1.69 s), over the
    asteroid link (2 s + U(0, 0.05) s, seed 0): the crouch starts 13 ms early. The
    free-floating reference lands at the same cycle whether the crouch starts on time or
    13 ms late (the physics does not move). The execution stays within 5 ms and 1 % of
    its own emulation preview (the force predictor's per-sample noise gate made it
    +18 ms, 1.4 %: app.control.delay_compensation) and within 20 ms and 5 % of the
    reference."""
    data = safe_yaml.read_file(plan_path("soft_landing"))
    data["horizon_s"] = 2.5
    data["steps"][1]["hold_s"] = 2.1
    plan = plan_from_data(data, CFG, "soft_landing (2.5 s)")
    late_steps = [{"hold_s": 0.013}, data["steps"][0], {"hold_s": 2.087}]
    late = plan_from_data({**data, "steps": late_steps}, CFG)
    pv = preview_plan(plan, CFG)
    td_ref = pv.predicted["reference"].events.touchdown_s
    assert td_ref is not None
    assert preview_plan(late, CFG, emulation=False).predicted["reference"].events == (
        pv.predicted["reference"].events
    )
    cfg = config.with_values(CFG, {"link.preset": "asteroid"})
    res, _, _ = execute_plan(plan, yaml.safe_dump(data), cfg, None, pv)
    assert res.status == "completed"
    assert res.step_start_delay_s[0] == pytest.approx(-0.013, abs=1e-9)
    own, ref = res.comparison["emulation"], res.comparison["reference"]
    assert own.touchdown.error_s is not None and abs(own.touchdown.error_s) <= 0.005
    assert own.velocity_after_touchdown.relative_error <= 0.01
    assert ref.touchdown.error_s is not None and abs(ref.touchdown.error_s) <= 0.020
    assert ref.velocity_after_touchdown.relative_error <= 0.05

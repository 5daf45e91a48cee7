"""mgemu check-bridge: the fake arm passes every rule; each wrong bridge fails its rule by
name (real UDP on 127.0.0.1)."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path

import pytest

from app import cli
from app.hardware import conformance
from app.hardware.conformance import RULES, check_bridge, parse_address
from app.hardware.fake_arm import FakeArm

from ._wrong_bridges import Q0, WRONG_BRIDGES

pytestmark = pytest.mark.realtime

DOC = Path(__file__).resolve().parents[2] / "docs" / "arm_bridge_protocol.md"


@pytest.fixture
def fake() -> Iterator[FakeArm]:
    arm = FakeArm(Q0).start()
    yield arm
    arm.stop()


def _failed(results: list[conformance.RuleResult]) -> dict[str, str]:
    return {r.rule: r.detail for r in results if r.outcome == "FAIL"}


def test_the_fake_arm_passes_every_rule(fake: FakeArm) -> None:
    """Against the reference fake arm every rule passes, the E-STOP rule included."""
    results = check_bridge(fake.host, fake.command_port, press_estop=fake.press_estop)
    assert [r.rule for r in results] == list(RULES)
    assert all(r.outcome == "PASS" for r in results), conformance.format_results(results)
    assert fake.owner == 0  # the check ended its sessions


def test_cli_check_bridge_passes_against_the_fake(
    fake: FakeArm, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """`mgemu check-bridge HOST:PORT --estop` prints PASS for every rule and exits 0; the
    operator's prompts press and free the fake's E-STOP."""
    monkeypatch.setattr(
        conformance, "terminal_operator", lambda msg: fake.press_estop(msg.startswith("Press"))
    )
    rc = cli.main(["check-bridge", f"{fake.host}:{fake.command_port}", "--estop"])
    out = capsys.readouterr().out
    assert rc == 0, out
    for rule in RULES:
        assert re.search(rf"^PASS  {re.escape(rule)} ", out, re.M), out
    assert f"{len(RULES)} passed, 0 failed, 0 skipped" in out


def test_cli_json_and_skipped_estop(fake: FakeArm, capsys: pytest.CaptureFixture[str]) -> None:
    """Without --estop the E-STOP rule is skipped (not failed) and --json lists every rule."""
    rc = cli.main(["check-bridge", f"{fake.host}:{fake.command_port}", "--json"])
    rows = json.loads(capsys.readouterr().out)
    assert rc == 0
    outcome = {r["rule"]: r["outcome"] for r in rows}
    assert outcome.pop("estop") == "SKIP" and set(outcome.values()) == {"PASS"}


@pytest.mark.parametrize("rule", sorted(WRONG_BRIDGES))
def test_a_wrong_bridge_fails_its_rule_by_name(rule: str) -> None:
    """Each deliberately wrong bridge fails exactly the rule it breaks, and check-bridge
    names it."""
    arm = WRONG_BRIDGES[rule](Q0).start()
    try:
        results = check_bridge(arm.host, arm.command_port, press_estop=arm.press_estop)
    finally:
        arm.stop()
    assert set(_failed(results)) == {rule}, conformance.format_results(results)


def test_wrong_bridges_say_what_they_saw() -> None:
    """The failing rule's text says what went wrong in the protocol's words."""
    arm = WRONG_BRIDGES["reconnect"](Q0).start()
    try:
        detail = _failed(check_bridge(arm.host, arm.command_port))["reconnect"]
    finally:
        arm.stop()
    assert "HELLO seq 1" in detail and "seq check afresh with every session" in detail
    arm = WRONG_BRIDGES["state-source"](Q0).start()
    try:
        detail = _failed(check_bridge(arm.host, arm.command_port))["state-source"]
    finally:
        arm.stop()
    assert "from the socket commands arrive on" in detail


def test_nothing_listening_fails_hello_and_skips_the_rest() -> None:
    """With no bridge at the address, hello fails and every other rule is skipped."""
    arm = FakeArm(Q0).start()
    port = arm.command_port
    arm.stop()
    results = check_bridge("127.0.0.1", port)
    assert _failed(results).keys() == {"hello"}
    assert {r.outcome for r in results if r.rule != "hello"} == {"SKIP"}


def test_bad_address_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    """A malformed HOST:PORT is a user error (exit 2, one line), not a traceback."""
    with pytest.raises(Exception, match="HOST:PORT"):
        parse_address("localhost")
    assert cli.main(["check-bridge", "localhost:99999"]) == 2
    assert "HOST:PORT" in capsys.readouterr().err


def test_the_doc_lists_every_rule() -> None:
    """The conformance checklist in the protocol document names exactly the rules run."""
    text = DOC.read_text()
    table = text[text.index("## Conformance checklist") :]
    listed = re.findall(r"^\| `([a-z-]+)` \|", table, re.M)
    assert listed == list(RULES)

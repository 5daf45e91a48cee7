"""``mgemu check-bridge HOST:PORT``: a scripted session that checks an arm bridge against
docs/arm_bridge_protocol.md, rule by rule, and says PASS, FAIL (with what it saw) or SKIP.

A lab runs it against its own bridge before the first experiment. Motion is minimal: the
checker commands at most 0.005 rad/s on joint 7 (W2) for a few servo cycles at a time
(well under 0.01 deg in all), and otherwise keeps the arm braked or holding. Keep the
E-STOP within reach all the same. The ``estop`` rule needs an operator at the arm
(``--estop``); without one it is skipped.

Everything is measured in the bridge's own units where it can be: cycles are counted in
state seqs and durations in the bridge's clock t_arm, so a loaded host does not make a
good bridge fail. Host-side waits are generous deadlines, never timings.

Modules: :mod:`.rules` (the rules, outcomes), :mod:`.probe` (the client socket),
:mod:`.session` (opening, releasing, braking), :mod:`.stream_rules` and
:mod:`.command_rules` (the checks), :mod:`.checker` (running them in order).
"""

from app.hardware.conformance.checker import Checker, check_bridge, terminal_operator
from app.hardware.conformance.command_rules import CommandRules
from app.hardware.conformance.probe import Probe, Rx, parse_address
from app.hardware.conformance.rules import (
    ANSWER_S,
    RULES,
    STREAM_SAMPLE,
    TINY_QD_RAD_S,
    Fail,
    Outcome,
    RuleResult,
    Skip,
    format_results,
)
from app.hardware.conformance.session import BridgeSession
from app.hardware.conformance.stream_rules import StreamRules

__all__ = [
    "ANSWER_S",
    "RULES",
    "STREAM_SAMPLE",
    "TINY_QD_RAD_S",
    "BridgeSession",
    "Checker",
    "CommandRules",
    "Fail",
    "Outcome",
    "Probe",
    "RuleResult",
    "Rx",
    "Skip",
    "StreamRules",
    "check_bridge",
    "format_results",
    "parse_address",
    "terminal_operator",
]

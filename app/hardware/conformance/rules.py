"""The rules ``mgemu check-bridge`` checks (docs/arm_bridge_protocol.md) and their outcomes."""

from __future__ import annotations

from typing import Literal, NamedTuple

from app.hardware.arm_bridge import (
    LEASE_S,
)

RULES: dict[str, str] = {
    "hello": "HELLO opens a session: states with the session's nonce start flowing",
    "state-source": "every state comes from the command port (HOST:PORT)",
    "state-format": "states are 148-byte version-2 datagrams, kind 0x81, flags 0, finite fields",
    "starts-braked": "a new session starts braked",
    "state-rate": "one state per 2 ms servo cycle (bridge clock t_arm)",
    "state-seq": "the state seq goes up by 1 per state and never restarts within a session",
    "ack": "a command is acknowledged (ack_seq = its seq) in the next states",
    "release": "RELEASE releases the brakes and clears the latched bits (status 0)",
    "watchdog": "after a VELOCITY, 3 servo cycles without one brake (BRAKED|WATCHDOG)",
    "stop-holds": "STOP holds the arm and disarms the watchdog",
    "brake-latches": "BRAKE latches through STOP, PING and VELOCITY until RELEASE",
    "braked-velocity": "a VELOCITY while braked is acknowledged and discarded, not validated",
    "stale-seq": "a command whose seq is not newer than the last one is ignored",
    "rejected-velocity": "a non-finite VELOCITY is acknowledged and brakes (BAD_COMMAND)",
    "bad-datagrams": "malformed datagrams are ignored (not acknowledged, no effect)",
    "foreign-session": "another nonce is refused with a notice and cannot move or release the arm",
    "estop": "the E-STOP brakes; RELEASE is refused while it is held; BRAKED stays after it",
    "lease": f"a session quiet for {LEASE_S:g} s ends: BRAKED|HOST_LOST, then notices",
    "reconnect": "a new session (new nonce, seq from 1) on the same port is accepted",
    "bye": "BYE brakes and ends the session (notice, nonce 0); a new port can then connect",
}


TINY_QD_RAD_S = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.005)
"""The only motion the checker commands: joint 7 at 0.005 rad/s, a few cycles at a time."""


ANSWER_S = 1.0
"""Generous host-side deadline for an answer [s] (a good bridge answers within 2 ms)."""


STREAM_SAMPLE = 100
"""States collected for the format, rate and source rules (0.2 s)."""


Outcome = Literal["PASS", "FAIL", "SKIP"]


class RuleResult(NamedTuple):
    rule: str
    outcome: Outcome
    detail: str


class Fail(Exception):
    """A rule's check failed (the message says what was seen)."""


class Skip(Exception):
    """A rule could not run (the message says why)."""


def format_results(results: list[RuleResult]) -> str:
    """One line per rule, then a count."""
    w = max(len(r.rule) for r in results)
    lines = [f"{r.outcome:4s}  {r.rule:{w}s}  {r.detail}" for r in results]
    n = {o: sum(r.outcome == o for r in results) for o in ("PASS", "FAIL", "SKIP")}
    lines.append(f"{n['PASS']} passed, {n['FAIL']} failed, {n['SKIP']} skipped")
    return "\n".join(lines)

"""The scripted session: every rule in turn, each one's outcome recorded."""

from __future__ import annotations

from collections.abc import Callable

from app.errors import HardwareError
from app.hardware.conformance.command_rules import CommandRules
from app.hardware.conformance.rules import (
    RULES,
    Fail,
    RuleResult,
    Skip,
)
from app.hardware.conformance.stream_rules import StreamRules


class Checker(StreamRules, CommandRules):
    """The scripted session: run() -> one RuleResult per rule, in RULES order."""

    def run(self) -> list[RuleResult]:
        try:
            self._run_all()
        finally:
            self._leave()
            self.p.close()
        return [self.results.get(r, RuleResult(r, "SKIP", "not reached")) for r in RULES]

    def _run_all(self) -> None:
        if not self._rule("hello", self.hello):
            for name in RULES:
                self.results.setdefault(name, RuleResult(name, "SKIP", "no session (hello)"))
            return
        self.first_nonce = self.p.nonce
        self._collect_stream()
        with self.p.keepalive():  # the session lives through rules that wait and fail
            for name, fn in (
                ("state-source", self.state_source),
                ("state-format", self.state_format),
                ("starts-braked", self.starts_braked),
                ("state-rate", self.state_rate),
                ("ack", self.ack),
                ("release", self.release),
                ("stop-holds", self.stop_holds),
                ("brake-latches", self.brake_latches),
                ("braked-velocity", self.braked_velocity),
                ("stale-seq", self.stale_seq),
                ("rejected-velocity", self.rejected_velocity),
                ("bad-datagrams", self.bad_datagrams),
                ("foreign-session", self.foreign_session),
                ("estop", self.estop),
            ):
                self._rule(name, fn)
        # Quiet rules: the host must send nothing (watchdog, lease) or open sessions.
        for name, fn in (
            ("watchdog", self.watchdog),
            ("state-seq", self.state_seq),
            ("lease", self.lease),
            ("reconnect", self.reconnect),
        ):
            self._rule(name, fn)
        if self.results["reconnect"].outcome == "PASS":
            self._rule("bye", self.bye)
        else:
            self.results["bye"] = RuleResult("bye", "SKIP", "needs the reconnected session")

    def _rule(self, name: str, fn: Callable[[], str]) -> bool:
        try:
            detail = fn()
        except Fail as exc:
            self.results[name] = RuleResult(name, "FAIL", str(exc))
            return False
        except Skip as exc:
            self.results[name] = RuleResult(name, "SKIP", str(exc))
            return True
        except (HardwareError, OSError) as exc:
            self.results[name] = RuleResult(name, "FAIL", f"error: {exc}")
            return False
        self.results[name] = RuleResult(name, "PASS", detail)
        return True


def check_bridge(
    host: str,
    port: int,
    press_estop: Callable[[bool], None] | None = None,
    operator: Callable[[str], None] | None = None,
) -> list[RuleResult]:
    """Run every rule against the bridge at host:port (see :class:`Checker`)."""
    return Checker(host, port, press_estop, operator).run()


def terminal_operator(message: str) -> None:
    """Ask the person at the terminal to act (the --estop rule)."""
    input(f"\n>>> {message} ")

"""The checker's session with the bridge: opening it, releasing and braking, the E-STOP."""

from __future__ import annotations

import contextlib
import socket
import time
from collections.abc import Callable

from app.errors import ConfigError
from app.hardware.arm_bridge import (
    BRAKED,
    KIND_BRAKE,
    KIND_BYE,
    KIND_HELLO,
    KIND_RELEASE,
    LEASE_S,
    RETRY_S,
    SERVO_PERIOD_S,
    ArmStatePacket,
    describe_status,
    live_condition,
)
from app.hardware.conformance.probe import Probe
from app.hardware.conformance.rules import (
    ANSWER_S,
    STREAM_SAMPLE,
    Fail,
    RuleResult,
)


class BridgeSession:
    """A session with the bridge under check and the steps every rule uses."""

    def __init__(
        self,
        host: str,
        port: int,
        press_estop: Callable[[bool], None] | None = None,
        operator: Callable[[str], None] | None = None,
    ) -> None:
        """press_estop(pressed): presses / frees the E-STOP (a fake's, in tests).
        operator(message): asks a person to act and returns when they did (--estop)."""
        try:
            ip = socket.gethostbyname(host)
        except OSError as exc:
            raise ConfigError(f"cannot resolve the bridge host {host!r}: {exc}") from None
        self.addr = (ip, port)
        self.where = f"{host}:{port}"
        self.press_estop, self.operator = press_estop, operator
        self.p = Probe(self.addr)
        self.results: dict[str, RuleResult] = {}
        self.first_nonce = 0

    def _leave(self) -> None:
        """End the open session, if any (BYE brakes the arm)."""
        with contextlib.suppress(OSError):
            self.p.send(KIND_BYE)

    def _open_session(self, p: Probe) -> ArmStatePacket:
        """HELLO (again every RETRY_S) until a state of p's session arrives."""
        t0 = time.monotonic()
        owner = None
        while True:
            p.send(KIND_HELLO)
            r = p.until(lambda r: r.state_of(p.nonce) is not None or r.notice is not None, RETRY_S)
            if r is not None and (st := r.state_of(p.nonce)) is not None:
                return st
            if r is not None and r.notice is not None:
                owner = r.notice.nonce
            limit = LEASE_S + 0.5 if owner else ANSWER_S
            if time.monotonic() - t0 >= limit:
                break
        if owner:
            raise Fail(
                f"the bridge is in use by another session (nonce 0x{owner:016X}); end it "
                "(or wait for its lease to run out) and run the check again"
            )
        hint = f"; {len(p.rx)} other datagrams arrived" if p.rx else ""
        raise Fail(f"no state of the session within {ANSWER_S:g} s after HELLO{hint}")

    def _release(self) -> int:
        """RELEASE and check status 0; returns its seq."""
        seq = self.p.send(KIND_RELEASE)
        st = self.p.acking(seq, "RELEASE")
        if st.status != 0:
            why = live_condition(st.status) or "no live condition reported"
            raise Fail(
                "could not release the brakes before this rule: status "
                f"{describe_status(st.status)} ({why})"
            )
        return seq

    def _brake(self) -> int:
        seq = self.p.send(KIND_BRAKE)
        st = self.p.acking(seq, "BRAKE")
        if not st.status & BRAKED:
            raise Fail(f"BRAKE acknowledged but not braked: status {describe_status(st.status)}")
        return seq

    def _collect_stream(self) -> None:
        p = self.p
        p.state(lambda s: len(p.states()) >= STREAM_SAMPLE, 2.0 + STREAM_SAMPLE * SERVO_PERIOD_S)

    def _act(self, pressed: bool, message: str) -> None:
        if self.press_estop is not None:
            self.press_estop(pressed)
        else:
            assert self.operator is not None
            self.operator(message)

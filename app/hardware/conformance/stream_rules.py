"""Rules on the state stream and on sessions: hello, source, format, rate, seq, lease,
reconnect, bye."""

from __future__ import annotations

import math
import struct
import time

from app.hardware.arm_bridge import (
    BRAKED,
    HOST_LOST,
    KIND_BYE,
    KIND_PING,
    KIND_RELEASE,
    KIND_STOP,
    KNOWN_BITS,
    LEASE_S,
    SERVO_PERIOD_S,
    describe_status,
    is_newer,
    non_finite,
)
from app.hardware.conformance.probe import Probe
from app.hardware.conformance.rules import (
    ANSWER_S,
    STREAM_SAMPLE,
    Fail,
)
from app.hardware.conformance.session import BridgeSession


class StreamRules(BridgeSession):
    """Rules read from the states received and from opening and ending sessions."""

    def hello(self) -> str:
        t0 = time.monotonic()
        st = self._open_session(self.p)
        q_deg = ", ".join(f"{math.degrees(x):.1f}" for x in st.q_rad)
        return (
            f"answered in {1000 * (time.monotonic() - t0):.1f} ms (first state seq {st.seq}; "
            f"pose q = [{q_deg}] deg)"
        )

    def state_source(self) -> str:
        srcs: dict[tuple[str, int], int] = {}
        for r in self.p.rx:
            if r.packet is not None:
                srcs[r.src] = srcs.get(r.src, 0) + 1
        wrong = {s: n for s, n in srcs.items() if s != self.addr}
        if wrong:
            seen = ", ".join(f"{n} from {a}:{b}" for (a, b), n in wrong.items())
            raise Fail(
                f"states came from the wrong address ({seen}; {srcs.get(self.addr, 0)} from "
                f"{self.where}): send the state from the socket commands arrive on"
            )
        return f"all {srcs.get(self.addr, 0)} states came from {self.where}"

    def state_format(self) -> str:
        n = 0
        for r in self.p.rx:
            if r.error is not None:
                raise Fail(f"a datagram from {r.src[0]}:{r.src[1]} is not a state: {r.error}")
            assert r.packet is not None
            flags = struct.unpack_from(">H", r.raw, 6)[0]
            if flags != 0:
                raise Fail(f"state seq {r.packet.seq} has flags 0x{flags:04X}, expected 0")
            bad = non_finite(r.packet)
            if bad is not None:
                raise Fail(f"state seq {r.packet.seq} has non-finite values: {bad}")
            if r.packet.status & ~KNOWN_BITS:
                raise Fail(
                    f"state seq {r.packet.seq} sets reserved status bits 0x{r.packet.status:08X}"
                )
            n += 1
        return f"{n} well-formed states"

    def starts_braked(self) -> str:
        first = self.p.states()[0]
        if not first.status & BRAKED:
            raise Fail(f"the first state has status {describe_status(first.status)}, not BRAKED")
        return f"first state: {describe_status(first.status)}"

    def state_rate(self) -> str:
        s = self.p.states()
        if len(s) < 2:
            raise Fail(f"only {len(s)} states in {STREAM_SAMPLE * SERVO_PERIOD_S:g} s")
        a, b = s[0], s[-1]
        cycles = (b.seq - a.seq) % (1 << 32)
        if cycles == 0 or not b.t_arm_s > a.t_arm_s:
            raise Fail(f"t_arm did not advance ({a.t_arm_s} -> {b.t_arm_s} over {cycles} states)")
        period = (b.t_arm_s - a.t_arm_s) / cycles
        if not 0.9 * SERVO_PERIOD_S <= period <= 1.1 * SERVO_PERIOD_S:
            raise Fail(
                f"{1000 * period:.3f} ms per state on the bridge clock, "
                f"expected {1000 * SERVO_PERIOD_S:g} ms"
            )
        return f"{1000 * period:.3f} ms per state over {cycles} states (bridge clock)"

    def state_seq(self) -> str:
        total_gaps = 0
        n = 0
        for nonce in {self.first_nonce, self.p.nonce}:
            s = self.p.states(nonce)
            for a, b in zip(s, s[1:], strict=False):
                if not is_newer(b.seq, a.seq):
                    raise Fail(f"the state seq went from {a.seq} to {b.seq} within a session")
                total_gaps += (b.seq - a.seq) % (1 << 32) - 1
            n += len(s)
        return f"{n} states in order, {total_gaps} lost"

    def lease(self) -> str:
        p = self.p
        self._release()
        st = p.acking(p.send(KIND_STOP), "STOP")
        lost = p.state(lambda s: bool(s.status & HOST_LOST), 2 * LEASE_S + ANSWER_S)
        if lost is None:
            raise Fail(f"no HOST_LOST within {2 * LEASE_S:g} s of silence")
        dt = lost.t_arm_s - st.t_arm_s
        if not LEASE_S - 2 * SERVO_PERIOD_S <= dt <= 1.5 * LEASE_S:
            raise Fail(
                f"HOST_LOST {1000 * dt:.0f} ms after the last datagram, expected {LEASE_S:g} s"
            )
        if lost.status & BRAKED == 0:
            raise Fail(f"HOST_LOST without BRAKED: {describe_status(lost.status)}")
        p.send(KIND_PING)
        r = p.until(lambda r: r.notice is not None)
        if r is None or r.notice is None or r.notice.nonce != 0:
            raise Fail("after HOST_LOST the session went on (a PING got no notice with nonce 0)")
        return (
            f"BRAKED|HOST_LOST {1000 * dt:.0f} ms after the last datagram (bridge clock); "
            "session ended"
        )

    def reconnect(self) -> str:
        p = self.p
        p.new_session()
        try:
            first = self._open_session(p)
        except Fail as exc:
            raise Fail(
                f"a new session (new nonce, HELLO seq 1) from the same port got no answer: {exc}."
                " The bridge must start the seq check afresh with every session"
            ) from None
        if not first.status & BRAKED:
            raise Fail(
                f"the new session's first state is {describe_status(first.status)}, not braked"
            )
        if first.seq > 10:
            raise Fail(f"the new session's state seq started at {first.seq}, expected 1")
        seq = p.send(KIND_RELEASE)
        st = p.acking(seq, "the new session's RELEASE")
        if st.status != 0:
            raise Fail(f"the new session's RELEASE (seq {seq}) left {describe_status(st.status)}")
        return f"HELLO seq 1 accepted, first state {describe_status(first.status)} seq {first.seq}"

    def bye(self) -> str:
        p = self.p
        seq = p.send(KIND_BYE)
        r = p.until(lambda r: r.notice is not None)
        if r is None or r.notice is None:
            raise Fail("BYE got no notice")
        if r.notice.nonce != 0 or r.notice.ack_seq != seq:
            raise Fail(
                f"BYE's notice has nonce 0x{r.notice.nonce:X} and ack_seq {r.notice.ack_seq}, "
                f"expected 0 and {seq}"
            )
        q = Probe(self.addr)
        try:
            first = self._open_session(q)
            if not first.status & BRAKED:
                raise Fail(f"after BYE the next session starts {describe_status(first.status)}")
            q.send(KIND_BYE)
            q.until(lambda r: r.notice is not None)
        finally:
            q.close()
        return "notice with nonce 0; a session from a new port then opened, braked"

"""Rules on commands: acknowledgement, release, watchdog, stop, brake, bad input, foreign
sessions, the E-STOP."""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable

from app.hardware.arm_bridge import (
    BAD_COMMAND,
    BRAKED,
    ESTOP,
    KIND_BRAKE,
    KIND_BYE,
    KIND_HELLO,
    KIND_PING,
    KIND_RELEASE,
    KIND_STOP,
    KIND_VELOCITY,
    MISSED_CYCLES_TO_BRAKE,
    WATCHDOG,
    ArmStatePacket,
    describe_status,
    is_newer,
    pack_command,
    pack_state,
)
from app.hardware.conformance.probe import Probe
from app.hardware.conformance.rules import (
    TINY_QD_RAD_S,
    Fail,
    Skip,
)
from app.hardware.conformance.session import BridgeSession


class CommandRules(BridgeSession):
    """Rules that send commands and check the states answering them."""

    def ack(self) -> str:
        p = self.p
        p.drain()
        t0 = time.monotonic()
        seq = p.send(KIND_PING)
        st = p.acking(seq, "PING")
        if is_newer(st.ack_seq, p.seq):
            raise Fail(f"PING seq {seq} answered with ack_seq {st.ack_seq} (never sent)")
        return f"PING acknowledged ({1000 * (time.monotonic() - t0):.1f} ms round trip)"

    def release(self) -> str:
        self._release()
        return "status 0 in the state acknowledging RELEASE"

    def watchdog(self) -> str:
        p = self.p
        self._release()
        seq = p.send(KIND_VELOCITY, TINY_QD_RAD_S)
        st = p.acking(seq, "VELOCITY")
        if st.status != 0:
            raise Fail(f"a {TINY_QD_RAD_S[6]} rad/s VELOCITY braked: {describe_status(st.status)}")
        last = 50
        br = p.state(lambda s: bool(s.status & WATCHDOG) or (s.seq - st.seq) % (1 << 32) >= last)
        if br is None or not br.status & WATCHDOG:
            raise Fail(f"no WATCHDOG within {last} servo cycles after the last VELOCITY")
        k = (br.seq - st.seq) % (1 << 32)
        if not MISSED_CYCLES_TO_BRAKE - 1 <= k <= MISSED_CYCLES_TO_BRAKE + 1:
            raise Fail(
                f"braked {k} servo cycles after the state acknowledging the VELOCITY, "
                f"expected {MISSED_CYCLES_TO_BRAKE}"
            )
        if br.status != BRAKED | WATCHDOG or any(br.qd_rad_s):
            raise Fail(f"braked state: status {describe_status(br.status)}, qd {br.qd_rad_s}")
        return f"BRAKED|WATCHDOG {k} servo cycles after the last VELOCITY, qd 0"

    def stop_holds(self) -> str:
        p = self.p
        for _ in range(3):  # a host stalled >= 6 ms between the two datagrams: try again
            self._release()
            vel = pack_command(KIND_VELOCITY, p.next_seq(), p.nonce, TINY_QD_RAD_S)
            stop = p.next_seq()
            p.send_raw(vel)  # back to back: the watchdog must not fire in between
            p.send(KIND_STOP, seq=stop)
            st = p.acking(stop, "STOP")
            if not st.status & WATCHDOG:
                break
        hold = 25
        mark = len(p.rx)
        end = p.state(lambda s: (s.seq - st.seq) % (1 << 32) >= hold)
        seen = p.states(since=mark)
        if end is None:
            raise Fail(f"the state stream stopped after STOP ({len(seen)} states)")
        bad = [s for s in [st, *seen] if s.status != 0]
        if bad:
            raise Fail(
                f"status {describe_status(bad[0].status)} {(bad[0].seq - st.seq) % (1 << 32)} "
                "cycles after STOP: it must hold without a watchdog"
            )
        qd_max = max(abs(x) for s in seen for x in s.qd_rad_s)
        return f"held {hold} servo cycles after STOP with status 0 (|qd| <= {qd_max:.2g} rad/s)"

    def brake_latches(self) -> str:
        p = self.p
        self._release()
        self._brake()
        for kind, qd in ((KIND_STOP, None), (KIND_PING, None), (KIND_VELOCITY, (0.0,) * 7)):
            st = p.acking(p.send(kind, qd), "a command after BRAKE")
            if not st.status & BRAKED:
                raise Fail(f"a command of kind {kind} after BRAKE released the brakes")
        self._release()
        return "BRAKE held through STOP, PING and VELOCITY; RELEASE cleared it"

    def braked_velocity(self) -> str:
        p = self.p
        self._brake()
        nan = (math.nan,) + (0.0,) * 6
        st = p.acking(p.send(KIND_VELOCITY, nan), "VELOCITY while braked")
        if st.status & BAD_COMMAND:
            raise Fail("a VELOCITY while braked was validated (BAD_COMMAND); it must be discarded")
        if not st.status & BRAKED:
            raise Fail(
                f"a VELOCITY while braked changed the status to {describe_status(st.status)}"
            )
        self._release()
        return "acknowledged and discarded (no BAD_COMMAND)"

    def stale_seq(self) -> str:
        p = self.p
        r = self._release()
        b = self._brake()
        mark = len(p.rx)
        for old in (r, b):  # a replayed RELEASE: an older seq, then a duplicate one
            p.send(KIND_RELEASE, seq=old)
        st = p.acking(p.send(KIND_PING), "PING")
        if not st.status & BRAKED:
            raise Fail("a RELEASE with an old or duplicate seq was applied")
        if any(s.ack_seq == r for s in p.states(since=mark)):
            raise Fail(f"ack_seq went back to the old seq {r}")
        self._release()
        return "old and duplicate seqs ignored"

    def rejected_velocity(self) -> str:
        p = self.p
        for bad in ((math.nan,) + (0.0,) * 6, (0.0,) * 6 + (math.inf,)):
            self._release()
            st = p.acking(p.send(KIND_VELOCITY, bad), "a non-finite VELOCITY")
            if st.status & (BRAKED | BAD_COMMAND) != BRAKED | BAD_COMMAND:
                raise Fail(f"a non-finite VELOCITY gave status {describe_status(st.status)}")
        self._release()
        return "NaN and inf acknowledged, rejected with BRAKED|BAD_COMMAND"

    def bad_datagrams(self) -> str:
        p = self.p
        self._release()
        bad: dict[int, str] = {}
        z7 = (0.0,) * 7

        def brake(kind: int = KIND_BRAKE, nonce: int | None = None) -> tuple[int, bytes]:
            s = p.next_seq()
            return s, pack_command(kind, s, p.nonce if nonce is None else nonce)

        cases: list[tuple[str, Callable[[int, bytes], bytes]]] = [
            ("truncated", lambda s, d: d[:-1]),
            ("one byte too long", lambda s, d: d + b"\0"),
            ("wrong magic", lambda s, d: b"MGAX" + d[4:]),
            ("version 1", lambda s, d: struct.pack(">4sBBHI7d", b"MGAC", 1, 4, 0, s, *(0.0,) * 7)),
            ("version 3", lambda s, d: d[:4] + b"\x03" + d[5:]),
            ("unknown kind 7", lambda s, d: d[:5] + b"\x07" + d[6:]),
            ("a state", lambda s, d: pack_state(ArmStatePacket(s, p.nonce, s, 0, 0.0, z7, z7))),
        ]
        for label, make in cases:
            s, d = brake()
            bad[s] = label
            p.send_raw(make(s, d))
        s, d = brake(nonce=0)
        bad[s] = "nonce 0"
        p.send_raw(d)
        st = p.acking(p.send(KIND_PING), "PING")
        acked = {bad[x.ack_seq] for x in p.states() if x.ack_seq in bad}
        if acked or st.status != 0:
            what = ", ".join(sorted(acked)) or "one of them"
            raise Fail(
                f"a malformed BRAKE was acted on ({what}): status {describe_status(st.status)}"
            )
        return f"{len(bad)} malformed BRAKEs ignored ({', '.join(bad.values())})"

    def foreign_session(self) -> str:
        p = self.p
        self._release()
        self._brake()
        f = Probe(self.addr)
        try:
            base = p.skip(10)  # the foreign seqs below look newer to a nonce-blind bridge
            f.send(KIND_HELLO, seq=base + 1)
            r = f.until(lambda r: r.notice is not None)
            if r is None or r.notice is None:
                raise Fail("a HELLO from another nonce got no notice")
            if r.notice.nonce != p.nonce:
                raise Fail(f"the notice names owner 0x{r.notice.nonce:016X}, not our session")
            f.send(KIND_RELEASE, seq=base + 2)
            f.send(KIND_VELOCITY, TINY_QD_RAD_S, seq=base + 3)
            f.send(KIND_BYE, seq=base + 4)
            seq = p.send(KIND_PING)
            rr = p.until(lambda r: r.notice is not None or (
                (s := r.state_of(p.nonce)) is not None and s.ack_seq == seq
            ))  # fmt: skip
            if rr is None:
                raise Fail("our PING after the foreign datagrams was not acknowledged")
            if rr.notice is not None:
                raise Fail("a foreign BYE ended our session")
            st = rr.state_of(p.nonce)
            assert st is not None
            if not st.status & BRAKED:
                raise Fail("a RELEASE from another nonce released the brakes")
            f.drain()
            if any(x.state_of(f.nonce) is not None for x in f.rx):
                raise Fail("the bridge sent session states to the foreign sender")
        finally:
            f.close()
        self._release()
        return "refused with a notice naming our session; no effect on the arm"

    def estop(self) -> str:
        if self.press_estop is None and self.operator is None:
            raise Skip("needs an operator at the arm: run with --estop")
        p = self.p
        self._release()
        self._act(True, "Press and hold the E-STOP, then press Enter")
        st = p.state(lambda s: bool(s.status & ESTOP), 2.0)
        if st is None:
            raise Fail("no state with ESTOP within 2 s of pressing it")
        if not st.status & BRAKED:
            raise Fail(f"ESTOP without BRAKED: {describe_status(st.status)}")
        st = p.acking(p.send(KIND_RELEASE), "RELEASE while the E-STOP is held")
        if not st.status & BRAKED:
            raise Fail("RELEASE released the brakes while the E-STOP was held")
        self._act(False, "Release the E-STOP (keep the arm clear), then press Enter")
        st = p.state(lambda s: not s.status & ESTOP, 2.0)
        if st is None:
            raise Fail("ESTOP still reported 2 s after freeing it")
        if not st.status & BRAKED:
            raise Fail("BRAKED cleared with the E-STOP; it must stay latched until RELEASE")
        self._release()
        return "braked with ESTOP, RELEASE refused while held, BRAKED latched after it"

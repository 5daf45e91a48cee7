"""Arm bridge: the UDP protocol to the arm's servo computer (version 2) and its host side.

The protocol is specified in docs/arm_bridge_protocol.md (a lab implements the arm side
from that document alone); this module is its codec and the host-side driver
:class:`ArmBridge`. All fields are big-endian.

- Command, host -> bridge, 76 bytes ``>4sBBHIQ7d``: magic ``MGAC``, version 2, kind,
  flags 0, seq, session nonce, seven joint velocities [rad/s] (VELOCITY only, else 0).
- State, bridge -> host, 148 bytes ``>4sBBHIQIId7d7d``: magic ``MGAS``, version 2, kind
  0x81, flags 0, seq (0: a session notice), nonce, ack_seq, status, t_arm [s], seven joint
  angles [rad], seven joint velocities [rad/s].

A session is one :meth:`ArmBridge.start` .. :meth:`ArmBridge.close`: a fresh random nonce,
command seq from 1, HELLO to claim the bridge, BYE to end. The bridge obeys only the
session that claimed it.
"""

from __future__ import annotations

import logging
import math
import secrets
import socket
import struct
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from app.config import ARM_SERVO_PERIOD_S, ARM_WATCHDOG_CYCLES
from app.errors import HardwareError
from app.hardware.link_budget import ArmLinkBudget, ArmLinkStats, violation
from app.hardware.udp import LossWindow, datagrams_from
from app.types.rig import ArmState

if TYPE_CHECKING:
    from app.config import ArmBridgeConfig

log = logging.getLogger(__name__)

VERSION = 2
CMD_MAGIC, STATE_MAGIC = b"MGAC", b"MGAS"
KIND_PING, KIND_VELOCITY, KIND_STOP, KIND_RELEASE, KIND_BRAKE, KIND_HELLO, KIND_BYE = range(7)
KIND_NAMES = ("PING", "VELOCITY", "STOP", "RELEASE", "BRAKE", "HELLO", "BYE")
KIND_STATE = 0x81
COMMAND = struct.Struct(">4sBBHIQ7d")
STATE = struct.Struct(">4sBBHIQIId7d7d")
SEQ_MOD = 1 << 32

# Status bits of the state (0 = servo on, healthy). Latched bits stay until an accepted
# RELEASE; live bits mirror a condition of the hardware and clear only with it.
BRAKED = 0x01
"""Brakes engaged; the arm does not move (latched)."""
WATCHDOG = 0x02
"""Braked because 3 servo cycles passed without a new VELOCITY (latched)."""
JOINT_LIMIT = 0x04
"""Braked because a joint moved beyond its limit (latched)."""
SERVO_FAULT = 0x08
"""The servo amplifier reports a fault (live; the arm brakes while it holds)."""
ESTOP = 0x10
"""The hardware emergency stop is pressed (live; the arm brakes while it holds)."""
BAD_COMMAND = 0x20
"""Braked because a VELOCITY was non-finite or beyond the velocity limits (latched)."""
HOST_LOST = 0x40
"""Braked because the session sent nothing for LEASE_S; the session ended (latched)."""
LIVE_BITS = SERVO_FAULT | ESTOP
STATUS_BITS = {
    BRAKED: "BRAKED",
    WATCHDOG: "WATCHDOG",
    JOINT_LIMIT: "JOINT_LIMIT",
    SERVO_FAULT: "SERVO_FAULT",
    ESTOP: "ESTOP",
    BAD_COMMAND: "BAD_COMMAND",
    HOST_LOST: "HOST_LOST",
}
KNOWN_BITS = sum(STATUS_BITS)

# Timing (docs/arm_bridge_protocol.md, "Timing").
SERVO_PERIOD_S = ARM_SERVO_PERIOD_S
"""The bridge's servo cycle: one state per cycle [s] (in app.config: it bounds loop.rate_hz)."""
MISSED_CYCLES_TO_BRAKE = ARM_WATCHDOG_CYCLES
"""Servo cycles without a new VELOCITY after which an armed watchdog brakes (the PA10's)."""
MIN_COMMAND_RATE_HZ = 1.0 / SERVO_PERIOD_S
"""The host sends at least one VELOCITY per servo cycle while moving [Hz]."""
LEASE_S = 1.0
"""A session that sends nothing for this long is over: the bridge brakes (HOST_LOST) [s]."""
KEEPALIVE_S = 0.1
"""The host sends a PING whenever it has sent nothing for this long [s]."""
RETRY_S = 0.05
"""The host repeats an unanswered HELLO or BYE after this long [s]."""
BYE_TRIES = 3


def next_seq(seq: int) -> int:
    """The seq after ``seq``: +1 modulo 2^32, skipping 0 (which no command carries)."""
    return seq % (SEQ_MOD - 1) + 1


def is_newer(seq: int, than: int) -> bool:
    """Serial-number order: seq is 1 .. 2^31 - 1 steps after ``than`` (mod 2^32)."""
    return 0 < (seq - than) % SEQ_MOD < SEQ_MOD // 2


def seq_gap(seq: int, after: int) -> int:
    """Seqs skipped between ``after`` and a newer ``seq`` (0 skipped in the count)."""
    d = (seq - after) % SEQ_MOD - 1
    return d - 1 if seq < after else d  # the wrap went past 0, which is never sent


def describe_status(status: int) -> str:
    """``BRAKED|ESTOP`` style names of the set bits ("0" when healthy)."""
    names = [name for bit, name in STATUS_BITS.items() if status & bit]
    if status & ~KNOWN_BITS:
        names.append(f"0x{status & ~KNOWN_BITS & 0xFFFFFFFF:X}")
    return "|".join(names) or "0"


def live_condition(status: int) -> str | None:
    """What keeps the brakes on regardless of the host (a live bit), or None."""
    if status & ESTOP:
        return "the hardware E-STOP is pressed; release it at the arm"
    if status & SERVO_FAULT:
        return "the servo amplifier reports a fault; clear it at the servo computer"
    return None


class ArmCommand(NamedTuple):
    kind: int
    seq: int
    nonce: int
    qd_rad_s: tuple[float, ...]


class ArmStatePacket(NamedTuple):
    seq: int
    """State seq of the session (1, 2, ...); 0: a session notice."""
    nonce: int
    """The session the state belongs to; in a notice, the bridge's owner (0: none)."""
    ack_seq: int
    status: int
    t_arm_s: float
    q_rad: tuple[float, ...]
    qd_rad_s: tuple[float, ...]


def pack_command(kind: int, seq: int, nonce: int, qd_rad_s: Any = None) -> bytes:
    qd = (0.0,) * 7 if qd_rad_s is None else tuple(float(x) for x in qd_rad_s)
    return COMMAND.pack(CMD_MAGIC, VERSION, kind, 0, seq % SEQ_MOD, nonce, *qd)


def parse_command(data: bytes) -> ArmCommand:
    """A command datagram, or HardwareError saying why it is not a valid one."""
    if len(data) != COMMAND.size:
        raise HardwareError(f"arm command must be {COMMAND.size} bytes, got {len(data)}")
    magic, ver, kind, _, seq, nonce, *qd = COMMAND.unpack(data)
    if magic != CMD_MAGIC or ver != VERSION:
        raise HardwareError(f"not an arm command v{VERSION} (magic {magic!r}, version {ver})")
    if kind >= len(KIND_NAMES):
        raise HardwareError(f"unknown arm command kind {kind}")
    if nonce == 0:
        raise HardwareError("arm command with session nonce 0")
    return ArmCommand(kind, seq, nonce, tuple(qd))


def pack_state(p: ArmStatePacket) -> bytes:
    return STATE.pack(
        STATE_MAGIC, VERSION, KIND_STATE, 0, p.seq, p.nonce, p.ack_seq, p.status, p.t_arm_s,
        *p.q_rad, *p.qd_rad_s,
    )  # fmt: skip


def parse_state(data: bytes) -> ArmStatePacket:
    """A state datagram, or HardwareError saying why it is not a valid one."""
    if len(data) != STATE.size:
        hint = " (a version-1 bridge?)" if len(data) == 140 else ""
        raise HardwareError(f"arm state must be {STATE.size} bytes, got {len(data)}{hint}")
    magic, ver, kind, _, seq, nonce, ack, status, t, *rest = STATE.unpack(data)
    if magic != STATE_MAGIC or ver != VERSION or kind != KIND_STATE:
        raise HardwareError(
            f"not an arm state v{VERSION} (magic {magic!r}, version {ver}, kind 0x{kind:02X})"
        )
    return ArmStatePacket(seq, nonce, ack, status, t, tuple(rest[:7]), tuple(rest[7:]))


def non_finite(p: ArmStatePacket) -> str | None:
    """The state's non-finite fields named (``joint angles q[3] = nan``), or None."""
    bad = []
    if not math.isfinite(p.t_arm_s):
        bad.append(f"arm time t_arm = {p.t_arm_s}")
    fields = (("joint angles", "q", p.q_rad), ("joint velocities", "qd", p.qd_rad_s))
    for label, sym, values in fields:
        idx = [i for i, v in enumerate(values) if not math.isfinite(v)]
        if idx:
            bad.append(f"{label} " + ", ".join(f"{sym}[{i}] = {values[i]}" for i in idx))
    return "; ".join(bad) or None


class ArmBridge:
    """Host side of the arm bridge (implements the Arm interface).

    A receive thread keeps the latest state and the link counters under a lock, and sends
    the session's keepalive. :meth:`read` never blocks.
    """

    def __init__(
        self,
        host: str,
        command_port: int,
        local_port: int = 0,
        timeout_s: float = 0.5,
        ack_window: int = 10,
        clock: Callable[[], float] = time.monotonic,
        budget: ArmLinkBudget | None = None,
    ) -> None:
        """local_port: host-side UDP port the session sends from and the states come back
        to (0: any). ack_window: commands that may be unacknowledged before
        command_acked() is False (at loop.rate_hz: 10 at 1 kHz is 10 ms). clock: stamps
        the states [s]."""
        self.host, self.command_port, self.local_port = host, command_port, local_port
        self.timeout_s, self.ack_window, self._clock = timeout_s, ack_window, clock
        self.budget = budget or ArmLinkBudget()
        self._lock = threading.Condition()
        self._stop = threading.Event()
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._addr: tuple[str, int] = (host, command_port)
        self.nonce = 0
        """The current session's nonce (0 before the first start)."""
        self._latest: ArmState | None = None
        self._reset_session()

    @classmethod
    def from_config(
        cls, cfg: ArmBridgeConfig, clock: Callable[[], float] = time.monotonic, **override: Any
    ) -> ArmBridge:
        """A driver for the ``hardware.arm_bridge`` section; override: constructor
        arguments to replace (the fake rig's host and ports)."""
        kw: dict[str, Any] = {
            "host": cfg.host,
            "command_port": cfg.command_port,
            "local_port": cfg.state_port,
            "timeout_s": cfg.timeout_s,
            "ack_window": cfg.ack_window,
            "clock": clock,
            "budget": ArmLinkBudget.from_config(cfg),
        }
        return cls(**(kw | override))

    def _reset_session(self) -> None:
        self._open = self._closing = False
        self._sent = self._ack = 0
        self._last_send = 0.0
        self._fault: str | None = None
        self._owner_seen: int | None = None
        """Owner nonce of the latest notice (None: no notice this session)."""
        self._source_seen: Any = None
        self._last_error = ""
        self._window = LossWindow()
        self._n = dict(
            received=0, lost=0, stale=0, bad_packets=0, non_finite=0, wrong_source=0, notices=0
        )

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> None:
        """Open a session: a new nonce, HELLO until the bridge answers. The arm stays braked."""
        if self._sock is not None:
            return
        try:
            ip = socket.gethostbyname(self.host)
        except OSError as exc:
            raise HardwareError(
                f"cannot resolve the arm bridge host {self.host!r} (hardware.arm_bridge.host): "
                f"{exc}"
            ) from None
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(("", self.local_port))
        except OSError as exc:
            sock.close()
            raise HardwareError(
                f"cannot bind UDP port {self.local_port} (hardware.arm_bridge.state_port): {exc}"
            ) from None
        sock.settimeout(0.05)
        with self._lock:
            self._reset_session()
            self._latest = None
            self.nonce = secrets.randbits(64) or 1
            self._addr = (ip, self.command_port)
            self._sock = sock
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="arm-bridge-rx", daemon=True)
        self._thread.start()
        if not self._hello():
            reason = self._no_session_reason()
            try:
                self._send(KIND_BYE)  # in case the bridge took the session after all
            except HardwareError:
                pass
            self._shutdown()
            raise HardwareError(reason)
        with self._lock:
            self._open = True

    def _hello(self) -> bool:
        """Send HELLO (again every RETRY_S) until a state of this session arrives."""
        t0 = time.monotonic()
        while True:
            self._send(KIND_HELLO)
            with self._lock:
                if self._lock.wait_for(lambda: self._latest is not None, RETRY_S):
                    return True
                owned = self._owner_seen not in (None, 0)
            # Owned by another session: it may be our own earlier one whose BYE was lost,
            # which ends when its lease runs out; wait for that, no longer.
            limit = max(self.timeout_s, LEASE_S + 0.5) if owned else self.timeout_s
            if time.monotonic() - t0 >= limit:
                return False

    def _no_session_reason(self) -> str:
        where = f"{self.host}:{self.command_port}"
        with self._lock:
            owner, n, src = self._owner_seen, dict(self._n), self._source_seen
            err, fault = self._last_error, self._fault
        if fault is not None:
            return fault
        if owner not in (None, 0):
            return (
                f"the arm bridge at {where} is in use by another session (nonce 0x{owner:016X}):"
                f" close the other console (a session that goes quiet ends after {LEASE_S:g} s)"
            )
        if n["wrong_source"]:
            return (
                f"{n['wrong_source']} datagrams came from {src[0]}:{src[1]}, none from {where}: "
                "the bridge must send its state from the socket commands arrive on, and "
                "hardware.arm_bridge.host/command_port must be that exact address"
            )
        if n["bad_packets"]:
            return (
                f"{n['bad_packets']} datagrams from the arm bridge at {where} were not "
                f"protocol-v{VERSION} states ({err}); does the bridge speak version {VERSION}?"
            )
        if owner == 0:
            return f"the arm bridge at {where} answered HELLO without opening a session"
        return (
            f"no state from the arm bridge at {where} within {self.timeout_s} s; is the bridge "
            "running, and is hardware.arm_bridge.host its address?"
        )

    def close(self) -> None:
        """End the session (BYE: the arm brakes) and close the link. Idempotent."""
        if self._sock is None:
            return
        with self._lock:
            self._closing = True
        try:
            with self._lock:
                before = self._n["notices"]
            for _ in range(BYE_TRIES):
                self._send(KIND_BYE)
                with self._lock:
                    if self._lock.wait_for(lambda: self._n["notices"] > before, RETRY_S):
                        break
        except HardwareError:
            pass  # the bridge's lease brakes the arm when the session goes quiet
        self._shutdown()

    def _shutdown(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        with self._lock:
            if self._sock is not None:
                self._sock.close()
            self._sock = None
            self._open = False

    # ------------------------------------------------------------------ interface

    def read(self) -> ArmState:
        """Latest joint state (never blocks; the last one after close)."""
        with self._lock:
            s = self._latest
        if s is None:
            raise HardwareError("no arm state yet; call start() first")
        return s

    def command(self, qd_rad_s: np.ndarray) -> None:
        """Send joint velocities [rad/s], shape (7,). Non-finite values stop the arm."""
        qd = np.asarray(qd_rad_s, dtype=float)
        if qd.shape != (7,):
            raise HardwareError(f"joint velocity command must have shape (7,), got {qd.shape}")
        if not all(math.isfinite(x) for x in qd.tolist()):
            self.stop()
            raise HardwareError(f"non-finite joint velocity command {qd}; arm stopped")
        self._send(KIND_VELOCITY, qd)

    def stop(self) -> None:
        """Zero velocity at once; the arm holds still (no watchdog) until the next command.
        Nothing to do on a closed link (close() braked the arm)."""
        if self._sock is not None:
            self._send(KIND_STOP)

    def brake(self) -> None:
        """Zero velocity and engage the brakes; they stay on until release(). Nothing to do
        on a closed link (close() braked the arm)."""
        if self._sock is not None:
            self._send(KIND_BRAKE)

    def release(self) -> int:
        """Send RELEASE; returns its seq (see release_brakes for the outcome)."""
        return self._send(KIND_RELEASE)

    def release_brakes(self, timeout_s: float | None = None) -> ArmState:
        """Release the brakes and wait for the outcome: the first state that acknowledges
        the RELEASE. Raises HardwareError naming the reason when the bridge refused
        (a live E-STOP or servo fault) or did not answer within timeout_s [s]."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        seq = self.release()
        st = self.wait_for(lambda s: self._acked(seq), timeout_s)
        if st is None:
            status = self._latest.status if self._latest is not None else 0
            raise HardwareError(
                f"the arm bridge did not acknowledge RELEASE within {timeout_s} s "
                f"(status {describe_status(status)}); check the servo computer"
            )
        if st.status & BRAKED:
            why = live_condition(st.status) or "it reports no live condition"
            raise HardwareError(
                f"the arm bridge refused to release the brakes: {why} "
                f"(status 0x{st.status:08X} {describe_status(st.status)})"
            )
        return st

    def wait_for(self, pred: Callable[[ArmState], bool], timeout_s: float) -> ArmState | None:
        """Block until a state satisfies pred (or timeout); returns it, or None."""
        with self._lock:
            ok = self._lock.wait_for(
                lambda: self._latest is not None and pred(self._latest), timeout_s
            )
            return self._latest if ok else None

    def command_acked(self) -> bool:
        """The arm acknowledged a command at most ack_window commands ago."""
        with self._lock:
            return (self._sent - self._ack) % SEQ_MOD <= self.ack_window

    def release_blocker(self) -> str | None:
        """Why a RELEASE would be refused now (a live E-STOP or servo fault), or None."""
        with self._lock:
            s = self._latest
        return live_condition(s.status) if s is not None else None

    def link_fault(self) -> str | None:
        """The session's first link fault (non-finite state, session lost or taken over),
        else a breach of the loss budget; None while the link is healthy."""
        with self._lock:
            if self._fault is not None:
                return self._fault
        return violation(self.link_stats(), self.budget)

    def link_stats(self) -> ArmLinkStats:
        """The session's link counters (they restart with every session)."""
        with self._lock:
            rx, lost = self._window.totals(self._clock())
            t = self._latest.t_s if self._latest is not None else None
            return ArmLinkStats(
                lost_fraction=lost / (rx + lost) if rx + lost else 0.0,
                window_states=rx + lost,
                last_sent_seq=self._sent,
                last_ack_seq=self._ack,
                last_rx_t_s=t,
                nonce=self.nonce,
                **self._n,
            )

    stats = link_stats

    # ------------------------------------------------------------------ internals

    def _acked(self, seq: int) -> bool:
        return self._ack == seq or is_newer(self._ack, seq)

    def _send(self, kind: int, qd: np.ndarray | None = None) -> int:
        with self._lock:
            if self._sock is None:
                raise HardwareError("arm bridge is not started; call start() first")
            self._sent = next_seq(self._sent)
            try:
                self._sock.sendto(pack_command(kind, self._sent, self.nonce, qd), self._addr)
            except OSError as exc:
                raise HardwareError(f"sending to the arm bridge failed: {exc}") from None
            self._last_send = time.monotonic()
            return self._sent

    def _keepalive(self) -> None:
        """PING when the session has sent nothing for KEEPALIVE_S (e.g. paused, FAULT)."""
        with self._lock:
            due = self._open and not self._closing
            due = due and time.monotonic() - self._last_send >= KEEPALIVE_S
        if due:
            try:
                self._send(KIND_PING)
            except HardwareError:
                pass

    def _run(self) -> None:
        assert self._sock is not None
        for data, addr in datagrams_from(self._sock, self._stop, 2048, self._keepalive):
            t = self._clock()
            with self._lock:
                self._receive(data, addr, t)
                self._lock.notify_all()
            self._keepalive()

    def _receive(self, data: bytes, addr: Any, t_s: float) -> None:
        """One datagram (lock held)."""
        n = self._n
        if (addr[0], addr[1]) != self._addr:
            n["wrong_source"] += 1
            self._source_seen = addr
            return
        try:
            p = parse_state(data)
        except HardwareError as exc:
            n["bad_packets"] += 1
            self._last_error = str(exc)
            self._window.add(t_s, 0, 1)
            return
        if p.nonce != self.nonce or p.seq == 0:
            self._notice(p)
            return
        bad = non_finite(p)
        if bad is not None:
            n["non_finite"] += 1
            self._window.add(t_s, 0, 1)
            self._latch(f"the arm bridge sent non-finite values: {bad} (state seq {p.seq})")
            return
        last = self._latest
        gap = 0
        if last is not None:
            if not is_newer(p.seq, last.seq):
                n["stale"] += 1
                return
            gap = seq_gap(p.seq, last.seq)
        n["received"] += 1
        n["lost"] += gap
        self._window.add(t_s, 1, gap)
        if is_newer(p.ack_seq, self._ack):
            self._ack = p.ack_seq
        q, qd = np.array(p.q_rad), np.array(p.qd_rad_s)
        self._latest = ArmState(
            t_s=t_s, q_rad=q, qd_rad_s=qd, seq=p.seq, status=p.status, t_sample_s=p.t_arm_s
        )

    def _notice(self, p: ArmStatePacket) -> None:
        """A session notice, or a state of another session (lock held)."""
        if p.seq != 0:
            self._n["bad_packets"] += 1  # a stream state for someone else: not ours
            self._last_error = f"a state of another session (nonce 0x{p.nonce:016X})"
            return
        self._n["notices"] += 1
        self._owner_seen = p.nonce
        if not self._open or self._closing or p.nonce == self.nonce:
            return
        if p.nonce == 0:
            self._latch(
                "the arm bridge ended this session (it restarted, or heard nothing from the "
                f"host for {LEASE_S:g} s); the arm is braked: reset to reconnect"
            )
        else:
            self._latch(f"another session (nonce 0x{p.nonce:016X}) took over the arm bridge")

    def _latch(self, reason: str) -> None:
        if self._fault is None:
            self._fault = reason
            log.warning("arm bridge: %s", reason)

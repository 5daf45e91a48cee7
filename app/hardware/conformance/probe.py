"""The checker's client socket: it sends commands of one session and records every datagram."""

from __future__ import annotations

import contextlib
import secrets
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from app.errors import ConfigError, HardwareError
from app.hardware.arm_bridge import (
    KEEPALIVE_S,
    KIND_PING,
    ArmStatePacket,
    is_newer,
    next_seq,
    pack_command,
    parse_state,
)
from app.hardware.conformance.rules import ANSWER_S, Fail


@dataclass(frozen=True)
class Rx:
    """One datagram the checker received."""

    t_s: float
    """Host clock at receipt [s] (diagnostics only)."""
    src: tuple[str, int]
    raw: bytes
    packet: ArmStatePacket | None
    error: str | None

    def state_of(self, nonce: int) -> ArmStatePacket | None:
        """The packet if it is a state of the session ``nonce`` (seq != 0)."""
        p = self.packet
        return p if p is not None and p.seq != 0 and p.nonce == nonce else None

    @property
    def notice(self) -> ArmStatePacket | None:
        p = self.packet
        return p if p is not None and p.seq == 0 else None


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port), or ConfigError."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ConfigError(f"bridge address must be HOST:PORT (port 1-65535), got {text!r}")
    return host, int(port)


class Probe:
    """One client socket of the checker. It does not connect(), so it sees datagrams from
    every source (the state-source rule needs that)."""

    def __init__(self, addr: tuple[str, int]) -> None:
        self.addr = addr
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(("", 0))
        self.rx: list[Rx] = []
        self._send_lock = threading.Lock()
        self.last_send_t = 0.0
        self.nonce = 0
        self.seq = 0
        self.new_session()

    def close(self) -> None:
        self.sock.close()

    def new_session(self) -> None:
        """A fresh nonce; the command seq starts again at 1."""
        self.nonce = secrets.randbits(64) or 1
        self.seq = 0

    def next_seq(self) -> int:
        with self._send_lock:
            self.seq = next_seq(self.seq)
            return self.seq

    def skip(self, n: int) -> int:
        """Jump the command seq by n (left unused); returns the seq before the jump."""
        with self._send_lock:
            base, self.seq = self.seq, self.seq + n
            return base

    def send(self, kind: int, qd: Any = None, *, seq: int | None = None) -> int:
        """Send a command of this session (a new seq unless given); returns its seq."""
        s = self.next_seq() if seq is None else seq
        self.send_raw(pack_command(kind, s, self.nonce, qd))
        return s

    def send_raw(self, data: bytes) -> None:
        with self._send_lock:
            self.sock.sendto(data, self.addr)
            self.last_send_t = time.monotonic()

    def poll(self, timeout_s: float) -> Rx | None:
        """The next datagram within timeout_s [s] (recorded in rx), or None."""
        self.sock.settimeout(max(timeout_s, 1e-4))
        try:
            data, src = self.sock.recvfrom(2048)
        except (TimeoutError, BlockingIOError):
            return None
        try:
            p, err = parse_state(data), None
        except HardwareError as exc:
            p, err = None, str(exc)
        r = Rx(time.monotonic(), (src[0], src[1]), data, p, err)
        self.rx.append(r)
        return r

    def until(self, pred: Callable[[Rx], bool], timeout_s: float = ANSWER_S) -> Rx | None:
        """Read datagrams until one satisfies pred (returned) or the deadline passes."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            r = self.poll(min(left, 0.05))
            if r is not None and pred(r):
                return r

    def drain(self) -> None:
        """Read what is queued now."""
        while self.poll(0.0) is not None:
            pass

    def state(self, pred: Callable[[ArmStatePacket], bool], timeout_s: float = ANSWER_S):
        """The next state of this session satisfying pred, or None."""
        nonce = self.nonce

        def ok(r: Rx) -> bool:
            p = r.state_of(nonce)
            return p is not None and pred(p)

        r = self.until(ok, timeout_s)
        return r.state_of(nonce) if r is not None else None

    def acking(self, seq: int, what: str) -> ArmStatePacket:
        """The first state that acknowledges ``seq``; Fail if none comes."""
        st = self.state(lambda p: p.ack_seq == seq or is_newer(p.ack_seq, seq))
        if st is None:
            raise Fail(f"{what} (seq {seq}) was not acknowledged within {ANSWER_S:g} s")
        return st

    def states(self, nonce: int | None = None, since: int = 0) -> list[ArmStatePacket]:
        """States of a session (this one by default) received since rx index ``since``."""
        n = self.nonce if nonce is None else nonce
        return [p for r in self.rx[since:] if (p := r.state_of(n)) is not None]

    @contextlib.contextmanager
    def keepalive(self) -> Iterator[None]:
        """While the block runs, a thread sends a PING whenever the session has sent
        nothing for KEEPALIVE_S, as a host does: a rule that waits (for an answer that
        does not come, or for an operator) never lets the session's lease run out."""
        stop = threading.Event()

        def run() -> None:
            while not stop.wait(0.01):
                if time.monotonic() - self.last_send_t >= KEEPALIVE_S:
                    with contextlib.suppress(OSError):
                        self.send(KIND_PING)

        th = threading.Thread(target=run, name="check-bridge-keepalive", daemon=True)
        th.start()
        try:
            yield
        finally:
            stop.set()
            th.join()

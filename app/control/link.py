r"""A communication link between the operator's console and the robot: delay, jitter, loss.

Pure queue logic on an explicit clock (no I/O, no sleeping): :meth:`Link.send` stamps a
packet with its arrival time, :meth:`Link.receive` hands out every packet that has
arrived by a given time, in arrival order. One :class:`Link` is one direction; the engine
keeps one for commands (uplink) and one for telemetry (downlink), seeded apart.

Each packet's one-way delay is

    d = delay_s + jitter_s * u,   u ~ U(0, 1),

so it is never shorter than ``delay_s`` (a light time cannot be beaten), with mean
``delay_s + jitter_s / 2`` and variance ``jitter_s^2 / 12``; it is lost with probability
``loss``, independently of every other packet. Two uniform draws per packet, always (one
for loss, one for jitter), so one seed gives the same delays whatever is lost. Packets may
overtake each other when the jitter exceeds their spacing; the receiver decides what an
old packet means (:class:`ArrivalClock` drops stale plan steps).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np

from app.errors import ControllerError

T = TypeVar("T")


@dataclass(frozen=True)
class LinkParams:
    """One direction of the link."""

    delay_s: float
    """Shortest one-way delay [s]."""
    jitter_s: float = 0.0
    """Extra delay per packet, uniform in [0, jitter_s] [s]."""
    loss: float = 0.0
    """Probability that a packet is lost [-], in [0, 1)."""

    def __post_init__(self) -> None:
        for name in ("delay_s", "jitter_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ControllerError(f"link {name} must be finite and >= 0 s, got {v!r}")
        if not (math.isfinite(self.loss) and 0.0 <= self.loss < 1.0):
            raise ControllerError(f"link loss must be in [0, 1), got {self.loss!r}")

    @property
    def mean_delay_s(self) -> float:
        """Expected one-way delay of a delivered packet: delay + jitter / 2 [s]."""
        return self.delay_s + 0.5 * self.jitter_s

    @property
    def max_delay_s(self) -> float:
        """Longest one-way delay: delay + jitter [s]."""
        return self.delay_s + self.jitter_s


@dataclass(frozen=True, order=True)
class Packet(Generic[T]):
    """One packet: what was sent, when, and when it arrives (or that it was lost)."""

    arrival_s: float
    """Arrival time [s] (inf when lost)."""
    seq: int
    """Send order on this link (0, 1, ...)."""
    sent_s: float = field(compare=False)
    """Send time [s]."""
    payload: T = field(compare=False)
    lost: bool = field(default=False, compare=False)

    @property
    def delay_s(self) -> float:
        """This packet's one-way delay [s] (inf when lost)."""
        return self.arrival_s - self.sent_s


class Link(Generic[T]):
    """One direction of a link: packets in flight, handed out when their time comes."""

    def __init__(self, params: LinkParams, seed: int = 0) -> None:
        self.params = params
        self._rng = np.random.default_rng(seed)
        self._in_flight: list[Packet[T]] = []
        self.sent = 0
        self.lost = 0
        self.delivered = 0

    def send(self, t_s: float, payload: T) -> Packet[T]:
        """Send ``payload`` at time ``t_s`` [s]; returns the packet (``lost`` says whether it
        will ever arrive)."""
        u_loss, u_jitter = self._rng.random(2)
        p = self.params
        lost = bool(u_loss < p.loss)
        arrival = math.inf if lost else t_s + p.delay_s + p.jitter_s * float(u_jitter)
        pkt = Packet(arrival, self.sent, t_s, payload, lost)
        self.sent += 1
        if lost:
            self.lost += 1
        else:
            heapq.heappush(self._in_flight, pkt)
        return pkt

    def receive(self, t_s: float) -> list[Packet[T]]:
        """Every packet that has arrived by ``t_s`` [s] and was not received yet, in
        arrival order (ties in send order)."""
        out = []
        while self._in_flight and self._in_flight[0].arrival_s <= t_s:
            out.append(heapq.heappop(self._in_flight))
        self.delivered += len(out)
        return out

    @property
    def in_flight(self) -> int:
        """Packets sent, not lost, not yet received."""
        return len(self._in_flight)

    def next_arrival_s(self) -> float:
        """Arrival time of the next packet in flight [s] (inf when none)."""
        return self._in_flight[0].arrival_s if self._in_flight else math.inf


class ArrivalClock:
    r"""The robot's side of a plan sent step by step: which step runs, at what plan time.

    Step k (plan start time ``t_start_s[k]``, length ``duration_s[k]``) starts on the
    robot when its packet arrives, at robot time a_k, and its part of the schedule is
    evaluated from there:

        tau(t) = clip(t - shift_k, t_start_k, t_start_k + duration_k),
        shift_k = a_k - t_start_k   (rounded to ``quantum_s``, the robot's cycle),

    for the active step k, the highest-numbered one that has arrived. A step that arrives
    after a later one is stale and ignored (it would run the plan backwards); a lost step
    is never run, and the robot holds the previous step's end until the next one arrives.
    With a constant delay and steps sent at their plan times, a_k - a_0 = t_start_k - t_start_0,
    so tau(t) = t_start_0 + (t - a_0): the plan runs as previewed, shifted by the delay.
    Rounding the shifts to the control cycle keeps a delay-free run's plan time exactly
    the session time (not off by the float error of summed cycles).
    """

    def __init__(
        self, t_start_s: list[float], duration_s: list[float], quantum_s: float = 0.0
    ) -> None:
        if len(t_start_s) != len(duration_s):
            raise ControllerError(
                f"{len(t_start_s)} step start times for {len(duration_s)} step durations"
            )
        self.quantum_s = float(quantum_s)
        self.t_start_s = [float(t) for t in t_start_s]
        self.duration_s = [float(d) for d in duration_s]
        self.arrived_s: list[float | None] = [None] * len(t_start_s)
        """Arrival time of each step [s] (None: not arrived, or stale)."""
        self.stale: list[int] = []
        """Steps that arrived after a later step (ignored)."""
        self._active = -1

    @property
    def active(self) -> int:
        """The running step (-1 before the first arrival)."""
        return self._active

    def arrive(self, step: int, t_s: float) -> bool:
        """Step ``step`` arrived at robot time ``t_s`` [s]; False if it is stale or a repeat."""
        if not 0 <= step < len(self.arrived_s):
            raise ControllerError(f"step {step} arrived; the plan has {len(self.arrived_s)}")
        if self.arrived_s[step] is not None:
            return False
        if step < self._active:
            self.stale.append(step)
            return False
        self.arrived_s[step] = float(t_s)
        self._active = step
        return True

    def plan_time_s(self, t_s: float) -> float | None:
        """The plan time tau(t) the robot runs at time ``t_s`` [s]; None before any step."""
        k = self._active
        if k < 0:
            return None
        a = self.arrived_s[k]
        assert a is not None
        t0 = self.t_start_s[k]
        shift = self.shift_s(k)
        assert shift is not None
        return min(max(t_s - shift, t0), t0 + self.duration_s[k])

    def shift_s(self, step: int) -> float | None:
        """How late step ``step`` started against its plan time, a_k - t_start_k rounded
        to ``quantum_s`` [s] (None: it never arrived, or was stale)."""
        a = self.arrived_s[step]
        if a is None:
            return None
        shift = a - self.t_start_s[step]
        if self.quantum_s > 0.0:
            shift = round(shift / self.quantum_s) * self.quantum_s
        return shift

    def finished(self, t_s: float) -> bool:
        """The last step arrived and ran to its end by ``t_s`` [s]."""
        last = len(self.arrived_s) - 1
        a = self.arrived_s[last] if last >= 0 else None
        return a is not None and t_s - a >= self.duration_s[last]

"""Event-bounded waits for the tests: poll a condition, never assert on elapsed time.

A loaded 2-core machine (CI, other jobs, ``stress-ng --cpu 2``) can delay any thread by
seconds, so a test waits for the *event* it needs, with a bound generous enough that only
a real failure reaches it, and says what it was waiting for when it does.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol, TypeVar

T = TypeVar("T")

BOUND_S = 90.0
"""Default bound of a wait [s]: far beyond any scheduling delay, short of a hung test."""


def wait_until(
    cond: Callable[[], T],
    timeout_s: float = BOUND_S,
    what: str | Callable[[], str] = "",
    poll_s: float = 0.01,
) -> T:
    """Poll ``cond`` until it returns something truthy and return that; AssertionError
    naming ``what`` (or the condition) when ``timeout_s`` [s] pass first. ``what`` may be
    a callable, evaluated at the timeout (a diagnostic of the state then)."""
    end = time.monotonic() + timeout_s
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > end:
            name = (what() if callable(what) else what) or getattr(cond, "__qualname__", "?")
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {name}")
        time.sleep(poll_s)


class _Sampled(Protocol):
    def wait_for_sample(self, after_seq: int | None, timeout_s: float) -> Any: ...


def on_samples(
    sensor: _Sampled,
    n: int,
    step: Callable[[], object],
    until: Callable[[], object] | None = None,
    after_seq: int | None = None,
) -> int:
    """Up to ``n`` cycles of ``step``, each on a new sample of ``sensor`` (the F/T
    stream clocks them, so no cycle finds stale data however the machine schedules the
    device threads); the first on a sample other than ``after_seq`` (None: any). Stops
    early once ``until()`` holds. Returns the cycles run."""
    seq = after_seq
    for i in range(n):
        s = sensor.wait_for_sample(seq, BOUND_S)
        assert s is not None and s.seq != seq, f"no new F/T sample within {BOUND_S:g} s"
        seq = s.seq
        step()
        if until is not None and until():
            return i + 1
    return n

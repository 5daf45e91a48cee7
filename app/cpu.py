"""Which core the 1 kHz engine process owns; every other process stays off it."""

from __future__ import annotations

import os


def usable_cpus() -> int:
    """Cores this process may run on (its affinity mask; the CPU count without one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def engine_cpu() -> int | None:
    """The core the engine process runs on (the last one), or None on a 1-core machine."""
    n = os.cpu_count() or 1
    return n - 1 if n >= 2 and hasattr(os, "sched_setaffinity") else None


def pin_to_engine_cpu() -> None:
    """Run the calling process (the engine) on the engine's core only."""
    cpu = engine_cpu()
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})


def keep_off_engine_cpu() -> None:
    """Keep the calling process (console, recorder, fake devices) off the engine's core."""
    cpu = engine_cpu()
    if cpu is not None:
        os.sched_setaffinity(0, set(range(cpu)))

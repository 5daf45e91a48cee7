"""Injected device faults reach the safety supervisor, and the arm command goes to zero.

Real UDP on loopback with the fake devices' own threads (marker ``realtime``); every
assertion counts cycles and samples, none elapsed time (see tests/hardware/_loop.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from app.config import Config, with_values
from app.control.safety import SafetyState
from app.hardware.arm_bridge import BRAKED, WATCHDOG
from app.hardware.rig import HardwareRig, start_fake_hardware
from tests._wait import BOUND_S

from ._loop import MiniLoop

pytestmark = pytest.mark.realtime

STALE = 60
"""stale_cycles for these tests: large enough that scheduling jitter on a loaded
2-core machine never trips it, small next to the injected outages."""
OUTAGE = 10**9
"""Records an injected drop or corruption lasts: past the end of the test, so the outage
is still on however slowly the loop reaches its stale_cycles-th cycle."""
OUTAGE_S = 3600.0
"""The same for an injected delay [s]."""


def _cfg() -> Config:
    return with_values(Config(), {"safety.stale_cycles": STALE})


def _fakes(rig: HardwareRig):  # type: ignore[no-untyped-def]
    assert rig.fakes is not None
    return rig.fakes


def _healthy_then(rig: HardwareRig) -> MiniLoop:
    loop = MiniLoop(rig, _cfg())
    loop.run(150)
    assert loop.sup.state is SafetyState.RUNNING, loop.sup.reason
    return loop


def _assert_arm_zeroed(rig: HardwareRig, loop: MiniLoop, stream_out: bool = False) -> None:
    """The loop keeps sending the gated (zero) command; the arm applies it and stops."""
    (loop.run_paced if stream_out else loop.run)(10)
    _, fake_arm = _fakes(rig)
    s = rig.arm.wait_for(lambda s: not np.any(s.qd_rad_s), BOUND_S)
    assert s is not None, "the arm did not stop"
    assert np.array_equal(fake_arm.last_command_qd, np.zeros(7))


def test_healthy_streaming_passes_commands(rig: HardwareRig) -> None:
    """With nothing injected the loop stays RUNNING and the arm moves as commanded."""
    loop = _healthy_then(rig)
    _, fake_arm = _fakes(rig)
    assert fake_arm.last_command_qd[0] == pytest.approx(0.02)
    assert rig.arm.read().status == 0 and loop.sup.reason == ""


@pytest.mark.parametrize("inject", ["drop", "delay", "corrupt"])
def test_outages_fault_as_stale_after_exactly_stale_cycles(rig: HardwareRig, inject: str) -> None:
    """Dropped, delayed or corrupt records fault as stale data at the stale_cycles-th
    cycle without a new sample; the command goes to zero."""
    loop = _healthy_then(rig)
    fake_ft, _ = _fakes(rig)
    {"drop": lambda: fake_ft.drop(OUTAGE), "delay": lambda: fake_ft.delay(OUTAGE_S),
     "corrupt": lambda: fake_ft.corrupt(OUTAGE)}[inject]()  # fmt: skip
    n = loop.run_paced(1000, until_fault=True)
    assert loop.sup.state is SafetyState.FAULT and n < 1000
    assert loop.sup.reason == f"no new F/T sample for {STALE} cycles"
    ages = [c.age for c in loop.cycles]
    assert ages[-1] == STALE and ages[-STALE - 1] == 0  # fresh, then STALE stale cycles
    if inject == "corrupt":
        assert rig.sensor.stats().bad_packets > 0
    _assert_arm_zeroed(rig, loop, stream_out=True)


def test_sustained_loss_faults_on_the_lost_fraction(rig: HardwareRig) -> None:
    """Dropping 1 record in 10 faults on the lost fraction (> 1 % over the last second)
    within about a second, before any stale-data fault."""
    loop = _healthy_then(rig)
    fake_ft, _ = _fakes(rig)
    fake_ft.drop_every(10)
    n = loop.run(2000, until_fault=True)
    assert n < 2000 and "of F/T records lost in the last second" in loop.sup.reason
    fake_ft.drop_every(0)
    _assert_arm_zeroed(rig, loop)


@pytest.mark.parametrize(
    ("status", "reason"),
    [(0x80020000, "sensor status 0x80020000"), (0, "Fz = 100.0 N beyond 90% of the ±100 N")],
)
def test_saturation_faults_on_the_first_saturated_sample(
    rig: HardwareRig, status: int, reason: str
) -> None:
    """A saturated record (with or without a status word) faults in the first cycle that
    sees it; the command goes to zero."""
    loop = _healthy_then(rig)
    fake_ft, _ = _fakes(rig)
    fake_ft.saturate("Fz", 100, status=status)
    n = loop.run(1000, until_fault=True)
    assert n < 1000 and reason in loop.sup.reason
    assert loop.cycles[-2].state is SafetyState.RUNNING  # faulted in one cycle
    _assert_arm_zeroed(rig, loop)


def test_unacknowledged_commands_fault(rig: HardwareRig) -> None:
    """An arm that stops acknowledging commands faults within ack_window + a few cycles."""
    loop = _healthy_then(rig)
    _, fake_arm = _fakes(rig)
    fake_arm.ignore_commands()
    n = loop.run(1000, until_fault=True)
    assert n < 1000 and "did not acknowledge" in loop.sup.reason
    fake_arm.ignore_commands(False)
    _assert_arm_zeroed(rig, loop)


def test_stalled_loop_brakes_the_arm_and_faults() -> None:
    """If the loop stops commanding, the arm (PA10 rule: 3 missed 2 ms cycles) brakes
    itself and the next check faults on the arm status."""
    rig, stop = start_fake_hardware(_cfg())
    try:
        loop = MiniLoop(rig, _cfg())
        loop.run(3)
        loop.silent = True
        assert rig.arm.wait_for(lambda s: s.status != 0, BOUND_S) is not None
        loop.silent = False
        loop.run(1000, until_fault=True)
        assert loop.sup.reason == f"arm status 0x{BRAKED | WATCHDOG:08X}"
        assert rig.arm.read().status & BRAKED
    finally:
        stop()

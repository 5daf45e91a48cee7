"""The arm-bridge codec, and the host driver against the fake arm on loopback."""

from __future__ import annotations

import math
import socket
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.errors import HardwareError
from app.hardware.arm_bridge import (
    BRAKED,
    COMMAND,
    ESTOP,
    KIND_BYE,
    KIND_HELLO,
    KIND_PING,
    KIND_VELOCITY,
    STATE,
    WATCHDOG,
    ArmBridge,
    ArmStatePacket,
    describe_status,
    is_newer,
    next_seq,
    non_finite,
    pack_command,
    pack_state,
    parse_command,
    parse_state,
    seq_gap,
)
from app.hardware.fake_arm import FakeArm
from app.hardware.link_budget import ArmLinkBudget, violation
from tests._wait import BOUND_S, wait_until

from ._wrong_bridges import Q0, StateFromOtherPort

pytestmark = pytest.mark.realtime


def test_packet_sizes_and_round_trips() -> None:
    """Commands are 76 bytes and states 148 bytes; both parse back to their fields."""
    qd = np.arange(7) / 10
    cmd = parse_command(pack_command(KIND_VELOCITY, 42, 0xBEEF, qd))
    assert COMMAND.size == 76 and cmd == (KIND_VELOCITY, 42, 0xBEEF, tuple(qd))
    p = ArmStatePacket(5, 0xBEEF, 42, BRAKED, 1.5, tuple(qd), tuple(-qd))
    assert STATE.size == 148 and parse_state(pack_state(p)) == p


def test_invalid_datagrams_say_why() -> None:
    """Wrong magic, a version-1 state, an unknown kind or nonce 0 are typed errors that
    name the problem."""
    p = pack_state(ArmStatePacket(5, 1, 0, 0, 0.0, (0.0,) * 7, (0.0,) * 7))
    with pytest.raises(HardwareError, match="magic"):
        parse_state(b"XXXX" + p[4:])
    with pytest.raises(HardwareError, match="version-1 bridge"):
        parse_state(p[:140])
    with pytest.raises(HardwareError, match="kind 0x80"):
        parse_state(p[:5] + b"\x80" + p[6:])
    c = pack_command(KIND_PING, 1, 7)
    with pytest.raises(HardwareError, match="unknown arm command kind 9"):
        parse_command(c[:5] + b"\x09" + c[6:])
    with pytest.raises(HardwareError, match="nonce 0"):
        parse_command(pack_command(KIND_PING, 1, 0))


def test_seq_arithmetic_wraps_past_zero() -> None:
    """Seqs go 1 .. 2^32 - 1 then 1 again (0 is never used); newer and gaps follow."""
    assert next_seq(0) == 1 and next_seq(5) == 6 and next_seq(0xFFFFFFFF) == 1
    assert is_newer(1, 0xFFFFFFFF) and is_newer(6, 5) and not is_newer(5, 5)
    assert not is_newer(4, 5) and not is_newer(5 + 2**31, 5)
    assert seq_gap(6, 5) == 0 and seq_gap(1, 0xFFFFFFFF) == 0 and seq_gap(9, 5) == 3


def test_non_finite_fields_are_named() -> None:
    """non_finite names every NaN / infinite field with its index."""
    q = (0.0, 0.0, 0.0, math.nan, 0.0, 0.0, 0.0)
    p = ArmStatePacket(1, 1, 0, 0, math.inf, q, (0.0,) * 6 + (-math.inf,))
    assert non_finite(p) == (
        "arm time t_arm = inf; joint angles q[3] = nan; joint velocities qd[6] = -inf"
    )
    assert describe_status(BRAKED | ESTOP | 0x100) == "BRAKED|ESTOP|0x100"


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_fuzzed_arm_packets_only_raise_hardware_error(data: bytes) -> None:
    """Random bytes never parse as a state or command unless well formed; errors are typed."""
    for parse in (parse_state, parse_command):
        try:
            parse(data)
        except HardwareError:
            pass


def test_link_budget_judges_only_a_full_window() -> None:
    """The loss budget is breached above max_lost_fraction, once 100 states were due."""
    from app.hardware.link_budget import ArmLinkStats

    def stats(frac: float, n: int) -> ArmLinkStats:
        return ArmLinkStats(0, 0, 0, 0, 0, 0, 0, frac, n, 0, 0, None, 1)

    b = ArmLinkBudget(max_lost_fraction=0.05)
    assert violation(stats(0.5, 99), b) is None
    assert violation(stats(0.05, 500), b) is None
    msg = violation(stats(0.06, 500), b)
    assert msg is not None and "6.0% of arm bridge states lost" in msg
    assert "hardware.arm_bridge.max_lost_fraction" in msg


# ---------------------------------------------------------------------- over loopback


@pytest.fixture
def bridge(fake_arm: FakeArm) -> Iterator[ArmBridge]:
    drv = ArmBridge(fake_arm.host, fake_arm.command_port, timeout_s=1.0)
    drv.start()
    yield drv
    drv.close()


def _session_seqs(arm: FakeArm, nonce: int) -> list[tuple[int, int]]:
    return [(c.kind, c.seq) for c in list(arm.received) if c.nonce == nonce]


def _acked(bridge: ArmBridge, seq: int) -> bool:
    """The arm acknowledged command ``seq`` or a later one (serial-number order)."""
    ack = bridge.link_stats().last_ack_seq
    return ack == seq or is_newer(ack, seq)


def test_state_arrives_and_commands_are_acked(fake_arm: FakeArm, bridge: ArmBridge) -> None:
    """The driver reports the fake's joint angles; commands are acknowledged and applied."""
    s = bridge.read()
    assert np.allclose(s.q_rad, np.radians([0, 30, 0, 60, 0, 90, 0])) and s.status == BRAKED
    assert bridge.release_brakes().status == 0
    qd = np.array([0.2, 0, 0, 0, 0, 0, 0])
    for _ in range(30):  # each command acknowledged, by its sequence number
        bridge.command(qd)
        sent = bridge.link_stats().last_sent_seq
        wait_until(lambda n=sent: _acked(bridge, n), what=f"the ack of command {sent}")
    assert bridge.command_acked()
    s = bridge.read()  # newer than the state that acknowledged the last command
    assert s.q_rad[0] > 0.0 and s.qd_rad_s[0] == pytest.approx(0.2)


def test_every_session_has_a_new_nonce_and_seqs_from_one(fake_arm: FakeArm) -> None:
    """Each start() is a new session: a fresh nonce, HELLO with seq 1, then +1 per
    command; close() sends BYE, the fake has no owner and is braked."""
    drv = ArmBridge(fake_arm.host, fake_arm.command_port, timeout_s=1.0)
    nonces = []
    for _ in range(2):
        drv.start()
        assert fake_arm.owner == drv.nonce
        drv.release_brakes()
        drv.stop()
        nonces.append(drv.nonce)
        drv.close()
        drv.close()  # idempotent
        assert fake_arm.owner == 0 and fake_arm.status & BRAKED
    assert nonces[0] != nonces[1]
    for n in nonces:
        seqs = _session_seqs(fake_arm, n)
        assert seqs[0] == (KIND_HELLO, 1) and seqs[-1][0] == KIND_BYE
        assert [s for _, s in seqs] == list(range(1, len(seqs) + 1))


def test_closed_link_stop_and_brake_do_nothing(fake_arm: FakeArm) -> None:
    """After close(), stop() and brake() are no-ops (the arm is braked); command() raises."""
    drv = ArmBridge(fake_arm.host, fake_arm.command_port, timeout_s=1.0)
    drv.start()
    drv.close()
    drv.stop()
    drv.brake()
    with pytest.raises(HardwareError, match="not started"):
        drv.command(np.zeros(7))


def test_a_second_host_is_refused_by_name(fake_arm: FakeArm, bridge: ArmBridge) -> None:
    """While a session owns the bridge, another host's start fails naming the other
    session, and the first session goes on untouched."""
    other = ArmBridge(fake_arm.host, fake_arm.command_port, timeout_s=0.2)
    with pytest.raises(HardwareError, match="in use by another session"):
        other.start()
    assert fake_arm.owner == bridge.nonce and bridge.link_fault() is None


def test_release_refused_while_the_estop_is_held(fake_arm: FakeArm, bridge: ArmBridge) -> None:
    """With the E-STOP held, release_brakes() raises at once naming the E-STOP and
    release_blocker() says the same; once it is freed the release works."""
    fake_arm.press_estop()
    assert bridge.wait_for(lambda s: bool(s.status & ESTOP), BOUND_S) is not None
    with pytest.raises(HardwareError, match="refused to release the brakes: the hardware E-STOP"):
        bridge.release_brakes()
    blocker = bridge.release_blocker()
    assert blocker is not None and "E-STOP is pressed" in blocker
    fake_arm.press_estop(False)
    assert bridge.wait_for(lambda s: not s.status & ESTOP, BOUND_S) is not None
    assert bridge.release_blocker() is None and bridge.release_brakes().status == 0


def test_keepalive_holds_the_lease_of_a_quiet_host() -> None:
    """A host that sends nothing itself keeps its session through several leases: the
    driver's PINGs refresh it."""
    arm = FakeArm(Q0, lease_s=0.5).start()
    drv = ArmBridge(arm.host, arm.command_port, timeout_s=1.0)
    try:
        drv.start()
        drv.release_brakes()
        drv.stop()

        def pings() -> int:
            return sum(k == KIND_PING for k, _ in _session_seqs(arm, drv.nonce))

        wait_until(lambda: pings() >= 15)  # >= 1.5 s of keepalives: 3 leases
        assert arm.owner == drv.nonce and arm.status == 0 and drv.link_fault() is None
    finally:
        drv.close()
        arm.stop()


def test_a_bridge_restart_ends_the_session_with_a_named_fault() -> None:
    """When the bridge restarts (no owner), the next keepalive gets a notice and
    link_fault() says the bridge ended the session."""
    arm = FakeArm(Q0).start()
    port = arm.command_port
    drv = ArmBridge(arm.host, port, timeout_s=1.0)
    drv.start()
    arm.stop()
    arm = FakeArm(Q0, port=port).start()
    try:
        wait_until(lambda: drv.link_fault() is not None)
        assert "ended this session" in str(drv.link_fault())
        assert arm.owner == 0  # the old session's PINGs do not claim the new bridge
    finally:
        drv.close()
        arm.stop()


def test_non_finite_joint_angles_are_dropped_and_named(
    fake_arm: FakeArm, bridge: ArmBridge
) -> None:
    """A state with a NaN joint angle never reaches read(); link_fault() names the joint."""
    fake_arm.corrupt_states(3, joint=3)
    wait_until(lambda: bridge.link_stats().non_finite >= 3)
    assert np.all(np.isfinite(bridge.read().q_rad))
    fault = bridge.link_fault()
    assert fault is not None and "non-finite values: joint angles q[3] = nan" in fault


def test_lost_states_are_counted_and_breach_the_budget(
    fake_arm: FakeArm, bridge: ArmBridge
) -> None:
    """Withheld states count as lost (gaps in the state seq) and, beyond 5 % of the last
    second, link_fault() reports the loss budget."""
    wait_until(lambda: bridge.link_stats().window_states >= 100)
    assert bridge.link_fault() is None
    fake_arm.drop_states(60)
    wait_until(lambda: bridge.link_stats().lost >= 60)
    fault = bridge.link_fault()
    assert fault is not None and "of arm bridge states lost or bad" in fault
    assert bridge.link_stats().as_dict()["nonce"] == f"0x{bridge.nonce:016X}"


def test_state_from_another_port_is_named_at_start() -> None:
    """A bridge that answers from another socket: start() fails saying the states came
    from the wrong address, not "is the bridge running?"."""
    arm = StateFromOtherPort(Q0).start()
    drv = ArmBridge(arm.host, arm.command_port, timeout_s=0.3)
    try:
        with pytest.raises(HardwareError, match="from the socket commands arrive on"):
            drv.start()
    finally:
        arm.stop()


def test_nothing_listening_is_a_clear_timeout() -> None:
    """With no bridge at the address, start() fails within its timeout, saying so."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    drv = ArmBridge("127.0.0.1", port, timeout_s=0.2)
    with pytest.raises(HardwareError, match="no state from the arm bridge"):
        drv.start()


def test_quiet_host_brakes_the_arm() -> None:
    """With the PA10's watchdog, after velocity commands stop the arm brakes and reports
    BRAKED | WATCHDOG."""
    arm = FakeArm(Q0).start()
    bridge = ArmBridge(arm.host, arm.command_port, timeout_s=1.0)
    try:
        bridge.start()
        bridge.release_brakes()
        bridge.command(np.full(7, 0.01))
        s = bridge.wait_for(lambda s: s.status != 0, BOUND_S)
        assert s is not None and s.status == BRAKED | WATCHDOG
        assert np.array_equal(s.qd_rad_s, np.zeros(7))
    finally:
        bridge.close()
        arm.stop()


def test_ignored_commands_are_unacknowledged(fake_arm: FakeArm, bridge: ArmBridge) -> None:
    """When the arm stops acknowledging, command_acked() turns False after ack_window."""
    fake_arm.ignore_commands()
    for _ in range(bridge.ack_window + 1):
        bridge.command(np.zeros(7))
    assert not bridge.command_acked()


def test_non_finite_command_stops_and_raises(bridge: ArmBridge) -> None:
    """A NaN command is never sent: the driver stops the arm and raises HardwareError."""
    with pytest.raises(HardwareError, match="non-finite"):
        bridge.command(np.array([np.nan, 0, 0, 0, 0, 0, 0]))
    with pytest.raises(HardwareError, match="shape"):
        bridge.command(np.zeros(6))


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(packets=st.lists(st.binary(max_size=200), min_size=1, max_size=8))
def test_fuzzed_states_never_kill_the_driver(
    fake_arm: FakeArm, bridge: ArmBridge, packets: list[bytes]
) -> None:
    """Random datagrams into the arm driver's socket are counted and the link goes on."""
    before = bridge.link_stats().bad_packets
    for p in packets:
        fake_arm.send_raw(p)
    seq = bridge.read().seq
    assert bridge.wait_for(lambda s: s.seq > seq, BOUND_S) is not None
    assert bridge._thread is not None and bridge._thread.is_alive()
    # A state already in flight when `seq` was read can satisfy the wait before the raw
    # datagrams are processed: wait (bounded) until every bad one has been counted.
    expected = before + sum(len(p) != STATE.size for p in packets)
    wait_until(lambda: bridge.link_stats().bad_packets >= expected)

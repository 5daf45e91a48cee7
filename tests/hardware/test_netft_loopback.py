"""The Net F/T driver against the fake box on loopback."""

from __future__ import annotations

import socket

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.errors import HardwareError
from app.hardware.fake_netft import FakeNetFT
from app.hardware.netft import NetFTDriver, fetch_calibration
from app.hardware.rdt import CMD_SET_BIAS, CMD_START_REALTIME, CMD_STOP
from tests._wait import BOUND_S, wait_until

from .conftest import WRENCH_S

pytestmark = pytest.mark.realtime


def _wait_n(drv: NetFTDriver, n: int) -> None:
    """Wait until n more records were accepted (HardwareError if the stream stalls)."""
    seq = None
    for _ in range(n):
        s = drv.wait_for_sample(seq, BOUND_S)
        if s is None:
            raise HardwareError("stream stalled")
        seq = s.seq


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_calibration_comes_from_netftapi2(fake_ft: FakeNetFT, netft: NetFTDriver) -> None:
    """The driver scales by the box's cfgcpf/cfgcpt and reports the wrench in SI."""
    assert netft.calibration == fake_ft.calibration
    assert netft.calibration.counts_per_force != netft.calibration.counts_per_torque
    s = netft.read()
    assert s is not None and np.allclose(s.wrench_S, WRENCH_S, atol=1e-5)
    assert fake_ft.requests[0] == (CMD_START_REALTIME, 0)


def test_config_counts_skip_http(fake_ft: FakeNetFT) -> None:
    """Counts given in the config are used as is (no HTTP request needed)."""
    cpf, cpt = fake_ft.calibration.counts_per_force, fake_ft.calibration.counts_per_torque
    drv = NetFTDriver(fake_ft.host, fake_ft.rdt_port, 1, cpf * 2, cpt, timeout_s=1.0)
    drv.start()
    try:
        s = drv.wait_for_sample(None, BOUND_S)
        assert s is not None and np.allclose(s.wrench_S[:3], WRENCH_S[:3] / 2, atol=1e-5)
    finally:
        drv.close()


def test_tare_and_stop_reach_the_box(fake_ft: FakeNetFT, netft: NetFTDriver) -> None:
    """tare() sends the bias request (the wrench reads zero after it); close() stops."""
    netft.tare()
    _wait_n(netft, 5)
    s = netft.read()
    assert s is not None and np.allclose(s.wrench_S, 0.0, atol=1e-5)
    netft.close()
    # The STOP datagram is in flight when close() returns: wait for the box to take it.
    wait_until(lambda: fake_ft.requests[-1] == (CMD_STOP, 0), what="the STOP request")
    assert (CMD_SET_BIAS, 0) in fake_ft.requests


def test_no_device_is_a_hardware_error() -> None:
    """Starting against a port where nothing answers raises HardwareError in timeout_s."""
    drv = NetFTDriver("127.0.0.1", _free_udp_port(), 1, 1.0, 1.0, timeout_s=0.2)
    with pytest.raises(HardwareError, match="no RDT record"):
        drv.start()
    with pytest.raises(HardwareError, match="netftapi2.xml"):
        fetch_calibration("127.0.0.1", _free_udp_port(), 0.2)


def test_ten_seconds_at_1khz_lose_nothing(fake_ft: FakeNetFT, netft: NetFTDriver) -> None:
    """10 s of 1 kHz streaming over loopback: 10 000 records, none lost or out of order."""
    _wait_n(netft, 10_000)
    st_ = netft.stats()
    assert st_.received >= 10_000
    assert (st_.lost, st_.out_of_order, st_.bad_packets) == (0, 0, 0)


def test_drops_are_counted_as_lost(fake_ft: FakeNetFT, netft: NetFTDriver) -> None:
    """Dropping 7 records shows 7 lost and a non-zero rolling lost fraction."""
    fake_ft.drop(7)
    _wait_n(netft, 20)
    st_ = netft.stats()
    assert st_.lost == 7 and st_.lost_fraction > 0.0


def test_reordered_records_are_late_not_lost(fake_ft: FakeNetFT, netft: NetFTDriver) -> None:
    """Swapped pairs count as out of order, not lost, and the sample never goes back."""
    fake_ft.reorder(5)
    seqs = []
    for _ in range(40):
        s = netft.wait_for_sample(seqs[-1] if seqs else None, BOUND_S)
        assert s is not None
        seqs.append(s.seq)
    st_ = netft.stats()
    assert st_.out_of_order == 5 and st_.lost == 0
    assert all(b > a for a, b in zip(seqs, seqs[1:], strict=False))


def test_corrupt_packets_are_counted(fake_ft: FakeNetFT, netft: NetFTDriver) -> None:
    """Malformed packets are counted as bad; the records they replaced are lost."""
    fake_ft.corrupt(6)
    _wait_n(netft, 20)
    st_ = netft.stats()
    assert st_.bad_packets == 6 and st_.lost == 6


def test_status_word_is_reported(fake_ft: FakeNetFT, netft: NetFTDriver) -> None:
    """A non-zero status word reaches WrenchSample.status and the status-fault counter."""
    fake_ft.set_status(0x40000000)
    _wait_n(netft, 3)
    s = netft.read()
    assert s is not None and s.status == 0x40000000 and netft.stats().status_faults > 0


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(packets=st.lists(st.binary(max_size=120), min_size=1, max_size=8))
def test_fuzzed_datagrams_never_kill_the_driver(
    fake_ft: FakeNetFT, netft: NetFTDriver, packets: list[bytes]
) -> None:
    """Random datagrams into the driver's socket are counted; the stream goes on."""
    for p in packets:
        fake_ft.send_raw(p)
    _wait_n(netft, 5)  # resynchronized on the real stream within a few records
    assert netft._thread is not None and netft._thread.is_alive()
    s = netft.read()
    assert s is not None and np.allclose(s.wrench_S, WRENCH_S, atol=1e-5)


def test_status_faults_between_reads_are_drained(fake_ft: FakeNetFT, netft: NetFTDriver) -> None:
    """A one-record status fault is kept for drain_status_faults() even after healthy
    records replaced it as the latest sample; a second drain has nothing."""
    assert netft.drain_status_faults() is None
    fake_ft.saturate("Fz", 1, status=0x80020000)
    wait_until(lambda: netft.stats().status_faults, what="the status fault to arrive")
    s = netft.wait_for_sample(netft.read().seq, BOUND_S)  # type: ignore[union-attr]
    assert s is not None and s.status == 0
    f = netft.drain_status_faults()
    assert f is not None and f.records == 1 and f.first_status == 0x80020000
    assert netft.drain_status_faults() is None

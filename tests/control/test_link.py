"""The communication link (delay, jitter, loss) and the robot's arrival clock of a plan."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app import config
from app.control.link import ArrivalClock, Link, LinkParams
from app.errors import ConfigError, ControllerError

N = 20_000


def _delays(params: LinkParams, seed: int = 1) -> tuple[np.ndarray, int]:
    link: Link[int] = Link(params, seed)
    pkts = [link.send(0.001 * i, i) for i in range(N)]
    d = np.array([p.delay_s for p in pkts if not p.lost])
    return d, sum(p.lost for p in pkts)


def test_delay_statistics_match_the_uniform_jitter_closed_form() -> None:
    """Delays lie in [delay, delay + jitter] with mean delay + j/2 and variance j^2/12
    (4-sigma bounds on the sample moments of N draws)."""
    p = LinkParams(delay_s=0.25, jitter_s=0.04)
    d, lost = _delays(p)
    assert lost == 0 and len(d) == N
    assert d.min() >= 0.25 and d.max() <= 0.29
    var = p.jitter_s**2 / 12.0
    assert abs(d.mean() - p.mean_delay_s) < 4.0 * math.sqrt(var / N)
    # variance of the sample variance of U(0, j): (j^4/80 - var^2) / N
    sd_var = math.sqrt((p.jitter_s**4 / 80.0 - var**2) / N)
    assert abs(d.var() - var) < 4.0 * sd_var


def test_loss_fraction_is_binomial() -> None:
    """The lost fraction is within 4 binomial standard deviations of ``loss``."""
    p = LinkParams(delay_s=0.0, loss=0.1)
    _, lost = _delays(p)
    assert abs(lost / N - 0.1) < 4.0 * math.sqrt(0.1 * 0.9 / N)


def test_loss_does_not_change_the_delays_of_the_same_seed() -> None:
    """Two draws per packet always: with and without loss, a delivered packet has the
    same delay for the same seed."""
    a: Link[int] = Link(LinkParams(0.1, 0.05, 0.0), seed=7)
    b: Link[int] = Link(LinkParams(0.1, 0.05, 0.3), seed=7)
    for i in range(200):
        pa, pb = a.send(float(i), i), b.send(float(i), i)
        if not pb.lost:
            assert pb.arrival_s == pa.arrival_s


def test_a_seed_repeats_and_another_differs() -> None:
    """The same seed gives the same delays; another seed different ones."""
    p = LinkParams(0.0, 1.0)
    d1, _ = _delays(p, seed=3)
    d2, _ = _delays(p, seed=3)
    d3, _ = _delays(p, seed=4)
    np.testing.assert_array_equal(d1, d2)
    assert not np.array_equal(d1, d3)


def test_receive_hands_out_packets_when_they_arrive_in_arrival_order() -> None:
    """On a simulated clock: nothing before the delay, then everything arrived, sorted
    by arrival time; each packet once."""
    link: Link[str] = Link(LinkParams(2.0, 0.5), seed=0)
    sent = [link.send(t, f"p{t}") for t in (0.0, 0.1, 0.2, 0.3)]
    assert link.receive(1.999) == []
    got = []
    for t in np.arange(2.0, 3.0, 0.001):
        got += link.receive(float(t))
    assert sorted(p.seq for p in got) == [0, 1, 2, 3]
    assert [p.arrival_s for p in got] == sorted(p.arrival_s for p in sent)
    assert all(2.0 <= p.delay_s <= 2.5 for p in got)
    assert link.in_flight == 0 and link.delivered == 4 and link.receive(10.0) == []


def test_a_zero_delay_link_delivers_at_the_send_time() -> None:
    """The lab link: a packet sent at t arrives at t exactly."""
    link: Link[int] = Link(LinkParams(0.0), seed=0)
    link.send(1.5, 1)
    assert [p.payload for p in link.receive(1.5)] == [1]


def test_bad_link_parameters_are_refused() -> None:
    """Negative or non-finite delays, and loss outside [0, 1), are refused."""
    for kw in ({"delay_s": -1.0}, {"delay_s": math.nan}, {"delay_s": 0.0, "loss": 1.0}):
        with pytest.raises(ControllerError):
            LinkParams(**kw)  # type: ignore[arg-type]


def test_link_presets_and_the_asteroid_scale() -> None:
    """lab is 0 s, leo 0.25 s; asteroid is Itokawa's 960 s light time times the scale;
    custom uses delay_s, jitter_s, loss; out-of-range values name their YAML path."""
    cfg = config.load()
    assert cfg.link.delay_jitter_loss == (0.0, 0.0, 0.0)
    assert config.with_values(cfg, {"link.preset": "leo"}).link.delay_jitter_loss[0] == 0.25
    ast = config.with_values(cfg, {"link.preset": "asteroid"}).link
    assert ast.delay_jitter_loss[0] == pytest.approx(config.ASTEROID_LIGHT_TIME_S / 480.0)
    assert ast.delay_jitter_loss[0] == pytest.approx(2.0)
    real = config.with_values(cfg, {"link.preset": "asteroid", "link.asteroid_time_scale": 1.0})
    assert real.link.delay_jitter_loss[0] == 960.0
    custom = config.with_values(
        cfg, {"link.preset": "custom", "link.delay_s": 0.5, "link.loss": 0.2}
    )
    assert custom.link.delay_jitter_loss == (0.5, 0.0, 0.2)
    with pytest.raises(ConfigError, match=r"link\.loss"):
        config.with_values(cfg, {"link.loss": 0.95})


def test_a_step_starts_at_its_arrival_time() -> None:
    """Steps arrive late by a constant delay: the plan time is the robot time minus the
    first arrival, each step's part evaluated from its own arrival (simulated clock)."""
    clock = ArrivalClock([0.0, 1.0, 3.0], [1.0, 1.5, 0.5])
    link: Link[int] = Link(LinkParams(0.7), seed=0)
    for k, t0 in enumerate(clock.t_start_s):
        link.send(t0, k)
    taus = {}
    for t in np.round(np.arange(0.0, 5.0, 0.001), 6):
        for pkt in link.receive(float(t)):
            assert clock.arrive(pkt.payload, float(t))
        taus[float(t)] = clock.plan_time_s(float(t))
    assert taus[0.699] is None
    assert taus[0.7] == 0.0
    assert taus[1.2] == pytest.approx(0.5)
    assert taus[1.7] == pytest.approx(1.0)  # step 1 arrived at 1.7
    assert taus[2.9] == pytest.approx(2.2)
    assert taus[3.6] == pytest.approx(2.5)  # step 1 ended (robot 3.2 s): holds its end
    assert taus[3.7] == pytest.approx(3.0)  # step 2 just arrived
    assert taus[4.2] == pytest.approx(3.5)  # the last step ran to its end and holds
    assert clock.finished(4.2) and not clock.finished(4.19)


def test_a_late_step_holds_the_previous_end_and_stale_steps_are_ignored() -> None:
    """Step 1 arrives late: the robot holds step 0's end meanwhile; step 2 arriving
    before step 1 makes step 1 stale."""
    clock = ArrivalClock([0.0, 1.0, 2.0], [1.0, 1.0, 1.0])
    clock.arrive(0, 0.0)
    assert clock.plan_time_s(1.5) == 1.0  # step 0 ended at 1.0, holds
    assert clock.arrive(2, 1.6)
    assert not clock.arrive(1, 1.7)
    assert clock.stale == [1] and clock.arrived_s[1] is None
    assert clock.plan_time_s(2.1) == pytest.approx(2.5)
    assert not clock.arrive(2, 2.2)  # a repeat


def test_a_delay_free_plan_time_is_the_session_time_exactly() -> None:
    """Arrivals off the cycle grid by float error: with the cycle as quantum, the plan time
    is the robot's time itself (bit for bit), as in the preview."""
    clock = ArrivalClock([0.0, 0.4], [0.4, 9.6], quantum_s=0.001)
    clock.arrive(0, 1.1e-16)
    t = -0.7 + 710 * 0.001
    assert clock.plan_time_s(t) == t
    clock.arrive(1, 0.40000000000000013)
    assert clock.plan_time_s(0.5) == 0.5

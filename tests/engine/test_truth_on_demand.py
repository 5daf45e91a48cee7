"""Ground truth costs a kinematics pass and the contact forces: the session reads it only
when a recorder, the history or the caller uses it."""

import numpy as np
import pytest

from app import config
from app.engine.session import Session
from app.errors import EmulatorError


def _run_into_emulation(s: Session, after_s: float = 0.02) -> list:
    s.start()
    recs = []
    while s.t_s < after_s:
        recs.append(s.step())
    return recs


def test_no_truth_computed_when_nothing_uses_it():
    """Without a recorder or history, a run through settling, launch and emulation never
    asks the simulated rig for its ground truth, and the records carry none."""
    cfg = config.load("astro_landing", ["experiment.reference=false"])
    s = Session(cfg, keep_history=False)
    recs = _run_into_emulation(s)
    assert s.controller.mode == "emulate"
    assert s.rig.truth_reads == 0  # type: ignore[attr-defined]
    assert all(r.truth is None and r.q_arm_true_rad is None for r in recs)


def test_reference_world_reads_truth_once_at_its_launch():
    """The reference world starts from the testbed's true state: one read, at launch."""
    cfg = config.load("astro_landing")
    s = Session(cfg, keep_history=False)
    recs = _run_into_emulation(s)
    assert s.rig.truth_reads == 1  # type: ignore[attr-defined]
    assert recs[-1].reference is not None and recs[-1].truth is None


def test_history_gets_truth_every_cycle():
    """A headless run keeps its history for the summary: truth in every record."""
    cfg = config.load("astro_landing", ["experiment.reference=false"])
    s = Session(cfg)
    recs = _run_into_emulation(s)
    assert s.rig.truth_reads == len(recs)  # type: ignore[attr-defined]
    assert all(r.truth is not None for r in recs)
    assert len(s.history.truth) == sum(r.t_s >= 0.0 for r in recs)


@pytest.mark.parametrize(
    ("experiment", "until_s"), [("astro_landing", 0.05), ("impedance_case1", 0.6)]
)
def test_reading_the_truth_changes_no_physics(experiment: str, until_s: float):
    """The records are the same bit for bit whether the session reads the rig's ground
    truth every cycle or never: the limb servos' gravity feed-forward (astro_landing) and a
    push (impedance_case1's pulse) see the state of the cycle either way, not the
    kinematics a truth read happened to leave."""
    cfg = config.load(experiment, ["experiment.reference=false"])
    runs = []
    for every in (True, False):
        s = Session(cfg, keep_history=False, truth_every_cycle=every)
        s.start()
        data = s.rig.data  # type: ignore[attr-defined]
        states = []
        while s.t_s < until_s:
            r = s.step()
            states.append(np.r_[data.qpos, data.qvel, r.wrench_raw_S, r.qd_cmd_rad_s])
        runs.append(np.array(states))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_unrecorded_steps_are_the_recorded_ones():
    """step_unrecorded runs the cycle step() runs: through settling, launch and emulation
    the same cycle times and raw wrenches and the same testbed state, bit for bit; a
    session that keeps its history refuses it (its records would be missing)."""
    cfg = config.load("astro_landing", ["experiment.reference=false"])
    recorded = Session(cfg, keep_history=False, truth_every_cycle=False)
    unrecorded = Session(cfg, keep_history=False, truth_every_cycle=False)
    recs = _run_into_emulation(recorded)
    unrecorded.start()
    got = [unrecorded.step_unrecorded() for _ in recs]
    assert unrecorded.controller.mode == "emulate"
    assert [t for t, _ in got] == [r.t_s for r in recs]
    np.testing.assert_array_equal([w for _, w in got], [r.wrench_raw_S for r in recs])
    np.testing.assert_array_equal(unrecorded.rig.data.qpos, recorded.rig.data.qpos)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(unrecorded.rig.data.qvel, recorded.rig.data.qvel)  # type: ignore[attr-defined]
    with pytest.raises(EmulatorError, match="step_unrecorded"):
        Session(cfg).step_unrecorded()

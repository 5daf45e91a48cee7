"""Ground truth per state and taped then derived after the run: one truth, bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app import config
from app.config import Config
from app.engine.session import Session
from app.sim.reference import ReferenceWorld
from app.sim.truth import TruthTape, read_body_truth, stack_truths
from app.types.telemetry import BodyTruth


def _assert_same(taped: BodyTruth, per_cycle: BodyTruth) -> None:
    for f in dataclasses.fields(BodyTruth):
        np.testing.assert_array_equal(getattr(taped, f.name), getattr(per_cycle, f.name), f.name)


def test_taped_testbed_truth_is_the_per_cycle_truth():
    """On the testbed through settling, launch, free flight and touch-down, the tape's
    derived truth equals rig.truth() read at the end of every cycle, bit for bit (pose,
    twist, limbs, foot forces, com); the state after the run is still the rig's."""
    cfg = config.load(
        "astro_landing", ["experiment.reference=false", "experiment.start_height_m=0.02"]
    )
    s = Session(cfg, keep_history=False)
    s.start()
    rig = s.rig
    tape = TruthTape(rig.model, rig.ids, 2000)  # type: ignore[attr-defined]
    truths = []
    while s.t_s < 0.3:
        s.step()
        tape.record(rig.data)  # type: ignore[attr-defined]
        truths.append(rig.truth().robot)
    taped = tape.truth()
    assert taped.p_B_W.shape == (tape.n, 3) and tape.n == len(truths)
    _assert_same(taped, stack_truths(truths))
    touching = np.linalg.norm(taped.foot_force_W, axis=-1).max(axis=-1) > 0.0
    assert 0 < touching.sum() < tape.n  # the comparison went through free flight and contact


@pytest.mark.parametrize("extra_kg", [2.0, -0.5])
def test_taped_reference_truth_takes_the_virtual_mass_out_as_read_body_truth(extra_kg: float):
    """In the reference world (a virtual mass added at B, or taken off its base) the taped
    com and com velocity are read_body_truth's, bit for bit, through a bounce, and so is
    what the world's own reader (bound once, at construction) reads every cycle."""
    cfg = Config()
    world = ReferenceWorld(cfg, extra_kg, np.full(3, 0.01))
    world.reset(
        np.array([0.6, 0.0, 0.3]), np.array([1.0, 0, 0, 0]), np.r_[0.02, 0, -0.4, 0, 0.3, 0]
    )
    tape = TruthTape(world.model, world.ids, 400)
    truths, bound = [], []
    for _ in range(400):
        world.step(cfg.loop.dt)
        tape.record(world.data)
        truths.append(read_body_truth(world.model, world.data, world.ids))
        bound.append(world.truth())
    taped = tape.truth()
    _assert_same(taped, stack_truths(truths))
    _assert_same(taped, stack_truths(bound))
    assert np.abs(taped.com_W - taped.p_B_W).max() > 0.0
    assert np.linalg.norm(taped.foot_force_W, axis=-1).max() > 0.0


def test_a_full_tape_refuses_another_row():
    """record() past the rows it was given is an error, not a silent overwrite."""
    world = ReferenceWorld(Config(), 1.0, np.full(3, 0.01))
    tape = TruthTape(world.model, world.ids, 1)
    tape.record(world.data)
    with pytest.raises(IndexError, match="all 1 rows"):
        tape.record(world.data)

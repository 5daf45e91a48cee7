"""The reference world rolled out ahead on a worker thread gives the truths of the world
stepped cycle by cycle, bit for bit, in flight (mujoco.rollout) and in contact (stepped)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app import config
from app.errors import EmulatorError
from app.model.emulated import emulated_body
from app.sim.reference import ReferenceWorld
from app.sim.reference_ahead import ReferenceAhead
from app.types.telemetry import BodyTruth

CFG = config.load("astro_landing")


def _world(extra_kg: float | None = None) -> ReferenceWorld:
    """astro_landing's reference world 0.1 m above its landing, falling at 0.13 m/s."""
    body = emulated_body(CFG)
    extra = body.extra_mass_kg if extra_kg is None else extra_kg
    world = ReferenceWorld(CFG, extra, body.extra_inertia_diag)
    quat = np.array([np.cos(0.02), np.sin(0.02), 0.0, 0.0])  # a little roll: feet land apart
    world.reset(np.array([0.6, 0.0, 0.33]), quat, np.r_[0.01, 0.0, -0.13, 0.0, 0.0, 0.05])
    return world


def _assert_same(a: BodyTruth, b: BodyTruth, i: int) -> None:
    for f in dataclasses.fields(BodyTruth):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert x.shape == y.shape and np.array_equal(x, y), f"cycle {i}: {f.name}"


@pytest.mark.parametrize("extra_kg", [None, -0.5])
def test_ahead_truths_are_the_stepped_worlds_bit_for_bit(extra_kg: float | None) -> None:
    """Through 0.75 s of flight, the touch-down and the rebound, each cycle's truth taken
    from the worker equals ReferenceWorld.step + truth of a world started alike, every
    field to the last bit (a virtual mass added at B, or taken off its base); the worker
    went through both of its paths, and its contact cycles carry the foot forces."""
    stepped, ahead = _world(extra_kg), ReferenceAhead(_world(extra_kg), CFG.loop.dt)
    try:
        contact = 0
        for i in range(1800):
            stepped.step(CFG.loop.dt)
            want = stepped.truth()
            _assert_same(want, ahead.next(), i)
            contact += bool(np.abs(want.foot_force_W).sum() > 0.0)
    finally:
        ahead.close()
    assert contact > 20
    assert ahead.rolled > 1000 and ahead.stepped > contact


def test_closed_ahead_stops_its_worker_and_refuses_more() -> None:
    """close() ends the worker thread; next() then says it is closed, not a stale value."""
    ahead = ReferenceAhead(_world(), CFG.loop.dt)
    ahead.next()
    ahead.close()
    assert not ahead._thread.is_alive()
    with pytest.raises(EmulatorError, match="closed"):
        ahead.next()


def test_a_period_of_no_whole_physics_steps_is_refused() -> None:
    """A control period that is not a whole number of the world's physics steps fails."""
    with pytest.raises(EmulatorError, match="whole physics steps"):
        ReferenceAhead(_world(), 0.00075)

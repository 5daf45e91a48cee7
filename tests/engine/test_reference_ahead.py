"""A headless session with its reference world rolled out ahead (a worker thread) keeps
the same records and summary as one that steps it in its cycle, to the last bit."""

from __future__ import annotations

import dataclasses

import numpy as np

from app import config
from app.engine.session import Session
from app.experiments.runner import summarize
from app.types.results import to_builtins
from app.types.telemetry import BodyTruth


def _run(cfg: config.Config, ahead: bool) -> Session:
    s = Session(cfg, reference_ahead=ahead)
    s.start()
    while not s.done:
        s.step()
    s.finish()
    return s


def test_rolled_ahead_reference_keeps_every_record_and_the_summary() -> None:
    """astro_landing through its touch-down and rebound: every cycle's reference truth,
    the testbed's truth and the summary (emulation, reference, fidelity) are the same
    with the reference world rolled ahead as stepped in the cycle."""
    cfg = config.load("astro_landing", ["loop.pacing=free", "experiment.duration_s=3.8"])
    stepped, ahead = _run(cfg, False), _run(cfg, True)
    a, b = stepped.history, ahead.history
    assert len(a.reference) == len(b.reference) > 3000
    for i, (x, y) in enumerate(zip(a.reference, b.reference, strict=True)):
        for f in dataclasses.fields(BodyTruth):
            assert np.array_equal(getattr(x, f.name), getattr(y, f.name)), (i, f.name)
    assert np.array_equal([t.p_B_W for t in a.truth], [t.p_B_W for t in b.truth])
    want = to_builtins(summarize(stepped))
    assert want["reference"]["contact"] is True
    assert to_builtins(summarize(ahead)) == want
    assert ahead._ahead is None  # finish() stopped the worker


def test_a_schedule_with_a_push_steps_its_reference_in_the_cycle() -> None:
    """A pulse pushes the reference world at its pose each physics step: such a session
    does not roll its reference ahead, whatever it was asked."""
    cfg = config.load(
        "astro_landing",
        [
            "loop.pacing=free",
            "experiment.pulse={start_s: 0.5, duration_s: 0.1, wrench_W: [0, 0, 1, 0, 0, 0]}",
        ],
    )
    assert cfg.experiment.pulse is not None
    s = Session(cfg, reference_ahead=True)
    s.start()
    while s.controller.mode != "emulate":
        s.step()
    s.step()
    assert s.reference is not None and s._ahead is None
    s.rig.close()

"""The template cycle encoder writes exactly the reference encoder's bytes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.config import Config
from app.errors import RecordingError
from app.recording import channels as ch
from app.recording import messages as msgs
from app.recording.cycle_encoder import CycleEncoder
from app.types.telemetry import CycleRecord
from tests.recording import synth

MOUNT = msgs.MountChain.from_config(Config())
NS = 1_797_728_544_879_444_979


def _variants(rng: np.random.Generator) -> list[CycleRecord]:
    """Records of every layout: truth / reference / true arm angles present or not, 0 to 6
    feet, no limbs, non-finite values, no extra."""
    out = []
    for i in range(60):
        rec = synth.cycle(rng, i, truth=bool(i % 2), reference=bool(i // 2 % 2))
        if i % 5 == 0:
            rec = dataclasses.replace(rec, q_arm_true_rad=None, extra={})
        if rec.truth is not None and i % 3 == 0:
            n = int(rng.integers(0, 7))
            rec = dataclasses.replace(rec, truth=synth.body(rng, n_feet=n))
        if rec.reference is not None and i % 7 == 0:
            body = dataclasses.replace(rec.reference, q_limbs_rad=np.zeros(0))
            rec = dataclasses.replace(rec, reference=body)
        if i % 4 == 3:
            rec = synth.non_finite(rec)
        out.append(rec)
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_same_bytes_as_the_reference_on_every_layout(seed: int) -> None:
    """Byte-identical messages, in the same order, for records of every layout, and with
    decimated topics left out (the template is reused across records of a layout)."""
    rng = np.random.default_rng(seed)
    enc = CycleEncoder()
    skips = [frozenset(), frozenset({"/tf"}), frozenset({"/arm/joint_states", "/contacts"})]
    for i, rec in enumerate(_variants(rng) * 2):
        skip = skips[i % 3]
        want = msgs.cycle_messages(rec, NS + i * 999_999, MOUNT, skip)
        assert enc.messages(rec, NS + i * 999_999, MOUNT, skip) == want, i
    assert {t for t, _ in want} <= set(ch.CYCLE_TOPICS)


def test_a_layout_the_reference_refuses_is_refused() -> None:
    """Arm arrays of the wrong length: the reference's error, not a wrong message."""
    rec = dataclasses.replace(synth.cycles(1)[0], q_arm_rad=np.zeros(6))
    with pytest.raises(RecordingError, match="joint states"):
        CycleEncoder().messages(rec, NS, MOUNT, frozenset())

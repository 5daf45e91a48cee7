"""The emulation preview's predictions stay what they were, to the last bit, for every
shipped plan: a SHA-256 of each array of its WorldRun (shape, dtype and bytes) against the
digests captured in data/emulation_preview_digests.json.

A change meant to make the preview faster must leave them alone. Regenerate the file only
when a change of the physics or of the controller's maths is meant to move the predictions,
and say why in the commit (from the repository root):
``python -c 'from tests.experiments.test_preview_digests import write; write()'``
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

import app
from app import config
from app.experiments.plans import load_plan
from app.experiments.preview import plan_config, predict_emulation

DATA = Path(__file__).parent / "data" / "emulation_preview_digests.json"
PLANS = sorted(p.stem for p in (Path(app.__file__).parent / "config_data" / "plans").glob("*.yaml"))
CFG = config.load()


def _digest(value: object) -> str:
    """SHA-256 of an array's shape, dtype and bytes; a non-array (the fault) as its repr."""
    if not isinstance(value, np.ndarray):
        return repr(value)
    a = np.ascontiguousarray(value)
    h = hashlib.sha256(f"{a.shape} {a.dtype.str}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def run_digests(plan_name: str) -> dict[str, str]:
    """Field name -> digest of the plan's emulation preview."""
    plan = load_plan(plan_name, CFG)
    run = predict_emulation(plan, plan_config(plan, CFG))
    return {f.name: _digest(getattr(run, f.name)) for f in dataclasses.fields(run)}


def write() -> None:
    """Capture the digests of every shipped plan into DATA."""
    DATA.write_text(json.dumps({p: run_digests(p) for p in PLANS}, indent=1, sort_keys=True))


@pytest.mark.parametrize("plan_name", PLANS)
def test_emulation_preview_is_unchanged_to_the_bit(plan_name: str) -> None:
    """Every array of the plan's emulation preview (trajectories, F/T readings, arm angles,
    flange positions) and its fault are the captured ones, bit for bit."""
    want = json.loads(DATA.read_text())[plan_name]
    got = run_digests(plan_name)
    assert got == want, [k for k in want if got.get(k) != want[k]]

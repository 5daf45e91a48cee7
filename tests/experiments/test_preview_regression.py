"""The emulation preview's predictions stay what they were for every shipped plan: for each
array of its WorldRun, every column's mean and largest magnitude against the values captured
in data/emulation_preview_summary.json, to 1e-6 of the column's largest magnitude (contact
flags: to two cycles), and the fault the same.

Not bit for bit: the last bits depend on the machine (numba compiles for the host CPU,
OpenBLAS picks its kernels by CPU, and CI may run on another one or on aarch64). Inputs
moved by one ulp (the tracking gain and the foot radius) move these summaries by at most
3e-8 of their scale on every shipped plan, so 1e-6 leaves room for the machine and none for a
change of the physics or the controller's maths. That the preview's fast path is the plain
per-cycle run to the last bit, on this machine, is tests/experiments/test_preview_fast_path.py.

Regenerate the file only when a change of the physics or of the controller's maths is
meant to move the predictions, and say why in the commit (from the repository root):
``python -c 'from tests.experiments.test_preview_regression import write; write()'``
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from app import config
from app.experiments.plans import list_plans, load_plan
from app.experiments.preview import plan_config, predict_emulation

DATA = Path(__file__).parent / "data" / "emulation_preview_summary.json"
PLANS = list_plans()
CFG = config.load()
REL_OF_SCALE = 1e-6
"""Tolerance of a column's mean and largest magnitude, relative to that magnitude."""
FLAG_CYCLES = 2
"""Tolerance of a boolean column's count of true cycles."""


def summary(plan_name: str) -> dict[str, object]:
    """Field name -> {'n', 'mean', 'max_abs'} per column of the plan's emulation preview
    arrays (a non-array field, the fault, as its repr)."""
    plan = load_plan(plan_name, CFG)
    run = predict_emulation(plan, plan_config(plan, CFG))
    out: dict[str, object] = {}
    for f in dataclasses.fields(run):
        v = getattr(run, f.name)
        if not isinstance(v, np.ndarray):
            out[f.name] = repr(v)
            continue
        a = v.astype(float).reshape(len(v), -1)
        out[f.name] = {
            "n": len(a),
            "bool": v.dtype == bool,
            "mean": a.mean(axis=0).tolist(),
            "max_abs": np.abs(a).max(axis=0).tolist(),
        }
    return out


def write() -> None:
    """Capture the summaries of every shipped plan into DATA."""
    DATA.write_text(json.dumps({p: summary(p) for p in PLANS}, indent=1, sort_keys=True))


def _differences(want: dict, got: dict) -> list[str]:
    out = [f"fields {sorted(want)} != {sorted(got)}"] if set(want) != set(got) else []
    for name in want.keys() & got.keys():
        w, g = want[name], got[name]
        if not isinstance(w, dict) or not isinstance(g, dict):
            out += [] if w == g else [f"{name}: {w!r} != {g!r}"]
            continue
        if w["n"] != g["n"] or len(w["mean"]) != len(g["mean"]):
            out.append(f"{name}: {w['n']} rows of {len(w['mean'])} != {g['n']} of {len(g['mean'])}")
            continue
        scale = np.asarray(w["max_abs"])
        tol = FLAG_CYCLES / w["n"] if w["bool"] else REL_OF_SCALE * scale
        for key in ("mean", "max_abs"):
            err = np.abs(np.asarray(g[key]) - np.asarray(w[key]))
            bad = np.flatnonzero(err > tol)
            out += [f"{name} {key}[{i}]: {w[key][i]!r} -> {g[key][i]!r}" for i in bad]
    return out


@pytest.mark.parametrize("plan_name", PLANS)
def test_emulation_preview_predicts_what_it_did(plan_name: str) -> None:
    """Every array of the plan's emulation preview (trajectories, F/T readings, arm angles,
    flange positions, contact flags) summarises as captured, and its fault is the same."""
    want = json.loads(DATA.read_text())[plan_name]
    assert _differences(want, summary(plan_name)) == []


def test_the_comparison_sees_a_change_of_one_part_in_a_hundred_thousand() -> None:
    """The tolerance is tight: the captured summary moved by 1e-5 of a column's scale, or a
    contact flag by three cycles, is a difference."""
    want = json.loads(DATA.read_text())["soft_landing"]
    moved = json.loads(json.dumps(want))
    moved["v_B_W"]["mean"][2] += 1e-5 * want["v_B_W"]["max_abs"][2]
    moved["in_contact"]["mean"][0] += 3 / want["in_contact"]["n"]
    diffs = _differences(want, moved)
    assert len(diffs) == 2, diffs
    assert _differences(want, json.loads(json.dumps(want))) == []

"""Plan files: the shipped plans load, every error names the file and the YAML path,
postures resolve from the config, limits are enforced (app.experiments.plans)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from app import config
from app.errors import ConfigError
from app.experiments.plans import list_plans, load_plan, plan_from_data

REPO = Path(__file__).resolve().parents[2]
CFG = config.load()
GOOD = {
    "name": "ok",
    "asteroid": "itokawa",
    "steps": [{"posture": "crouch", "duration_s": 1.0}],
}


def _write(tmp_path: Path, data: dict) -> Path:
    p = tmp_path / "plan.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_shipped_plans_load():
    """soft_landing, hop, hop_escape and reach ship and load with the default config."""
    assert {"soft_landing", "hop", "hop_escape", "reach"} <= set(list_plans())
    for name in list_plans():
        plan = load_plan(name, CFG)
        assert plan.name == name and plan.duration_s > 0
        assert all(len(s.targets_rad) == 18 for s in plan.steps)


def test_repo_config_path_is_the_package_config():
    """config/plans/soft_landing.yaml from the repository root is the shipped plan (the
    `config` link to app/config_data is in git)."""
    p = REPO / "config" / "plans" / "soft_landing.yaml"
    assert p.resolve() == (config.PACKAGE_CONFIG_DIR / "plans" / "soft_landing.yaml").resolve()
    tracked = subprocess.run(
        ["git", "ls-files", "-s", "config"], cwd=REPO, capture_output=True, text=True
    ).stdout
    if tracked:  # a git checkout (not an sdist): the link itself is tracked
        assert tracked.startswith("120000")
    assert load_plan("config/plans/soft_landing.yaml" if Path.cwd() == REPO else p, CFG)


def test_named_posture_resolves_to_every_limb():
    """posture: crouch puts every limb at robot.limbs.postures.crouch [rad]."""
    plan = plan_from_data(GOOD, CFG)
    np.testing.assert_allclose(plan.steps[0].targets_rad, np.radians(np.tile([0, 0, 85], 6)))


def test_per_limb_targets_keep_the_other_limbs():
    """limbs: {2: [...], 5: reach} sets limbs 2 and 5; the others keep their targets."""
    data = dict(GOOD, steps=[{"limbs": {2: [10, 30, 60], 5: "reach"}, "duration_s": 2.0}])
    q = np.degrees(plan_from_data(data, CFG).steps[0].targets_rad).reshape(6, 3)
    np.testing.assert_allclose(q[1], [10, 30, 60])
    np.testing.assert_allclose(q[4], [0, 50, 35])
    np.testing.assert_allclose(q[[0, 2, 3, 5]], np.tile([0, 20, 70], (4, 1)))


def test_steps_follow_each_other_and_hold():
    """Steps start when the previous ends (or at at_s); hold_s keeps the targets."""
    data = dict(
        GOOD,
        steps=[
            {"posture": "crouch", "duration_s": 1.0},
            {"hold_s": 0.5},
            {"at_s": 2.0, "posture": "stance", "duration_s": 1.0, "interpolation": "linear"},
        ],
    )
    steps = plan_from_data(data, CFG).steps
    assert [s.t_start_s for s in steps] == [0.0, 1.0, 2.0]
    assert steps[1].interpolation == "hold" and steps[1].targets_rad == steps[0].targets_rad


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"steps": [{"posture": "crouch", "duration_s": -1}]}, r"steps\[0\]\.duration_s"),
        ({"steps": [{"posture": "squat", "duration_s": 1}]}, r"steps\[0\]\.posture: no posture"),
        ({"steps": [{"duration_s": 1}]}, r"steps\[0\]: .*exactly one of"),
        ({"steps": [{"limbs": {7: "reach"}, "duration_s": 1}]}, r"steps\[0\]\.limbs\.7"),
        ({"asteroid": "moon"}, r"asteroid: "),
        ({"approach": {"velocity_m_s": [0, 0, ".nan"]}}, r"approach\.velocity_m_s\[2\]"),
        ({"tilt": 3}, r"tilt: unknown key"),
        ({"horizon_s": 0.5}, r"horizon_s: 0.5 s ends before the steps"),
        ({"delay_compensation": "smith"}, r"delay_compensation: "),
    ],
)
def test_errors_name_the_file_and_the_yaml_path(tmp_path: Path, change: dict, match: str):
    """Every validation error starts with the file and names the YAML path."""
    data = dict(GOOD, **change)
    if change.get("approach", {}).get("velocity_m_s"):
        data["approach"] = {"velocity_m_s": [0, 0, float("nan")]}
    p = _write(tmp_path, data)
    with pytest.raises(ConfigError, match=match) as err:
        load_plan(p, CFG)
    assert str(err.value).startswith(str(p))


def test_a_bare_off_is_named_as_the_boolean_yaml_reads(tmp_path: Path):
    """`delay_compensation: off` unquoted is YAML's false: the error says to quote it."""
    p = _write(tmp_path, GOOD)
    p.write_text(p.read_text() + "delay_compensation: off\n")
    with pytest.raises(ConfigError, match=r"delay_compensation: .*got False \(quote it"):
        load_plan(p, CFG)


def test_a_plan_names_its_delay_compensation():
    """A plan's delay_compensation is the testbed's controller.delay_compensation.mode while
    it runs (the soft landing: the landing presets' predictor); without one the config's."""
    from app.experiments.preview import plan_config

    soft = load_plan("soft_landing", CFG)
    assert soft.delay_compensation == "predictor"
    assert plan_config(soft, CFG).controller.delay_compensation.mode == "predictor"
    plain = plan_from_data(GOOD, CFG)
    assert plain.delay_compensation is None
    assert plan_config(plain, CFG).controller.delay_compensation.mode == "lead"


def test_joint_limit_and_speed_limit(tmp_path: Path):
    """A target past robot.limbs.joint_limits_deg, or a ramp faster than
    max_velocity_rad_s (cubic: 1.5x the mean rate), is refused with the limit's path."""
    p = _write(tmp_path, dict(GOOD, steps=[{"limbs": {1: [0, 20, 170]}, "duration_s": 1}]))
    with pytest.raises(ConfigError, match=r"limb 1 knee target 170.0 deg .*joint_limits_deg\[2\]"):
        load_plan(p, CFG)
    # crouch -> reach: 50 deg of knee; cubic over 0.2 s peaks at 1.5 * 0.873 / 0.2 = 6.5 rad/s
    fast = [{"posture": "crouch", "duration_s": 1}, {"posture": "reach", "duration_s": 0.2}]
    p = _write(tmp_path, dict(GOOD, steps=fast))
    rule = r"max_velocity_rad_s\[1\] = 6 rad/s"
    with pytest.raises(ConfigError, match=r"steps\[1\]: limb 1 pitch moves at 6.54 rad/s.*" + rule):
        load_plan(p, CFG)
    fast[1]["interpolation"] = "linear"  # 4.4 rad/s
    assert load_plan(_write(tmp_path, dict(GOOD, steps=fast)), CFG).steps[1].duration_s == 0.2


def test_unknown_plan_lists_the_shipped_ones():
    """A name that is no plan lists the plans that exist."""
    with pytest.raises(ConfigError, match="unknown plan 'nope'; plans: .*soft_landing"):
        load_plan("nope", CFG)


def test_cli_preview_bad_plan_exits_2(tmp_path: Path):
    """`mgemu preview` of an invalid plan prints the error with its path, exit 2."""
    p = _write(tmp_path, dict(GOOD, steps=[{"posture": "crouch", "duration_s": 0}]))
    env = dict(os.environ, PYTHONPATH=str(REPO))
    code = "import sys; from app.cli import main; sys.exit(main())"
    r = subprocess.run(
        [sys.executable, "-c", code, "preview", str(p)], capture_output=True, text=True, env=env
    )
    assert r.returncode == 2
    assert f"error: {p}: invalid plan" in r.stderr and "steps[0].duration_s" in r.stderr

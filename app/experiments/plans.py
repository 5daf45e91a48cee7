r"""Teleoperation plans from YAML (``plans/*.yaml`` of the config directory, or any file).

A plan file, validated like the config (unknown keys, wrong types, NaN and out-of-range
values are a :class:`~app.errors.ConfigError` naming the file and the YAML path)::

    name: soft_landing
    asteroid: itokawa          # a gravity preset (controller.gravity.preset)
    horizon_s: 10              # how long to preview and run [s] (default: the steps' end)
    target_radius_m: 0.25      # B must stay in / land in this radius around its start (x, y)
    keep_contact: false        # true: must stay on the table (a reach while attached) ...
    attach_tolerance_m: 0.005  # ... B rising at most this above its first contact [m]
    max_contact_force_N: 100   # largest total contact force accepted [N]
    max_tilt_deg: 30           # largest tilt of B from its start attitude accepted [deg]
    approach:                  # B's initial state
      velocity_m_s: [0, 0, -0.03]
      attitude_rpy_deg: [0, 0, 0]
      angular_velocity_rad_s: [0, 0, 0]
      clearance_m: 0.02        # lowest foot above the table; 0: resting on it
    steps:                     # one after the other (at_s: start later; the gap holds)
      - {posture: crouch, duration_s: 0.4, interpolation: cubic, label: crouch}
      - {hold_s: 2.0}
      - {limbs: {1: reach, 4: [0, 50, 35]}, duration_s: 0.5}   # per limb [deg] or a posture

Postures are ``robot.limbs.postures`` of the config, angles are [yaw, pitch, knee] [deg];
each target must lie in ``robot.limbs.joint_limits_deg`` and its ramp must not be faster than
``robot.limbs.max_velocity_rad_s`` (a cubic ramp peaks at 1.5x the mean rate).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from app import config, safe_yaml
from app.config import Config
from app.control.plan_schedule import peak_rate_rad_s
from app.errors import ConfigError
from app.model.astro import rest_posture_rad
from app.types.plan import Approach, Plan, PlanStep

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
MAX_STEPS = 1000
MAX_HORIZON_S = 600.0

Vec3 = Annotated[list[Annotated[float, Field(ge=-10.0, le=10.0)]], Field(min_length=3)]
Angle3 = Annotated[
    list[Annotated[float, Field(ge=-180.0, le=180.0)]], Field(min_length=3, max_length=3)
]
Time = Annotated[float, Field(ge=0.0, le=MAX_HORIZON_S)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ApproachModel(_Model):
    velocity_m_s: Annotated[Vec3, Field(max_length=3)] = [0.0, 0.0, 0.0]
    attitude_rpy_deg: Angle3 = [0.0, 0.0, 0.0]
    angular_velocity_rad_s: Annotated[Vec3, Field(max_length=3)] = [0.0, 0.0, 0.0]
    clearance_m: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0


class StepModel(_Model):
    posture: Annotated[str, Field(max_length=64)] | None = None
    limbs: dict[int, Angle3 | Annotated[str, Field(max_length=64)]] | None = None
    hold_s: Annotated[float, Field(gt=0.0, le=MAX_HORIZON_S)] | None = None
    duration_s: Annotated[float, Field(gt=0.0, le=MAX_HORIZON_S)] | None = None
    interpolation: Literal["linear", "cubic", "hold"] = "cubic"
    at_s: Time | None = None
    """Start time [s]; None: when the previous step ends."""
    label: Annotated[str, Field(max_length=200)] = ""

    @model_validator(mode="after")
    def _one_kind(self) -> StepModel:
        kinds = [k for k in ("posture", "limbs", "hold_s") if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError("give exactly one of posture, limbs or hold_s")
        if self.hold_s is not None and self.duration_s is not None:
            raise ValueError("hold_s is the step's duration: drop duration_s")
        if self.hold_s is None and self.duration_s is None:
            raise ValueError("duration_s is missing (the ramp's length [s])")
        return self


class PlanModel(_Model):
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")]
    description: Annotated[str, Field(max_length=2000)] = ""
    asteroid: Literal["micro", "itokawa", "ryugu", "bennu", "eros", "zero"] = "itokawa"
    horizon_s: Annotated[float, Field(gt=0.0, le=MAX_HORIZON_S)] | None = None
    target_radius_m: Annotated[float, Field(gt=0.0, le=10.0)] = 0.25
    keep_contact: bool = False
    attach_tolerance_m: Annotated[float, Field(gt=0.0, le=1.0)] = 0.005
    max_contact_force_N: Annotated[float, Field(gt=0.0, le=1e5)] = 100.0
    max_tilt_deg: Annotated[float, Field(gt=0.0, le=180.0)] = 30.0
    delay_compensation: Literal["off", "lead", "predictor", "passivity"] | None = None
    approach: ApproachModel = ApproachModel()
    steps: Annotated[list[StepModel], Field(max_length=MAX_STEPS)] = []


def plans_dir() -> Path:
    """``plans/`` of the config directory."""
    return config.config_dir() / "plans"


def list_plans() -> list[str]:
    """Names of the plans shipped in the config directory."""
    return sorted(p.stem for p in plans_dir().glob("*.yaml") if p.is_file())


def plan_path(path_or_name: str | Path) -> Path:
    """A .yaml file that exists, or the plan of that name; ConfigError listing the plans."""
    p = Path(path_or_name)
    if p.suffix in {".yaml", ".yml"}:
        if p.is_file():
            return p
        raise ConfigError(f"{safe_yaml.clip(str(p))}: no such plan file")
    name = str(path_or_name)
    cand = plans_dir() / f"{name}.yaml"
    if _NAME.fullmatch(name) is None or not cand.is_file():
        raise ConfigError(
            f"unknown plan {safe_yaml.clip(name)!r}; plans: {', '.join(list_plans()) or 'none'}"
        )
    return cand


def _format(err: Any) -> str:
    path = config.format_path([p for p in err["loc"] if isinstance(p, int | str)])
    msg = str(err["msg"]).removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        return f"{path}: unknown key"
    raw = err.get("input")
    hint = config.boolean_hint(raw) if err["type"] == "literal_error" else ""
    return f"{path}: {msg}, got {safe_yaml.excerpt(raw)}{hint}"


def _validated(data: Any, source: str) -> PlanModel:
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a plan must be a mapping, got {safe_yaml.excerpt(data)}")
    try:
        return PlanModel.model_validate(data)
    except ValidationError as exc:
        lines = [_format(e) for e in exc.errors()[: config.MAX_ERROR_LINES]]
        raise ConfigError(f"{source}: invalid plan:\n  " + "\n  ".join(lines)) from None


def _posture_rad(cfg: Config, name: str, where: str) -> np.ndarray:
    limbs = cfg.robot.limbs
    if name not in limbs.postures:
        raise ConfigError(
            f"{where}: no posture {safe_yaml.clip(name)!r}; robot.limbs.postures: "
            + ", ".join(sorted(limbs.postures))
        )
    return np.radians(limbs.postures[name])


def _targets(step: StepModel, q_from: np.ndarray, cfg: Config, where: str) -> np.ndarray:
    """The step's (3 n,) end targets [rad] from the targets it starts at."""
    n = cfg.robot.limbs.count
    if step.hold_s is not None:
        return q_from
    if step.posture is not None:
        return np.tile(_posture_rad(cfg, step.posture, f"{where}.posture"), n)
    q = q_from.copy()
    for limb, value in (step.limbs or {}).items():
        here = f"{where}.limbs.{limb}"
        if not 1 <= limb <= n:
            raise ConfigError(f"{here}: limbs are numbered 1 to {n}, got {limb}")
        angles = _posture_rad(cfg, value, here) if isinstance(value, str) else np.radians(value)
        q[3 * (limb - 1) : 3 * limb] = angles
    return q


def _check_limits(step: PlanStep, q_from: np.ndarray, cfg: Config, where: str) -> None:
    limbs = cfg.robot.limbs
    n = limbs.count
    lim = np.radians(np.tile(np.asarray(limbs.joint_limits_deg, dtype=float), (n, 1)))
    q = np.asarray(step.targets_rad)
    names = ("yaw", "pitch", "knee")
    for k in np.flatnonzero((q < lim[:, 0]) | (q > lim[:, 1])):
        j = k % 3
        raise ConfigError(
            f"{where}: limb {k // 3 + 1} {names[j]} target {np.degrees(q[k]):.1f} deg is outside "
            f"robot.limbs.joint_limits_deg[{j}] = {limbs.joint_limits_deg[j]} deg"
        )
    rate, v_max = peak_rate_rad_s(step, q_from), np.tile(limbs.max_velocity_rad_s, n)
    for k in np.flatnonzero(rate > v_max):
        j = k % 3
        fix = (
            "'hold' jumps: ramp with linear or cubic"
            if step.interpolation == "hold"
            else "make duration_s longer"
        )
        raise ConfigError(
            f"{where}: limb {k // 3 + 1} {names[j]} moves at {rate[k]:.3g} rad/s, more than "
            f"robot.limbs.max_velocity_rad_s[{j}] = {v_max[k]:g} rad/s ({fix})"
        )


def _steps(model: PlanModel, cfg: Config, source: str) -> tuple[PlanStep, ...]:
    q = rest_posture_rad(cfg.robot)
    t, out = 0.0, []
    for i, s in enumerate(model.steps):
        where = f"{source}: steps[{i}]"
        if s.at_s is not None:
            if s.at_s < t - 1e-12:
                raise ConfigError(f"{where}.at_s: {s.at_s:g} s is before the previous end {t:g} s")
            t = s.at_s
        duration = s.hold_s if s.hold_s is not None else s.duration_s
        assert duration is not None  # _one_kind
        targets = _targets(s, q, cfg, where)
        interp = "hold" if s.hold_s is not None else s.interpolation
        step = PlanStep(t, duration, tuple(float(v) for v in targets), interp, s.label)
        _check_limits(step, q, cfg, where)
        out.append(step)
        t, q = step.t_end_s, targets
    return tuple(out)


def plan_from_data(data: Any, cfg: Config, source: str = "plan") -> Plan:
    """A validated, resolved :class:`Plan` from a parsed YAML mapping (``source`` names it in
    errors, e.g. the file)."""
    if cfg.robot.payload != "astro":
        raise ConfigError(f"{source}: plans command ASTRO's limbs; robot.payload is 'probe'")
    m = _validated(data, source)
    steps = _steps(m, cfg, source)
    end = max((s.t_end_s for s in steps), default=0.0)
    if m.horizon_s is None and not steps:
        raise ConfigError(f"{source}: horizon_s: give a horizon when there are no steps")
    if m.horizon_s is not None and m.horizon_s < end:
        raise ConfigError(
            f"{source}: horizon_s: {m.horizon_s:g} s ends before the steps ({end:g} s)"
        )
    if end > MAX_HORIZON_S:
        raise ConfigError(f"{source}: steps: end at {end:g} s, after {MAX_HORIZON_S:g} s")
    a = m.approach
    approach = Approach(
        velocity_m_s=(a.velocity_m_s[0], a.velocity_m_s[1], a.velocity_m_s[2]),
        attitude_rpy_deg=(a.attitude_rpy_deg[0], a.attitude_rpy_deg[1], a.attitude_rpy_deg[2]),
        angular_velocity_rad_s=(
            a.angular_velocity_rad_s[0],
            a.angular_velocity_rad_s[1],
            a.angular_velocity_rad_s[2],
        ),
        clearance_m=a.clearance_m,
    )
    return Plan(
        name=m.name,
        description=m.description,
        approach=approach,
        steps=steps,
        asteroid=m.asteroid,
        horizon_s=m.horizon_s,
        target_radius_m=m.target_radius_m,
        keep_contact=m.keep_contact,
        attach_tolerance_m=m.attach_tolerance_m,
        max_contact_force_N=m.max_contact_force_N,
        max_tilt_deg=m.max_tilt_deg,
        delay_compensation=m.delay_compensation,
    )


def load_plan(path_or_name: str | Path, cfg: Config | None = None) -> Plan:
    """Read and validate a plan file or a shipped plan by name, postures from ``cfg``
    (default: the default configuration). ConfigError names the file and YAML path."""
    path = plan_path(path_or_name)
    cfg = config.load() if cfg is None else cfg
    return plan_from_data(safe_yaml.read_file(path), cfg, str(path))

"""Loading: default.yaml, an experiment preset, overrides; and the resolved YAML."""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from app import safe_yaml
from app.config.overrides import apply_override, parse_key, parse_override
from app.config.paths import CONFIG_DIR_ENV, config_dir
from app.config.root import Config
from app.config.validation import validate
from app.errors import ConfigError


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """Merge ``over`` into a copy of ``base``: mappings merge, other values replace."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def read_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping (bounded: :mod:`app.safe_yaml`); anything else is a ConfigError."""
    data = safe_yaml.read_file(Path(path))
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must be a mapping at the top level")
    return data


_PRESET_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


def experiment_path(name: str) -> Path:
    """Path of an experiment preset (or of a .yaml file), or a ConfigError listing the
    presets that exist."""
    p = Path(name)
    if p.suffix in {".yaml", ".yml"} and p.exists():
        return p
    cand = config_dir() / "experiments" / f"{name}.yaml"
    if _PRESET_NAME.fullmatch(name) is None or not cand.is_file():
        presets = list_experiments()
        have = f"presets: {', '.join(presets)}" if presets else f"no presets in {cand.parent}"
        raise ConfigError(f"unknown experiment {safe_yaml.clip(name)!r}; {have}")
    return cand


def list_experiments() -> list[str]:
    """Names of the experiment presets in the config directory's experiments/."""
    return sorted(p.stem for p in (config_dir() / "experiments").glob("*.yaml") if p.is_file())


def load(
    experiment: str | None = None,
    overrides: list[str] | None = None,
    base: Path | None = None,
    values: Mapping[str, Any] | None = None,
) -> Config:
    """Load default.yaml, merge an experiment preset, ``--set`` overrides (YAML text) and
    ``values`` (dotted key -> Python value, e.g. ``{"console.host": "::"}``), validate."""
    if base is None:
        base = config_dir() / "default.yaml"
        if not base.is_file():
            src = f"${CONFIG_DIR_ENV}" if os.environ.get(CONFIG_DIR_ENV, "").strip() else "package"
            raise ConfigError(f"{base}: no such file (config directory from the {src})")
    data = read_yaml(base)
    if experiment is not None:
        data = deep_merge(data, read_yaml(experiment_path(experiment)))
    for text in overrides or []:
        keys, value = parse_override(text)
        data = apply_override(data, keys, value)
    for key, value in (values or {}).items():
        data = apply_override(data, parse_key(key), value)
    return validate(data)


def to_yaml(cfg: Config) -> str:
    """The resolved configuration as YAML text, for logs, snapshots and child processes.

    The operator token is redacted (written as null): this text ends up in every session
    log, which any viewer of the console may download."""
    data = cfg.model_dump(mode="json")
    data["console"]["operator_token"] = None
    return yaml.safe_dump(data, sort_keys=False)

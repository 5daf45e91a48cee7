"""``--set KEY=VALUE`` keys and values, and validated copies (:func:`with_values`)."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

from app import safe_yaml
from app.config.root import Config
from app.config.validation import Key, format_path, validate
from app.errors import ConfigError

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_-]{0,63})((?:\[\d{1,6}\])*)")


def parse_key(key: str) -> list[Key]:
    """``'controller.C[2]'`` -> ``['controller', 'C', 2]``; ConfigError if malformed."""
    keys: list[Key] = []
    for part in key.strip().split(".", safe_yaml.MAX_DEPTH):
        m = _SEGMENT.fullmatch(part)
        if m is None:
            raise ConfigError(
                f"--set {safe_yaml.clip(key)!r}: {safe_yaml.clip(part)!r} is not a key "
                "(a name, optionally indexed: controller.C[2])"
            )
        keys.append(m.group(1))
        keys.extend(int(i) for i in re.findall(r"\d+", m.group(2)))
        if len(keys) > safe_yaml.MAX_DEPTH:
            raise ConfigError(
                f"--set {safe_yaml.clip(key)!r}: no key has more than {safe_yaml.MAX_DEPTH} levels"
            )
    return keys


def parse_override(text: str) -> tuple[list[Key], Any]:
    """Parse ``a.b[i]=VALUE`` (VALUE in YAML syntax) into a key path and a value."""
    if "=" not in text:
        raise ConfigError(
            f"--set {safe_yaml.clip(text)!r}: expected KEY=VALUE, e.g. controller.K=[0,0,0,0,0,0]"
        )
    key, _, raw = text.partition("=")
    if not key.strip():
        raise ConfigError(f"--set {safe_yaml.clip(text)!r}: empty key")
    keys = parse_key(key)
    return keys, safe_yaml.loads(raw, f"--set {safe_yaml.clip(format_path(keys), 200)}")


def apply_override(data: dict[str, Any], keys: Sequence[Key], value: Any) -> dict[str, Any]:
    """Return a copy of ``data`` with the nested key path set to ``value`` (the mappings
    and vectors along the path are copied, ``data`` is not changed)."""
    path = safe_yaml.clip(format_path(keys), 200)

    def put(node: Any, i: int) -> Any:
        k, here = keys[i], safe_yaml.clip(format_path(keys[:i]), 200)
        if isinstance(k, int):
            if not isinstance(node, list):
                raise ConfigError(f"--set {path}: {here} is not a vector")
            if k >= len(node):
                raise ConfigError(
                    f"--set {path}: {here} has {len(node)} values (index 0 to {len(node) - 1})"
                )
            out: Any = list(node)
        else:
            if not isinstance(node, dict):
                raise ConfigError(f"--set {path}: {here} is not a section")
            out = dict(node)
            if i + 1 < len(keys) and out.get(k) is None:
                if isinstance(keys[i + 1], int):
                    here = safe_yaml.clip(format_path(keys[: i + 1]), 200)
                    raise ConfigError(f"--set {path}: {here} is not set; set the whole vector")
                out[k] = {}
        out[k] = value if i + 1 == len(keys) else put(out[k], i + 1)
        return out

    if not keys:
        raise ConfigError("--set: empty key")
    return put(data, 0)


def with_values(cfg: Config, values: Mapping[str, Any]) -> Config:
    """A validated copy of ``cfg`` with dotted keys set (``{"loop.pacing": "free"}``)."""
    data = cfg.model_dump(mode="json")
    for key, value in values.items():
        data = apply_override(data, parse_key(key), value)
    return validate(data)

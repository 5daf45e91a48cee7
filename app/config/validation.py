"""Validation into a :class:`Config`, with messages that name the YAML path and range."""

from __future__ import annotations

import types
import typing
from collections.abc import Mapping, Sequence
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    ValidationError,
)

from app import safe_yaml
from app.config.paths import PACKAGE_CONFIG_DIR
from app.config.root import Config
from app.errors import ConfigError

Key = str | int
"""One step of a YAML path: a mapping key or a vector index."""
MAX_ERROR_LINES = 20
_OPS = {
    "greater_than_equal": ">=",
    "greater_than": ">",
    "less_than_equal": "<=",
    "less_than": "<",
}


def format_path(keys: Sequence[Key]) -> str:
    """``['controller', 'C', 2]`` -> ``'controller.C[2]'``."""
    out = ""
    for k in keys:
        if isinstance(k, int):
            out += f"[{k}]"
        else:
            out += f".{k}" if out else str(k)
    return out or "(root)"


def _format_loc(loc: tuple[Any, ...]) -> str:
    # pydantic adds tags like 'function-after[...]' or 'list[...]' for nested types.
    keep = [
        p
        for p in loc
        if isinstance(p, int)
        or ("[" not in str(p) and str(p) not in {"float", "int", "str", "bool", "none"})
    ]
    return format_path(keep)


def _unwrap(annotation: Any) -> Any:
    """The non-None member of ``X | None``."""
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if typing.get_origin(annotation) in (typing.Union, types.UnionType) and len(args) == 1:
        return args[0]
    return annotation


def _constraints(annotation: Any) -> list[Any]:
    return [
        m for fi in getattr(annotation, "__metadata__", ()) for m in getattr(fi, "metadata", [fi])
    ]


def range_of(path: tuple[Any, ...] | list[Any]) -> tuple[Any, Any]:
    """(lo, hi) allowed for the number at ``path`` (e.g. ``("controller", "C", 2)``) of
    :class:`Config`; None where unbounded or not a number. Pydantic's location tags in
    ``path`` are skipped."""
    annotation: Any = Config
    meta: list[Any] = []
    for part in path:
        annotation = _unwrap(annotation)
        if isinstance(part, int):
            if typing.get_origin(annotation) is Annotated:
                annotation = annotation.__origin__
            if typing.get_origin(annotation) is not list:
                return None, None
            annotation = typing.get_args(annotation)[0]
            meta = []
        elif isinstance(annotation, type) and issubclass(annotation, BaseModel):
            info = annotation.model_fields.get(str(part))
            if info is not None:  # else a pydantic tag
                annotation, meta = info.annotation, list(info.metadata)
        elif typing.get_origin(annotation) is dict:  # a named entry, e.g. a posture
            annotation, meta = typing.get_args(annotation)[1], []
    meta += _constraints(_unwrap(annotation))
    lo = hi = None
    for m in meta:
        lo = getattr(m, "ge", getattr(m, "gt", lo))
        hi = getattr(m, "le", getattr(m, "lt", hi))
    return lo, hi


def _bounds_text(loc: tuple[Any, ...]) -> str:
    """' (allowed: LO to HI)' for the field at ``loc``, or ''."""
    lo, hi = range_of(loc)
    if lo is None and hi is None:
        return ""

    def num(v: Any, missing: str) -> str:
        return missing if v is None else str(v) if isinstance(v, int) else f"{v:g}"

    return f" (allowed: {num(lo, '-inf')} to {num(hi, 'inf')})"


def boolean_hint(raw: Any) -> str:
    """The hint for a word YAML read as a boolean where a name was expected ('' otherwise)."""
    return " (quote it: YAML reads off/on/yes/no as booleans)" if isinstance(raw, bool) else ""


def _format_error(err: Mapping[str, Any]) -> str:
    loc = tuple(err["loc"])
    path = safe_yaml.clip(_format_loc(loc), 200)
    typ = err["type"]
    ctx = err.get("ctx") or {}
    raw = err.get("input")
    got = safe_yaml.excerpt(raw)
    if typ == "extra_forbidden":
        return (
            f"{path}: unknown key (check the spelling; see {PACKAGE_CONFIG_DIR.name}/default.yaml)"
        )
    if typ in _OPS:
        bound = next(iter(ctx.values())) if ctx else "?"
        return f"{path}: must be {_OPS[typ]} {bound}, got {got}{_bounds_text(loc)}"
    if typ == "finite_number":
        return f"{path}: must be finite, got {got}{_bounds_text(loc)}"
    if typ in {"too_short", "too_long"}:
        n = ctx.get("min_length", ctx.get("max_length"))
        if isinstance(raw, list | tuple | str):
            return f"{path}: must have {n} values, got {len(raw)}: {got}"
        return f"{path}: must have {n} values, got {got}"
    if typ == "literal_error":
        return f"{path}: must be one of {ctx.get('expected')}, got {got}{boolean_hint(raw)}"
    if typ == "string_pattern_mismatch":
        return f"{path}: must match {ctx.get('pattern')}, got {got}"
    msg = str(err["msg"]).removeprefix("Value error, ")
    if not loc:  # a check across sections: the message names its paths
        return msg
    return f"{path}: {msg} (got {got})"


def validate(data: Any) -> Config:
    """Validate a nested mapping into a :class:`Config`, or raise ConfigError."""
    if not isinstance(data, dict):
        raise ConfigError(f"the configuration must be a mapping, got {safe_yaml.excerpt(data)}")
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors()
        lines = [_format_error(e) for e in errors[:MAX_ERROR_LINES]]
        if len(errors) > MAX_ERROR_LINES:
            lines.append(f"... and {len(errors) - MAX_ERROR_LINES} more")
        raise ConfigError("invalid configuration:\n  " + "\n  ".join(lines)) from None

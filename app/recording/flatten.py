"""Decoded JSON messages -> columns of numpy arrays (one row per message).

Flattening rules (keys of the resulting series):

- every series has ``t_s`` (the message's own ``t_s`` if it has one, else
  t0_s + (log_time - t0_utc_ns) / 1e9) [s], ``log_time_ns`` [ns, UTC] and ``sequence``
  (the cycle index for per-cycle topics);
- nested objects join their keys with '.': ``extra.energy_J``, ``testbed.foot_force_W``;
- numeric arrays stack: ``dx`` -> (n, 6), ``testbed.foot_force_W`` -> (n, k, 3); ``null``
  (a non-finite value on write) and rows where a key is missing become NaN;
- ``foxglove.JointStates``: one column per joint and field, ``S1.position``,
  ``S1.velocity``, ``S1_cmd.velocity``, ``L1_knee.position`` [rad, rad/s];
- ``foxglove.FrameTransforms``: ``<child>.translation`` (n, 3) [m] and ``<child>.quat_wxyz``
  (n, 4) per child frame, e.g. ``astro_base.translation``;
- strings give str arrays (missing: ''), booleans bool arrays (missing: False), anything
  that does not stack (ragged lists, mixed types) an object array.
"""

from __future__ import annotations

from typing import Any

import numpy as np

Flat = dict[str, Any]


def _flatten_generic(msg: dict[str, Any], prefix: str, out: Flat) -> None:
    for key, value in msg.items():
        if key == "timestamp" and not prefix:
            continue
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            _flatten_generic(value, f"{name}.", out)
        else:
            out[name] = value


def _flatten_joint_states(msg: dict[str, Any], out: Flat) -> None:
    for joint in msg.get("joints", ()):
        name = joint.get("name", "")
        for fld in ("position", "velocity", "acceleration", "effort"):
            if fld in joint:
                out[f"{name}.{fld}"] = joint[fld]


def _flatten_transforms(msg: dict[str, Any], out: Flat) -> None:
    for tf in msg.get("transforms", ()):
        child = tf.get("child_frame_id", "")
        p, q = tf.get("translation", {}), tf.get("rotation", {})
        out[f"{child}.translation"] = [p.get("x"), p.get("y"), p.get("z")]
        out[f"{child}.quat_wxyz"] = [q.get("w"), q.get("x"), q.get("y"), q.get("z")]


def flatten(schema_name: str, msg: dict[str, Any]) -> Flat:
    """One decoded message -> {column key: JSON value} (see the module rules)."""
    out: Flat = {}
    if schema_name == "foxglove.JointStates":
        _flatten_joint_states(msg, out)
    elif schema_name == "foxglove.FrameTransforms":
        _flatten_transforms(msg, out)
    else:
        _flatten_generic(msg, "", out)
    return out


def _first_leaf(value: Any) -> Any:
    while isinstance(value, list) and value:
        value = value[0]
    return value


def _column_array(n: int, rows: list[int], values: list[Any]) -> np.ndarray:
    leaf = _first_leaf(values[0]) if values else None
    if isinstance(leaf, str):
        if all(isinstance(v, str) for v in values):
            out_s = np.full(n, "", dtype=object)
            out_s[rows] = values
            return out_s.astype(str)
    elif isinstance(leaf, bool):
        try:
            vals_b = np.asarray(values, dtype=bool)
            out_b = np.zeros((n, *vals_b.shape[1:]), dtype=bool)
            out_b[rows] = vals_b
            return out_b
        except (ValueError, TypeError):
            pass
    else:
        try:
            vals = np.asarray(values, dtype=np.float64)
            out = np.full((n, *vals.shape[1:]), np.nan)
            out[rows] = vals
            return out
        except (ValueError, TypeError):
            pass
    out_o = np.empty(n, dtype=object)
    for r, v in zip(rows, values, strict=True):
        out_o[r] = v
    return out_o


class Columns:
    """Accumulates flattened messages of one topic, column by column."""

    def __init__(self, schema_name: str, t0_s: float = 0.0, t0_utc_ns: int = 0) -> None:
        self.schema_name = schema_name
        self.t0_s = t0_s
        self.t0_utc_ns = t0_utc_ns
        self.n = 0
        self._log_ns: list[int] = []
        self._seq: list[int] = []
        self._cols: dict[str, tuple[list[int], list[Any]]] = {}

    def add(self, msg: dict[str, Any], log_time_ns: int, sequence: int) -> None:
        """Append one decoded message."""
        row = self.n
        self.n += 1
        self._log_ns.append(log_time_ns)
        self._seq.append(sequence)
        for key, value in flatten(self.schema_name, msg).items():
            col = self._cols.get(key)
            if col is None:
                col = self._cols[key] = ([], [])
            col[0].append(row)
            col[1].append(value)

    def arrays(self) -> dict[str, np.ndarray]:
        """The series: t_s, log_time_ns, sequence, then every column in first-seen order."""
        log_ns = np.asarray(self._log_ns, dtype=np.int64)
        out: dict[str, np.ndarray] = {
            "t_s": self.t0_s + (log_ns - self.t0_utc_ns) * 1e-9,
            "log_time_ns": log_ns,
            "sequence": np.asarray(self._seq, dtype=np.int64),
        }
        for key, (rows, values) in self._cols.items():
            out[key] = _column_array(self.n, rows, values)
        return out

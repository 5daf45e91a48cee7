r"""A cycle's messages from one template per record layout: the fast path of
:func:`app.recording.messages.cycle_messages`, byte for byte the same.

Every per-cycle message but ``/tf`` is the encoded timestamp followed by a body whose
bytes are fixed by the record's layout (which arrays are present, their sizes) except for
the numbers in it (and ``/controller/state``'s strings and ``extra``, which come last and
are appended). So the bodies of all those messages are laid out once per layout as one
byte template with the positions of every number; a cycle then costs one gather of its
values into a flat float64 vector, one float32 rounding and three scatters into the
template, instead of some 40 small encoder calls. ``/tf`` (its transforms each repeat the
timestamp) has a template per timestamp length; ``/controller/state``'s strings use the
reference encoder.

The reference (``messages.cycle_messages``) stays the readable definition;
tests/recording/test_cycle_encoder.py checks the two agree to the byte on random records.
"""

from __future__ import annotations

from functools import cache
from typing import Any, NamedTuple

import numpy as np

from app.recording import channels as ch
from app.recording import messages as msgs
from app.recording import ring, wire
from app.types.telemetry import CycleRecord

_CYCLE = ring.CYCLE_ARRAYS
_BODY = ring.BODY_ARRAYS
_F32_SLOT, _F64R_SLOT, _F64_SLOT = 0, 1, 2
"""Kinds of number in a template: float32; float64 holding a float32-rounded value (the
Foxglove double fields); exact float64 (t_s)."""


def _sources(rec: CycleRecord) -> list[Any]:
    """The record's numbers in template order (t_s, cycle arrays, q_arm_true, bodies)."""
    out: list[Any] = [(rec.t_s,)]
    out += [getattr(rec, n) for n in _CYCLE]
    if rec.q_arm_true_rad is not None:
        out.append(rec.q_arm_true_rad)
    for body in (rec.truth, rec.reference):
        if body is not None:
            out += [getattr(body, n) for n in _BODY]
    return out


def _layout_key(sources: list[Any]) -> tuple[int, ...]:
    """The sizes of the sources (with the record's optional parts they fix the layout: a
    present part adds its arrays, and the count of sources tells which are present)."""
    try:
        return tuple([a.size for a in sources[1:]])
    except AttributeError:  # not all numpy arrays
        return tuple(int(np.size(a)) for a in sources[1:])


class _Builder:
    """Accumulates a template: constant bytes and number slots (value index, kind)."""

    def __init__(self, offsets: dict[str, int]) -> None:
        self.parts: list[bytes] = []
        self.pos = 0
        self.slots: list[tuple[int, int, int]] = []
        """(byte position, value index, kind)."""
        self.bools: list[tuple[int, int]] = []
        """(byte position, value index of the foot's x force)."""
        self.off = offsets

    def const(self, b: bytes) -> None:
        self.parts.append(b)
        self.pos += len(b)

    def number(self, index: int, kind: int) -> None:
        width = 4 if kind == _F32_SLOT else 8
        self.slots.append((self.pos, index, kind))
        self.const(bytes(width))

    def floats(self, field: int, name: str, n: int) -> None:
        """A packed float field of source ``name`` (n values; nothing when empty)."""
        if n:
            self.const(wire.tag(field, wire.LEN) + wire.varint(4 * n))
            for i in range(n):
                self.number(self.off[name] + i, _F32_SLOT)

    def t_s(self) -> None:
        self.const(wire.tag(2, wire.I64))
        self.number(0, _F64_SLOT)


class _Template(NamedTuple):
    buf: np.ndarray
    """The bodies' bytes (uint8), numbers to fill."""
    spans: tuple[tuple[str, int, int], ...]
    """(topic, start, end) of each message body in buf."""
    idx32: np.ndarray
    src32: np.ndarray
    idx64r: np.ndarray
    src64r: np.ndarray
    idx64: np.ndarray
    src64: np.ndarray
    bool_pos: np.ndarray
    bool_src: np.ndarray


def _bytes_of(pos: list[int], width: int) -> np.ndarray:
    return (np.asarray(pos, dtype=np.intp)[:, None] + np.arange(width)).ravel()


def _joints(b: _Builder, names: tuple[str, ...], fields: tuple[str, ...], srcs: list[str]) -> None:
    """The repeated ``joints`` of a JointStates, as messages.joints_field writes it."""
    js, j = msgs._JS, msgs._J
    for i, name in enumerate(names):
        nb = wire.string(j["name"], name)
        b.const(wire.tag(js, wire.LEN) + wire.varint(len(nb) + 9 * len(fields)) + nb)
        for f, src in zip(fields, srcs, strict=True):
            b.const(wire.tag(j[f], wire.I64))
            b.number(b.off[src] + i, _F64R_SLOT)


def _build(rec: CycleRecord) -> _Template | None:
    """The template of rec's layout (None: a layout only the reference encoder writes,
    e.g. joint arrays of other lengths than their names, which it refuses)."""
    names = ["t_s", *_CYCLE]
    if rec.q_arm_true_rad is not None:
        names.append("q_arm_true_rad")
    bodies = [(w, body) for w, body in (("truth", rec.truth), ("reference", rec.reference))]
    for w, body in bodies:
        if body is not None:
            names += [f"{w}.{n}" for n in _BODY]
    sizes = [int(np.size(a)) for a in _sources(rec)]
    off: dict[str, int] = {}
    size: dict[str, int] = {}
    pos = 0
    for n, k in zip(names, sizes, strict=True):
        off[n], size[n] = pos, k
        pos += k
    n_arm = len(msgs._ARM)
    arm = ("q_arm_rad", "qd_arm_rad_s", "qd_cmd_rad_s", "q_arm_true_rad")
    feet = [size[f"{w}.foot_force_W"] for w, body in bodies if body is not None]
    if any(size.get(n, n_arm) != n_arm for n in arm) or any(k % 3 for k in feet):
        return None
    b = _Builder(off)
    spans: list[tuple[str, int, int]] = []

    def message(topic: str, fill: Any) -> None:
        start = b.pos
        fill()
        spans.append((topic, start, b.pos))

    def controller() -> None:
        b.t_s()
        for n in ("dx", "v", "twist_cmd_W", "qd_cmd_rad_s", "p_tip_W", "quat_W_tip"):
            b.floats(msgs._CS[n], n, size[n])

    def wrench(field: int, name: str) -> Any:
        def fill() -> None:
            b.t_s()
            b.floats(field, name, size[name])

        return fill

    def arm_joints() -> None:
        _joints(b, msgs._ARM, ("position", "velocity"), ["q_arm_rad", "qd_arm_rad_s"])
        _joints(b, msgs._ARM_CMD, ("velocity",), ["qd_cmd_rad_s"])
        if rec.q_arm_true_rad is not None:
            _joints(b, msgs._ARM_TRUE, ("position",), ["q_arm_true_rad"])

    def contacts() -> None:
        b.t_s()
        for (w, body), field in zip(bodies, ("testbed", "reference"), strict=True):
            if body is None:
                continue
            ff = f"{w}.foot_force_W"
            k = size[ff] // 3
            ff_tag, flag_tag = (
                wire.tag(msgs._CSET["foot_force_W"], wire.LEN),
                wire.tag(msgs._CSET["in_contact"], wire.LEN),
            )
            inner = len(ff_tag) + len(wire.varint(4 * size[ff])) + 4 * size[ff] if k else 0
            inner += len(flag_tag) + len(wire.varint(k)) + k if k else 0
            b.const(wire.tag(msgs._CT[field], wire.LEN) + wire.varint(inner))
            b.floats(msgs._CSET["foot_force_W"], ff, size[ff])
            if k:
                b.const(wire.tag(msgs._CSET["in_contact"], wire.LEN) + wire.varint(k))
                for i in range(k):
                    b.bools.append((b.pos, off[ff] + 3 * i))
                    b.const(b"\x00")

    def truth(w: str) -> Any:
        def fill() -> None:
            b.t_s()
            for n in ("p_B_W", "quat_W_B", "twist_B_W", "com_W", "vcom_W"):
                b.floats(msgs._BT[n], f"{w}.{n}", size[f"{w}.{n}"])

        return fill

    def limbs(w: str) -> Any:
        q = f"{w}.q_limbs_rad"
        return lambda: _joints(b, msgs.limb_joint_names(size[q]), ("position",), [q])

    message("/controller/state", controller)
    message("/wrench/raw", wrench(msgs._WR, "wrench_raw_S"))
    message("/wrench/compensated", wrench(msgs._WC, "wrench_comp_B_W"))
    message("/arm/joint_states", arm_joints)
    if rec.truth is not None or rec.reference is not None:
        message("/contacts", contacts)
    for (w, body), truth_topic, joints_topic in (
        (bodies[0], "/truth/robot", "/robot/joint_states"),
        (bodies[1], "/reference/robot", "/reference/joint_states"),
    ):
        if body is not None:
            message(truth_topic, truth(w))
            if size[f"{w}.q_limbs_rad"] > 0:
                message(joints_topic, limbs(w))

    def pick(kind: int) -> tuple[np.ndarray, np.ndarray]:
        sel = [(p, i) for p, i, k in b.slots if k == kind]
        width = 4 if kind == _F32_SLOT else 8
        return _bytes_of([p for p, _ in sel], width), np.asarray([i for _, i in sel], np.intp)

    buf = np.frombuffer(bytearray(b"".join(b.parts)), dtype=np.uint8)
    return _Template(
        buf,
        tuple(spans),
        *pick(_F32_SLOT),
        *pick(_F64R_SLOT),
        *pick(_F64_SLOT),
        np.asarray([p for p, _ in b.bools], np.intp),
        np.asarray([i for _, i in b.bools], np.intp),
    )


_F4, _F8 = np.dtype("<f4"), np.dtype("<f8")


class _TfTemplate(NamedTuple):
    """A /tf message with a timestamp of one length: everything but the timestamps and
    the changing poses is fixed."""

    buf: np.ndarray
    ts_idx: np.ndarray
    """Byte positions of the timestamp copies, one after the other."""
    n_ts: int
    pose_idx: np.ndarray
    """Byte positions of the changing poses' doubles, in messages.tf_poses order."""


@cache
def _tf_template(ts_len: int, frames: tuple[str, ...], mount: msgs.MountChain) -> _TfTemplate:
    """As messages.tf_message writes it (a timestamp of ts_len bytes, bodies ``frames``)."""
    arm_base, sensor, robot = msgs._fixed_tfs(mount)
    pose = msgs._pose((0.0,) * 3, (0.0,) * 4)  # its tags; the doubles are filled in
    parts: list[bytes] = []
    ts_pos: list[int] = []
    pose_pos: list[int] = []
    pos = 0
    for fixed, parent, child in (
        (arm_base, "", ""),
        (None, ch.FRAME_ARM_BASE, ch.FRAME_FLANGE),
        (sensor, "", ""),
        (robot, "", ""),
        *((None, ch.FRAME_WORLD, f) for f in frames),
    ):
        rest = fixed if fixed is not None else msgs._frames(parent, child) + pose
        head = wire.tag(msgs._FTS, wire.LEN) + wire.varint(ts_len + len(rest))
        ts_pos.append(pos + len(head))
        if fixed is None:
            start = pos + len(head) + ts_len + len(rest) - len(pose)
            pose_pos += [start + o for o in msgs.POSE_OFFSETS]
        parts += [head, bytes(ts_len), rest]
        pos += len(head) + ts_len + len(rest)
    buf = np.frombuffer(bytearray(b"".join(parts)), dtype=np.uint8)
    return _TfTemplate(buf, _bytes_of(ts_pos, ts_len), len(ts_pos), _bytes_of(pose_pos, 8))


def tf_message(rec: CycleRecord, ts: bytes, mount: msgs.MountChain) -> bytes:
    """messages.tf_message from its template."""
    tpl = _tf_template(len(ts), msgs.tf_bodies(rec), mount)
    tpl.buf[tpl.ts_idx] = np.frombuffer(ts * tpl.n_ts, dtype=np.uint8)
    tpl.buf[tpl.pose_idx] = msgs.tf_poses(rec, mount).view(np.uint8)
    return tpl.buf.tobytes()


class CycleEncoder:
    """Encodes CycleRecords like ``messages.cycle_messages`` (one template per layout)."""

    def __init__(self) -> None:
        self._templates: dict[tuple[Any, ...], _Template | None] = {}
        """Layout key -> template (None: the layout goes to the reference encoder)."""

    def messages(
        self, rec: CycleRecord, ns: int, mount: msgs.MountChain, skip: frozenset[str]
    ) -> list[tuple[str, bytes]]:
        """Every message of one cycle as (topic, message), leaving out the topics in skip."""
        sources = _sources(rec)
        key = (rec.truth is None, rec.reference is None, _layout_key(sources))
        if key not in self._templates:
            self._templates[key] = _build(rec)
        tpl = self._templates[key]
        if tpl is None:
            return msgs.cycle_messages(rec, ns, mount, skip)
        v = np.concatenate(sources, axis=None, dtype=_F8)
        buf = tpl.buf
        with np.errstate(over="ignore"):  # beyond float32's range: +-inf, as the reference
            buf[tpl.idx32] = v[tpl.src32].astype(_F4).view(np.uint8)
            buf[tpl.idx64r] = v[tpl.src64r].astype(_F4).astype(_F8).view(np.uint8)
        buf[tpl.idx64] = v[tpl.src64].view(np.uint8)
        if len(tpl.bool_pos):
            f = v[tpl.bool_src[:, None] + np.arange(3)]
            buf[tpl.bool_pos] = (f != 0.0).any(axis=1)
        data = buf.tobytes()
        ts = msgs.stamp(ns)
        out: list[tuple[str, bytes]] = []
        for topic, a, b in tpl.spans:
            if topic not in skip:
                body = data[a:b]
                if topic == "/controller/state":
                    body += msgs.controller_suffix(rec)
                out.append((topic, ts + body))
            if topic == "/arm/joint_states" and "/tf" not in skip:  # the reference's order
                out.append(("/tf", tf_message(rec, ts, mount)))
        return out

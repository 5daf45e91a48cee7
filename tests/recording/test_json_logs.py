"""Logs written by the JSON versions still read, and a protobuf log of the same records
reads and exports the same (arrays, events, parameters, CSV columns with units)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from google.protobuf.descriptor import FieldDescriptor
from mcap.reader import make_reader

from app.config import Config, to_yaml
from app.recording import export_csv, proto, read_log
from app.recording.cycles import CycleSeries
from app.recording.sink import LogSink, LogSpec
from tests.recording import synth

DATA = Path(__file__).resolve().parent / "data"
JSON_LOG = DATA / "json_log_v1.mcap"
"""Written by the JSON writer (data/make_json_fixture.py): synth.json_fixture_items()."""


@pytest.fixture(scope="module")
def new_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same records as the JSON fixture, written by today's writer."""
    path = tmp_path_factory.mktemp("pb") / "new.mcap"
    sink = LogSink(LogSpec.build(path, to_yaml(Config()), {"note": "fixture"}))
    for item in synth.json_fixture_items():
        sink.write(item)
    sink.finish()
    return path


def _columns(log: Path, out: Path) -> dict[str, list[str]]:
    return {p.name: next(csv.reader(p.open(encoding="utf-8"))) for p in export_csv(log, out)}


def test_json_log_reads(tmp_path: Path) -> None:
    """The JSON fixture opens complete with its cycles (truth throughout, the reference
    world for the first 150), events and parameters, as written."""
    log = read_log(JSON_LOG)
    recs = synth.smooth_cycles(200)
    assert log.complete and log.schema_names["/tf"] == "foxglove.FrameTransforms"
    c = log.cycles()
    np.testing.assert_array_equal(c.t_s, [r.t_s for r in recs])
    np.testing.assert_array_equal(c.q_arm_rad, [r.q_arm_rad for r in recs])
    assert c.truth is not None and c.reference is not None
    np.testing.assert_array_equal(c.truth.foot_force_W, [r.truth.foot_force_W for r in recs])
    assert np.isnan(c.reference.p_B_W[150:]).all()
    assert log.events == synth.events()
    assert log.params == [synth.params()[0]]


def test_json_log_exports_its_recorded_columns(tmp_path: Path) -> None:
    """Export of the JSON fixture gives the columns it gave when it was written."""
    expected = json.loads((DATA / "json_log_v1.columns.json").read_text())
    assert _columns(JSON_LOG, tmp_path) == expected


def test_new_log_exports_the_same_columns_as_the_json_log(new_log: Path, tmp_path: Path) -> None:
    """A protobuf log of the same records exports the same CSV files with the same
    columns in the same order (names with units, e.g. dx_x_m, S1.position_rad)."""
    expected = json.loads((DATA / "json_log_v1.columns.json").read_text())
    got = _columns(new_log, tmp_path)
    assert got == expected
    assert "wrench_S_fz_N" in got["wrench_raw.csv"]


def _at_precision(values: np.ndarray) -> np.ndarray:
    """The JSON log's float64 values as the protobuf log stores them (synth.logged)."""
    return synth.logged(values) if values.dtype.kind == "f" else values


def _same(a: CycleSeries, b: CycleSeries) -> None:
    """a (protobuf) holds b's (JSON) cycles: times exact, quantities at the log's precision."""
    for name in ("t_s", "cycle"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in ("wrench_raw_S", "q_arm_rad", "qd_arm_rad_s", "dx", "v"):
        np.testing.assert_array_equal(getattr(a, name), synth.logged(getattr(b, name)), name)
    np.testing.assert_array_equal(a.safety_state, b.safety_state)
    assert a.extra.keys() == b.extra.keys()
    for which in ("truth", "reference"):
        x, y = getattr(a, which), getattr(b, which)
        for name in ("p_B_W", "q_limbs_rad", "foot_force_W", "in_contact", "vcom_W"):
            want = _at_precision(np.asarray(getattr(y, name)))
            np.testing.assert_array_equal(getattr(x, name), want, err_msg=name)


def test_new_log_reads_the_same_as_the_json_log(new_log: Path) -> None:
    """Cycles, events and parameters of the protobuf log equal those of the JSON log."""
    old, new = read_log(JSON_LOG), read_log(new_log)
    assert new.schema_names == old.schema_names
    assert new.message_counts == old.message_counts
    _same(new.cycles(), old.cycles())
    assert new.events == old.events and new.params == old.params
    for topic in ("/tf", "/log", "/contacts"):
        a, b = new.series(topic), old.series(topic)
        assert list(a) == list(b), topic
        for key in a:
            if key not in ("log_time_ns", "t_s"):
                want = _at_precision(np.asarray(b[key]))
                np.testing.assert_array_equal(a[key], want, err_msg=f"{topic} {key}")
    np.testing.assert_allclose(new.series("/tf")["t_s"], old.series("/tf")["t_s"], atol=1e-9)


FLOAT64_LOG = DATA / "float64_log_v2.mcap"
"""The same records written by the last float64 protobuf writer (data/make_json_fixture.py)."""


def _field_type(path: Path, topic: str, field: str) -> int:
    """The protobuf type of ``field`` in the schema record of ``topic`` in the file."""
    with open(path, "rb") as f:
        summary = make_reader(f, validate_crcs=True).get_summary()
    assert summary is not None
    channel = next(c for c in summary.channels.values() if c.topic == topic)
    schema = summary.schemas[channel.schema_id]
    cls = proto.message_class(schema.name, schema.data)
    return int(cls.DESCRIPTOR.fields_by_name[field].type)


def test_float64_protobuf_log_still_reads_at_full_precision() -> None:
    """A protobuf log of float64 fields (before the float32 precision) decodes with its own
    schema records: every cycle array equals the JSON log's bit for bit, not rounded."""
    assert _field_type(FLOAT64_LOG, "/wrench/raw", "wrench_S") == FieldDescriptor.TYPE_DOUBLE
    old, ref = read_log(FLOAT64_LOG), read_log(JSON_LOG)
    a, b = old.cycles(), ref.cycles()
    for name in ("t_s", "cycle", "wrench_raw_S", "q_arm_rad", "qd_arm_rad_s", "dx", "v"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.truth is not None and b.truth is not None
    np.testing.assert_array_equal(a.truth.p_B_W, b.truth.p_B_W)
    assert not np.array_equal(a.dx, synth.logged(a.dx))  # full float64 precision survived
    assert old.events == ref.events and old.params == ref.params


def test_new_log_stores_quantities_as_float32(new_log: Path) -> None:
    """The new log's own messages declare float (float32) fields for the quantities."""
    assert _field_type(new_log, "/wrench/raw", "wrench_S") == FieldDescriptor.TYPE_FLOAT
    assert _field_type(new_log, "/truth/robot", "p_B_W") == FieldDescriptor.TYPE_FLOAT
    assert _field_type(new_log, "/controller/state", "t_s") == FieldDescriptor.TYPE_DOUBLE

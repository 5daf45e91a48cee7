"""Session log write -> read round trips: cycles, events, parameters, config, timestamps."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st
from mcap.reader import make_reader

from app.config import Config, to_yaml, validate
from app.errors import RecordingError
from app.recording import ProcessRecorder, proto, read_log
from app.recording.codec import decode, encode
from app.types.telemetry import CycleRecord
from tests.recording import synth

N = 60


def _config() -> Config:
    data = yaml.safe_load(to_yaml(Config()))
    data["rig"] = "fake-hardware"
    data["controller"]["m"] = [4.5, 4.5, 4.5, 0.25, 0.25, 0.25]
    data["experiment"]["name"] = "landing_test"
    return validate(data)


def _write(path: Path, recs: list[CycleRecord], **kw: object) -> None:
    with ProcessRecorder(path, to_yaml(_config()), {"operator": "alice"}, **kw) as rec:  # type: ignore[arg-type]
        for ev in synth.events():
            rec.write_event(ev)
        for t_s, p in synth.params():
            rec.write_params(t_s, p)
        for r in recs:
            rec.write_cycle(r)


@pytest.fixture(scope="module")
def recs() -> list[CycleRecord]:
    return synth.cycles(N)


@pytest.fixture(scope="module")
def log_path(tmp_path_factory: pytest.TempPathFactory, recs: list[CycleRecord]) -> Path:
    path = tmp_path_factory.mktemp("log") / "session.mcap"
    _write(path, recs)
    return path


def _stack(recs: list[CycleRecord], get: object, shape: tuple[int, ...]) -> np.ndarray:
    """Stack get(r) over records, NaN where it returns None."""
    rows = [get(r) for r in recs]  # type: ignore[operator]
    return np.stack([np.full(shape, np.nan) if x is None else np.asarray(x) for x in rows])


def test_cycle_fields_round_trip_at_the_log_precision(
    log_path: Path, recs: list[CycleRecord]
) -> None:
    """Times and ``extra`` read back bit-identical; every array field is the float64 value
    rounded to the nearest float32, bit for bit (app.recording.proto, 'Precision')."""
    c = read_log(log_path).cycles()
    assert len(c) == N
    np.testing.assert_array_equal(c.t_s, [r.t_s for r in recs])
    np.testing.assert_array_equal(c.cycle, np.arange(N))
    for name in (
        "wrench_raw_S",
        "wrench_comp_B_W",
        "q_arm_rad",
        "qd_arm_rad_s",
        "qd_cmd_rad_s",
        "p_tip_W",
        "quat_W_tip",
        "dx",
        "v",
        "twist_cmd_W",
        "q_arm_true_rad",
    ):
        want = np.stack([getattr(r, name) for r in recs])
        np.testing.assert_array_equal(getattr(c, name), synth.logged(want), err_msg=name)
        assert np.abs(getattr(c, name) - want).max() <= 2**-24 * np.abs(want).max(), name
    assert c.safety_state.tolist() == [r.safety_state for r in recs]
    assert c.safety_reason.tolist() == [r.safety_reason for r in recs]
    np.testing.assert_array_equal(c.extra["energy_J"], [r.extra["energy_J"] for r in recs])


@pytest.mark.parametrize("which", ["truth", "reference"])
def test_body_truth_round_trips_with_nan_where_absent(
    log_path: Path, recs: list[CycleRecord], which: str
) -> None:
    """Truth/reference fields read back (at float32 precision) on cycles that had them and
    NaN elsewhere."""
    body = getattr(read_log(log_path).cycles(), which)
    assert body is not None
    for name, shape in (
        ("p_B_W", (3,)),
        ("quat_W_B", (4,)),
        ("twist_B_W", (6,)),
        ("q_limbs_rad", (18,)),
        ("foot_force_W", (6, 3)),
        ("com_W", (3,)),
        ("vcom_W", (3,)),
    ):
        want = _stack(recs, lambda r, n=name: getattr(getattr(r, which), n, None), shape)
        np.testing.assert_array_equal(getattr(body, name), synth.logged(want), err_msg=name)
    present = [getattr(r, which) is not None for r in recs]
    flags = [
        np.abs(getattr(r, which).foot_force_W).sum(1) > 0
        for r, p in zip(recs, present, strict=True)
        if p
    ]
    np.testing.assert_array_equal(body.in_contact[present], np.stack(flags))
    assert not body.in_contact[~np.asarray(present)].any()


def test_events_and_params_round_trip(log_path: Path) -> None:
    """Events and parameter sets read back equal, in order."""
    log = read_log(log_path)
    assert log.events == synth.events()
    assert log.params == synth.params()


def test_config_metadata_and_attachment(log_path: Path) -> None:
    """The config YAML is in metadata and attachment and loads back into an equal Config."""
    log = read_log(log_path)
    assert log.config_yaml == to_yaml(_config())
    assert log.config == _config()
    assert log.metadata["mgemu.config"] == {"yaml": to_yaml(_config())}
    assert log.attachments["config.yaml"] == to_yaml(_config()).encode()
    with open(log_path, "rb") as f:
        (att,) = list(make_reader(f).iter_attachments())
    assert (att.name, att.media_type) == ("config.yaml", "application/yaml")
    s = log.session
    assert (s["rig"], s["experiment"], s["version"], s["operator"]) == (
        "fake-hardware",
        "landing_test",
        "0.1.0",
        "alice",
    )
    assert s["start_time_utc"].endswith("+00:00")


def test_times_are_sample_times(log_path: Path, recs: list[CycleRecord]) -> None:
    """publish_time == log_time == t0_utc_ns + round((t_s - t0_s) * 1e9), 'timestamp'
    holds the same time and t_s the sample time."""
    log = read_log(log_path)
    t0, t0_ns = log.t0_s, log.t0_utc_ns
    sample = [r.t_s for r in recs] + [e.t_s for e in synth.events()]
    times = {t0_ns + round((t - t0) * 1e9) for t in sample + [t for t, _ in synth.params()]}
    n = 0
    with open(log_path, "rb") as f:
        for s, chan, m in make_reader(f).iter_messages():
            msg = proto.to_dict(proto.message_class(s.name, s.data).FromString(m.data))
            assert m.publish_time == m.log_time and m.log_time in times, chan.topic
            stamps = [msg.get("timestamp")] + [t["timestamp"] for t in msg.get("transforms", [])]
            for ts in filter(None, stamps):
                assert ts["seconds"] * 10**9 + ts["nanos"] == m.log_time
            if "t_s" in msg:
                assert t0_ns + round((msg["t_s"] - t0) * 1e9) == m.log_time
            n += 1
    assert n == sum(read_log(log_path).message_counts.values()) > 5 * N


def test_topics_and_schema_names(log_path: Path) -> None:
    """Each topic is on its intended schema (Foxglove where one fits)."""
    names = read_log(log_path).schema_names
    assert names["/tf"] == "foxglove.FrameTransforms"
    assert names["/arm/joint_states"] == names["/robot/joint_states"] == "foxglove.JointStates"
    assert names["/reference/joint_states"] == "foxglove.JointStates"
    assert names["/log"] == "foxglove.Log"
    assert names["/controller/state"] == "mgemu.ControllerState"
    assert names["/truth/robot"] == names["/reference/robot"] == "mgemu.BodyTruth"
    assert read_log(log_path).message_counts["/reference/robot"] == N // 3


def test_non_finite_values_read_back_as_nan(tmp_path: Path) -> None:
    """NaN and infinity read back as written (JSON logs wrote both as null: NaN),
    neighbours intact."""
    rec = synth.cycles(1)[0]
    w = rec.wrench_raw_S.copy()
    w[1], w[4] = np.nan, np.inf
    bad = dataclasses.replace(rec, wrench_raw_S=w)
    _write(tmp_path / "nan.mcap", [bad])
    got = read_log(tmp_path / "nan.mcap").cycles().wrench_raw_S[0]
    assert np.isnan(got[1]) and got[4] == np.inf
    np.testing.assert_array_equal(got[[0, 2, 3, 5]], synth.logged(w[[0, 2, 3, 5]]))


def test_decimate_thins_only_the_named_topic(tmp_path: Path, recs: list[CycleRecord]) -> None:
    """decimate={'/tf': 7} writes /tf every 7th cycle and leaves the other topics complete."""
    _write(tmp_path / "d.mcap", recs, decimate={"/tf": 7})
    log = read_log(tmp_path / "d.mcap")
    assert log.message_counts["/tf"] == len(range(0, N, 7))
    np.testing.assert_array_equal(log.series("/tf")["sequence"], np.arange(0, N, 7))
    assert log.message_counts["/controller/state"] == N
    np.testing.assert_array_equal(log.cycles().dx, synth.logged([r.dx for r in recs]))


@pytest.mark.parametrize("bad", [{"/controller/state": 2}, {"/nope": 2}, {"/tf": 0}])
def test_bad_decimate_is_refused(tmp_path: Path, bad: dict[str, int]) -> None:
    """Decimating the backbone, an unknown topic or by N < 1 raises RecordingError."""
    with pytest.raises(RecordingError, match="decimate"):
        ProcessRecorder(tmp_path / "x.mcap", to_yaml(Config()), decimate=bad)


def test_series_of_unknown_topic_lists_topics(log_path: Path) -> None:
    """Asking for a missing topic raises RecordingError naming the topics that exist."""
    with pytest.raises(RecordingError, match="/controller/state"):
        read_log(log_path).series("/nope")


@given(st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=20))
def test_codec_round_trips_finite_floats(xs: list[float]) -> None:
    """Any finite float64 survives encode -> decode bit-exactly."""
    back = decode(encode({"x": xs}))["x"]
    np.testing.assert_array_equal(np.asarray(back, dtype=float), np.asarray(xs, dtype=float))
    assert [np.signbit(a) for a in back] == [np.signbit(a) for a in xs]


@pytest.mark.parametrize(("t0_s", "want_t0"), [(None, -1.0), (-2.5, -2.5)])
def test_negative_experiment_time_is_offset_by_t0(
    tmp_path: Path, t0_s: float | None, want_t0: float
) -> None:
    """Cycles from t = -0.7 s log at round((t - t0) * 1e9) ns; t0 (auto: floor of the first
    time) is in metadata 'mgemu.time' and t_s reads back exactly."""
    recs = [dataclasses.replace(r, t_s=r.t_s - 0.7) for r in synth.cycles(12)]
    with ProcessRecorder(tmp_path / "neg.mcap", to_yaml(Config()), t0_s=t0_s) as rec:
        for r in recs:
            rec.write_cycle(r)
    log = read_log(tmp_path / "neg.mcap")
    meta = log.metadata["mgemu.time"]
    assert log.t0_s == want_t0 and meta == {"t0_s": repr(want_t0), "t0_utc_ns": meta["t0_utc_ns"]}
    np.testing.assert_array_equal(log.cycles().t_s, [r.t_s for r in recs])
    tf = log.series("/tf")
    want_ns = [log.t0_utc_ns + round((r.t_s - want_t0) * 1e9) for r in recs]
    np.testing.assert_array_equal(tf["log_time_ns"], want_ns)
    np.testing.assert_allclose(tf["t_s"], [r.t_s for r in recs], rtol=0, atol=1e-12)

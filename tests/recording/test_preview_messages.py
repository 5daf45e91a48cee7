"""Every ``/preview/*`` channel of the encoder table decodes, with a class built from the
schema the log stores alone, to the values of the record written on it."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest
from google.protobuf.unknown_fields import UnknownFieldSet

from app.errors import RecordingError
from app.recording import messages, proto
from app.recording.channels import PREVIEW_TOPICS, TOPICS
from app.types import execution as ex
from tests.recording import synth

TS_NS = 1_700_000_000_123_456_789


def _expected(item: Any) -> dict[str, Any]:
    """The decoded fields (but the timestamp) a record must give, written out by hand."""
    if isinstance(item, ex.PlanSample):
        return {
            "t_s": item.t_s,
            "world": item.world,
            "t_plan_s": item.t_plan_s,
            "p_B_W": list(item.p_B_W),
            "quat_W_B": list(item.quat_W_B),
            "v_B_W": list(item.v_B_W),
            "w_B_W": list(item.w_B_W),
        }
    if isinstance(item, ex.PlanError):
        return {
            "t_s": item.t_s,
            "t_plan_s": item.t_plan_s,
            "position_error_m": item.position_error_m,
            "attitude_error_rad": item.attitude_error_rad,
            "velocity_error_m_s": item.velocity_error_m_s,
            "angular_velocity_error_rad_s": item.angular_velocity_error_rad_s,
        }
    if isinstance(item, ex.LinkRecord):
        return {
            "t_s": item.t_s,
            "direction": item.direction,
            "kind": item.kind,
            "step": float(item.step),
            "status": item.status,
            "sent_s": item.sent_s,
            "delay_s": math.nan if item.delay_s is None else item.delay_s,
        }
    if isinstance(item, ex.PlanVerdict):
        return {
            "t_s": item.t_s,
            "source": item.source,
            "verdict": item.verdict,
            "checks_json": list(item.checks),
        }
    assert isinstance(item, ex.PlanComparisonRecord)
    return {
        "t_s": item.t_s,
        "plan": item.plan,
        "status": item.status,
        "link_json": item.link,
        "comparison_json": item.comparison,
        "extra_json": item.extra,
    }


def _same(a: Any, b: Any) -> bool:
    """Equal, NaN equal to NaN (a lost packet's delay)."""
    if isinstance(b, float) and math.isnan(b):
        return isinstance(a, float) and math.isnan(a)
    return bool(a == b)


def test_the_table_holds_every_preview_channel() -> None:
    """The encoder table has one entry per ``/preview/*`` topic the recorder declares,
    and nothing else."""
    assert sorted(messages.PREVIEW_CHANNELS) == sorted(PREVIEW_TOPICS)


@pytest.mark.parametrize("topic", sorted(messages.PREVIEW_CHANNELS))
def test_every_preview_channel_decodes_to_its_record(topic: str) -> None:
    """A record of each channel is written on that channel and decodes, with the class
    built from the stored schema alone, to the record's values (JSON fields back to the
    dicts, a lost packet's delay NaN); nothing is left unknown."""
    items = [i for i in synth.preview_items() if not isinstance(i, ex.Attachment)]
    mine = [i for i in items if messages.preview_message(i, b"")[0] == topic]
    assert mine, f"synth.preview_items has no record of {topic}"
    cls = proto.message_class(TOPICS[topic], proto.schema_data(TOPICS[topic]))
    for item in mine:
        got_topic, data = messages.preview_message(item, messages.stamp(TS_NS))
        msg = cls.FromString(data)
        assert got_topic == topic
        assert msg.timestamp.ToNanoseconds() == TS_NS
        assert len(UnknownFieldSet(msg)) == 0, topic
        fields = proto.to_dict(msg)
        del fields["timestamp"]
        for name in [n for n in fields if n.endswith("_json")]:
            fields[name] = json.loads(fields[name])
        want = _expected(item)
        assert fields.keys() == want.keys()
        for name, value in want.items():
            assert _same(fields[name], value), (topic, name, fields[name], value)


def test_a_record_of_no_preview_channel_is_refused() -> None:
    """A record no channel carries (an attachment, a sample of a world with no channel)
    raises RecordingError naming it instead of writing an undeclared topic."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    z = np.zeros(3)
    for item in (
        ex.Attachment("plan.yaml", "application/yaml", b"", 0.0),
        ex.PlanSample("mars", 0.0, 0.0, z, q, z, z),
    ):
        with pytest.raises(RecordingError, match="not a /preview record"):
            messages.preview_message(item, b"")  # type: ignore[arg-type]

"""Every logged message validates against its schema; shipped schemas match the official ones."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader

from app.config import Config, to_yaml
from app.recording import ProcessRecorder
from app.recording.channels import SCHEMA_DIR, TOPICS, schema_path
from app.recording.codec import decode
from tests.recording import synth

OFFICIAL = Path(__file__).resolve().parents[2].parent / "shared" / "foxglove-jsonschema"
FOXGLOVE = sorted({s for s in TOPICS.values() if s.startswith("foxglove.")})


@pytest.fixture(scope="module")
def log_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("schemas") / "s.mcap"
    with ProcessRecorder(path, to_yaml(Config()), t0_s=-1.0) as rec:
        for ev in synth.events():
            rec.write_event(ev)
        for t_s, p in synth.params():
            rec.write_params(t_s, p)
        for item in synth.preview_items():
            rec.write_preview(item)
        for r in synth.cycles(9, seed=3):  # experiment time from -4 ms (settle/launch)
            rec.write_cycle(dataclasses.replace(r, t_s=r.t_s - 0.004))
    return path


def _messages(path: Path) -> list[tuple[str, str, bytes, dict[str, object]]]:
    """(topic, schema name, schema data, message) for every message in the file."""
    with open(path, "rb") as f:
        return [
            (c.topic, s.name, s.data, decode(m.data)) for s, c, m in make_reader(f).iter_messages()
        ]


def _official(name: str) -> Path:
    path = OFFICIAL / f"{name.removeprefix('foxglove.')}.json"
    if not path.is_file():
        pytest.skip(f"official Foxglove schemas not found at {OFFICIAL}")
    return path


def test_foxglove_messages_validate_against_official_schemas(log_path: Path) -> None:
    """Every message on a foxglove.* channel is valid under the official Foxglove schema."""
    seen = set()
    for topic, name, _, msg in _messages(log_path):
        if name.startswith("foxglove."):
            schema = json.loads(_official(name).read_text())
            jsonschema.Draft202012Validator(schema).validate(msg)
            seen.add(topic)
    assert seen == {t for t, s in TOPICS.items() if s.startswith("foxglove.")}


def test_custom_messages_validate_against_their_schema(log_path: Path) -> None:
    """Every mgemu.* message is valid under the schema stored with its channel."""
    seen = set()
    for topic, name, data, msg in _messages(log_path):
        if name.startswith("mgemu."):
            schema = json.loads(data)
            jsonschema.Draft202012Validator.check_schema(schema)
            jsonschema.Draft202012Validator(schema).validate(msg)
            seen.add(topic)
    assert seen == {t for t, s in TOPICS.items() if s.startswith("mgemu.")}


def test_custom_schemas_reject_a_wrong_message(log_path: Path) -> None:
    """The mgemu schemas are strict: a 5-vector dx or a stray key is refused."""
    for _, name, data, msg in _messages(log_path):
        if name == "mgemu.ControllerState":
            validator = jsonschema.Draft202012Validator(json.loads(data))
            assert not validator.is_valid({**msg, "dx": [0.0] * 5})
            assert not validator.is_valid({**msg, "dX": [0.0] * 6})
            return
    pytest.fail("no controller state message")


@pytest.mark.parametrize("name", [*FOXGLOVE, "LICENSE"])
def test_shipped_foxglove_copies_equal_official(name: str) -> None:
    """The schemas (and licence) shipped in app/recording/schemas/foxglove are verbatim."""
    shipped = SCHEMA_DIR / "foxglove" / "LICENSE" if name == "LICENSE" else schema_path(name)
    official = OFFICIAL / "LICENSE" if name == "LICENSE" else _official(name)
    if not official.is_file():
        pytest.skip(f"official Foxglove schemas not found at {OFFICIAL}")
    assert shipped.read_bytes() == official.read_bytes()


def test_schema_records_are_the_shipped_files(log_path: Path) -> None:
    """Each channel's schema record is the shipped schema file, encoded 'jsonschema'."""
    with open(log_path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    for chan in summary.channels.values():
        schema = summary.schemas[chan.schema_id]
        assert chan.message_encoding == "json" and schema.encoding == "jsonschema"
        assert schema.name == TOPICS[chan.topic]
        assert schema.data == schema_path(schema.name).read_bytes()


def test_custom_schema_descriptions_give_units() -> None:
    """Every numeric field of the mgemu schemas says its unit in brackets (or is unitless)."""
    for path in sorted((SCHEMA_DIR / "mgemu").glob("*.json")):
        props = json.loads(path.read_text())["properties"]
        for key, spec in props.items():
            if spec.get("type") == "array" or key == "t_s":
                assert "[" in spec["description"], f"{path.name}:{key}"

"""How json_log_v1.mcap was made: run from the repository root on the last JSON-writing
commit (49fcb05), ``PYTHONPATH=. python3 tests/recording/data/make_json_fixture.py``."""

from __future__ import annotations

from app.config import Config, to_yaml
from app.recording.sink import LogSink, LogSpec
from tests.recording import synth


def main() -> None:
    spec = LogSpec.build(
        "tests/recording/data/json_log_v1.mcap", to_yaml(Config()), {"note": "fixture"}
    )
    sink = LogSink(spec)
    for item in synth.json_fixture_items():
        sink.write(item)
    sink.finish()


if __name__ == "__main__":
    main()

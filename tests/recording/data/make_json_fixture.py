"""How json_log_v1.mcap was made: run from the repository root on the last JSON-writing
commit (49fcb05), ``PYTHONPATH=. python3 tests/recording/data/make_json_fixture.py``.

float64_log_v2.mcap (protobuf, every value float64) was made the same way on the last
commit that wrote float64 protobuf logs (66b2d4a), with the output path as argument:
``... make_json_fixture.py tests/recording/data/float64_log_v2.mcap``."""

from __future__ import annotations

import sys

from app.config import Config, to_yaml
from app.recording.sink import LogSink, LogSpec
from tests.recording import synth


def main() -> None:
    out = sys.argv[1] if len(sys.argv) > 1 else "tests/recording/data/json_log_v1.mcap"
    spec = LogSpec.build(out, to_yaml(Config()), {"note": "fixture"})
    sink = LogSink(spec)
    for item in synth.json_fixture_items():
        sink.write(item)
    sink.finish()


if __name__ == "__main__":
    main()

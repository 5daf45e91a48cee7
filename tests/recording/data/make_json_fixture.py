"""Write the JSON-era fixture with main's writer (run once, before the protobuf change)."""
from app.config import Config, to_yaml
from app.recording.sink import LogSink, LogSpec
from benchmarks.bench_recording import make_cycles
from tests.recording import synth

spec = LogSpec.build("tests/recording/data/json_log_v1.mcap", to_yaml(Config()), {"note": "fixture"})
sink = LogSink(spec)
recs = make_cycles(200, truth=True, seed=7)
for r in recs[150:]:
    object.__setattr__(r, "reference", None)
sink.write(synth.params()[0])
for i, r in enumerate(recs):
    sink.write(r)
    if i == 100:
        for e in synth.events(): sink.write(e)
sink.finish()

"""Entry points behind ``mgemu report`` and ``mgemu sweep`` (called from app/cli.py).

These are command-line functions: they print progress and results to stdout/stderr.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from app.analysis.report import write_report
from app.experiments.sweep import plot_sweep, run_sweep, sweep_records, sweep_table
from app.types.results import SweepRow


def report_main(paths: Sequence[str | Path], out_dir: str | Path) -> Path:
    """Read the session logs and write DIR/report.html with its figures; print its path."""
    from app.recording.reader import read_log

    logs = [read_log(p) for p in paths]
    out = write_report(logs, out_dir)
    print(out)
    return out


def _progress_bar(done: int, total: int) -> None:
    width = 30
    n = int(width * done / max(total, 1))
    sys.stderr.write(f"\r[{'#' * n}{'.' * (width - n)}] {done}/{total}")
    if done >= total:
        sys.stderr.write("\n")
    sys.stderr.flush()


_BOUND_KEYS = (
    "tilt_deg",
    "surface.tilt_deg",
    "mass_ratio",
    "controller.m",
    "approach_velocity",
    "experiment.landing_velocity_m_s",
)


def _bound_for(cfg: Any, key: str) -> Any:
    """The paper's eq. (28) as printed (dimensionally wrong, SI numbers only) as a function
    of the swept value, for the keys it depends on (tilt, mass) or is compared with
    (approach velocity); else None."""
    if key not in _BOUND_KEYS:
        return None
    from app.analysis.predictions import predict_from_config
    from app.experiments.sweep import apply_value

    return lambda v: (
        predict_from_config(apply_value(cfg, key, v)).approach_velocity_bound_as_printed
    )


def _yaml_value(raw: str) -> Any:
    """A --values / --compare item in YAML syntax; words YAML 1.1 reads as booleans
    (off, on, yes, no) stay strings unless written true/false."""
    import yaml

    value = yaml.safe_load(raw)
    if isinstance(value, bool) and raw.strip().lower() not in ("true", "false"):
        return raw.strip()
    return value


def parse_compare(text: str) -> tuple[str, list[Any]]:
    """``KEY=V1,V2`` -> (KEY, [V1, V2]); ConfigError if malformed."""
    from app.errors import ConfigError

    key, sep, raw = text.partition("=")
    if not sep or not key.strip() or not raw.strip():
        raise ConfigError(
            f"--compare {text!r}: expected KEY=V1,V2, "
            "e.g. controller.delay_compensation.mode=off,passivity"
        )
    return key.strip(), [_yaml_value(v) for v in raw.split(",")]


def sweep_main(
    experiment: str,
    key: str,
    values: Sequence[Any],
    overrides: list[str] | None = None,
    processes: int | None = None,
    out_dir: str | Path | None = None,
    compare: str | None = None,
) -> list[SweepRow]:
    """Run the sweep on every core with a progress bar; print the table; write
    DIR/sweep_<key>.png and .json when out_dir is given.

    compare: ``KEY=V1,V2``: the whole sweep once per value of KEY (one pool), e.g.
    delay compensation off and on, side by side in the table and the plot.
    """
    import json

    from app.config import load
    from app.experiments.sweep import run_compare

    cfg = load(experiment, overrides)
    values = [_yaml_value(v) if isinstance(v, str) else v for v in values]
    if compare:
        ck, cvs = parse_compare(compare)
        rows = run_compare(cfg, key, values, ck, cvs, processes=processes, progress=_progress_bar)
    else:
        rows = run_sweep(cfg, key, values, processes=processes, progress=_progress_bar)
    print(sweep_table(rows))
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        stem = key.replace(".", "_")
        plot_sweep(rows, out / f"sweep_{stem}.png", key, _bound_for(cfg, key))
        (out / f"sweep_{stem}.json").write_text(
            json.dumps(sweep_records(rows), indent=1, default=str)
        )
        print(out / f"sweep_{stem}.png")
    return rows

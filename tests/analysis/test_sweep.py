"""Sweeps: values applied to the config, rows in order, table and plot written."""

from __future__ import annotations

import json
import math
from pathlib import Path

import msgspec
import pytest

from app.config import Config, load
from app.errors import EmulatorError
from app.experiments.sweep import (
    apply_value,
    plot_sweep,
    restitution_error,
    run_sweep,
    sweep_records,
    sweep_table,
)
from app.model.emulated import emulated_body
from app.types.results import (
    ImpactMetrics,
    RunSummary,
    SafetyReport,
    SweepRow,
    WorldMetrics,
    to_builtins,
)


def _world(e: float) -> WorldMetrics:
    return WorldMetrics.of_impact(ImpactMetrics(0.1, 0.1 * e, e, 15.0, 0.16, 1.0, 0.2, 0.2, True))


def fake_runner(cfg: Config) -> RunSummary:
    """A picklable stand-in for the engine's run_summary: restitution grows with delay."""
    e = 1.0 + 20.0 * cfg.sensor.delay_s
    ok = SafetyReport("STOPPED", ())
    return RunSummary(cfg.experiment.name, _world(e), _world(1.0), 2.0, None, ok, True, ())


def failing_runner(cfg: Config) -> RunSummary:
    """A runner whose run fails from 10 ms of delay on."""
    if cfg.sensor.delay_s >= 0.01:
        raise EmulatorError("safety FAULT: too much delay")
    return fake_runner(cfg)


def test_values_are_applied_and_rows_keep_order() -> None:
    """Each row carries its value and the runner saw that value; the order is the input's."""
    calls: list[tuple[int, int]] = []
    rows = run_sweep(
        load("velocity_profile"),
        "delay_s",
        [0.0, 0.01, 0.02],
        fake_runner,
        processes=1,
        progress=lambda d, n: calls.append((d, n)),
    )
    assert [r.value for r in rows] == [0.0, 0.01, 0.02]
    assert rows[2].summary is not None
    assert rows[2].summary.emulation.restitution == pytest.approx(1.4)
    assert calls[-1] == (3, 3)


def test_parallel_spawn_matches_inline() -> None:
    """Two spawn workers give the same rows as the inline run."""
    cfg = load("velocity_profile")
    a = run_sweep(cfg, "delay_s", [0.0, 0.005], fake_runner, processes=1)
    b = run_sweep(cfg, "delay_s", [0.0, 0.005], fake_runner, processes=2)
    assert a == b


def test_aliases_and_vector_keys() -> None:
    """mass_ratio scales the real payload mass; a scalar sets the three translational axes."""
    cfg = load("velocity_profile")
    c2 = apply_value(cfg, "mass_ratio", 2.0)
    assert c2.controller.m[:3] == [4.0, 4.0, 4.0]  # probe: 2 kg
    assert c2.controller.m[3:] == cfg.controller.m[3:]
    assert apply_value(cfg, "surface.tilt_deg", 10).surface.tilt_deg == 10
    with pytest.raises(EmulatorError, match="no config field"):
        apply_value(cfg, "sensor.nope", 1)


def test_table_and_plot(tmp_path: Path) -> None:
    """The text table has one line per value plus a header; the PNG is written."""
    rows = run_sweep(load("velocity_profile"), "delay_s", [0.0, 0.01], fake_runner, processes=1)
    table = sweep_table(rows)
    assert len(table.splitlines()) == 3 and "e err" in table
    out = tmp_path / "sweep.png"
    plot_sweep(rows, out, "delay [s]", bound=lambda v: 0.2)
    assert out.stat().st_size > 1000


def test_compare_runs_the_sweep_per_value() -> None:
    """--compare runs every swept value once per compared value, labelled and in order."""
    from app.experiments.commands import parse_compare
    from app.experiments.sweep import run_compare

    key, cvs = parse_compare("controller.delay_compensation.mode=off,passivity")
    assert key == "controller.delay_compensation.mode" and cvs == ["off", "passivity"]
    rows = run_compare(load("velocity_profile"), "delay_s", [0.0, 0.01], key, cvs, fake_runner, 1)
    assert [(r.compare_value, r.value) for r in rows] == [
        ("off", 0.0),
        ("off", 0.01),
        ("passivity", 0.0),
        ("passivity", 0.01),
    ]
    assert "mode" in sweep_table(rows).splitlines()[0]
    with pytest.raises(EmulatorError, match="KEY=V1,V2"):
        parse_compare("controller.delay_compensation.mode")


def test_a_failed_point_keeps_its_error_and_the_others_their_summary() -> None:
    """An EmulatorError in one point becomes that row's error (no summary); the table says
    so on its line and the other points are still measured."""
    rows = run_sweep(load("velocity_profile"), "delay_s", [0.0, 0.01], failing_runner, 1)
    assert rows[0].error is None and rows[0].summary is not None
    assert rows[1].summary is None and rows[1].error == "safety FAULT: too much delay"
    assert "error: safety FAULT" in sweep_table(rows).splitlines()[2]


def test_sweep_json_rows_are_flat_as_before() -> None:
    """The sweep's JSON file keeps one flat object per point: key, value, the comparison
    labels when compared, error, then the run summary's keys (as `mgemu run --json`)."""
    ok = SweepRow("delay_s", 0.0, fake_runner(load("velocity_profile")))
    failed = SweepRow("delay_s", 0.01, None, "boom", "controller.m", 4.0)
    a, b = json.loads(json.dumps(sweep_records([ok, failed])))
    assert list(a)[:4] == ["key", "value", "error", "experiment"]
    assert list(a)[3:] == list(to_builtins(ok.summary))  # the summary's keys, in order
    assert {"safety", "valid", "invalid"} <= set(a)
    assert a["error"] is None and a["reference"]["restitution"] == 1.0
    assert a["emulation"]["contact"] is True
    assert b == {
        "key": "delay_s",
        "value": 0.01,
        "compare_key": "controller.m",
        "compare_value": 4.0,
        "error": "boom",
    }
    assert all(math.isnan(x) for x in restitution_error(failed))


def test_sweep_tables_say_whether_each_point_is_valid() -> None:
    """The one-key table ends each row with yes / fault / no, the multi-key table reads the
    same from the flat row (a faulted point says 'fault', not a number alone)."""
    from app.experiments.multi_sweep import flatten, space_table
    from app.types.results import SafetyFault

    ok = fake_runner(load("velocity_profile"))
    faulted = msgspec.structs.replace(
        ok,
        safety=SafetyReport("FAULT", (SafetyFault(3.9, "Ty beyond range"),)),
        valid=False,
        invalid=("safety fault at 3.900 s",),
    )
    lines = sweep_table([SweepRow("delay_s", 0.0, ok), SweepRow("delay_s", 0.01, faulted)])
    head, *rows = lines.splitlines()
    assert head.split()[-1] == "valid"
    assert rows[0].split()[-1] == "yes" and rows[1].split()[-1] == "fault"
    flat = [flatten(to_builtins(s)) | {"status": "ok", "k": v} for v, s in ((0, ok), (1, faulted))]
    assert [r.split()[-1] for r in space_table(flat, ["k"]).splitlines()] == [
        "valid",
        "yes",
        "fault",
    ]


def emulated_mass_runner(cfg: Config) -> RunSummary:
    """fake_runner with the emulated body's mass of this configuration."""
    return msgspec.structs.replace(fake_runner(cfg), emulated_mass_kg=emulated_body(cfg).mass_kg)


@pytest.mark.parametrize(("inertial", "body_ratio"), [(False, 1.5), (True, 0.5)])
def test_mass_ratio_tables_show_the_body_emulated(inertial: bool, body_ratio: float) -> None:
    """mass_ratio sets controller.m; the body emulated is m only with inertial compensation,
    m plus the robot's own mass without it: the table's M [kg] column says which."""
    base = load("astro_landing", [f"controller.compensation.inertial={str(inertial).lower()}"])
    payload_kg = emulated_body(base).payload_mass_kg
    rows = run_sweep(base, "mass_ratio", [0.5], emulated_mass_runner, processes=1)
    head, line = sweep_table(rows).splitlines()
    assert head.split()[1:3] == ["M", "[kg]"]  # the first column after the key
    assert float(line.split()[1]) == pytest.approx(body_ratio * payload_kg, rel=1e-3)

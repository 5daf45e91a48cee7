"""CSV export: one file per topic, unit-carrying column names, one row per message."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from app.config import Config, to_yaml
from app.recording import ProcessRecorder, export_csv, read_log
from app.types.telemetry import CycleRecord
from tests.recording import synth

N = 25


@pytest.fixture(scope="module")
def exported(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, list[Path], list[CycleRecord]]:
    tmp = tmp_path_factory.mktemp("export")
    recs = synth.cycles(N, seed=5)
    with ProcessRecorder(tmp / "s.mcap", to_yaml(Config())) as rec:
        for ev in synth.events():
            rec.write_event(ev)
        for t_s, p in synth.params():
            rec.write_params(t_s, p)
        for r in recs:
            rec.write_cycle(r)
    return tmp / "s.mcap", export_csv(tmp / "s.mcap", tmp / "csv"), recs


def _read(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="", encoding="utf-8") as f:
        header, *rows = list(csv.reader(f))
    return header, rows


def test_one_csv_per_topic_with_one_row_per_message(
    exported: tuple[Path, list[Path], list[CycleRecord]],
) -> None:
    """Every topic has a CSV whose row count is the topic's message count."""
    mcap, paths, _ = exported
    counts = read_log(mcap).message_counts
    by_name = {p.name: p for p in paths}
    assert len(paths) == len(counts)
    for topic, n in counts.items():
        header, rows = _read(by_name[topic.strip("/").replace("/", "_") + ".csv"])
        assert len(rows) == n and all(len(r) == len(header) for r in rows), topic


def test_controller_state_columns_carry_units(
    exported: tuple[Path, list[Path], list[CycleRecord]],
) -> None:
    """controller_state.csv has t_s, dx_x_m ... qd_cmd_W2_rad_s and exact values."""
    _, paths, recs = exported
    header, rows = _read(next(p for p in paths if p.name == "controller_state.csv"))
    for col in (
        "t_s",
        "dx_x_m",
        "dx_rz_rad",
        "v_vz_m_s",
        "v_wx_rad_s",
        "twist_cmd_W_wz_rad_s",
        "qd_cmd_S1_rad_s",
        "qd_cmd_W2_rad_s",
        "p_tip_W_z_m",
        "quat_W_tip_w",
        "safety_state",
        "safety_reason",
        "extra.energy_J",
    ):
        assert col in header, col
    assert header[0] == "t_s"
    col = np.array([[float(r[header.index(f"dx_{a}")]) for a in ("x_m", "rz_rad")] for r in rows])
    np.testing.assert_array_equal(col, synth.logged([r.dx[[0, 5]] for r in recs]))
    assert [r[header.index("safety_state")] for r in rows] == [r.safety_state for r in recs]


def test_other_topics_columns(exported: tuple[Path, list[Path], list[CycleRecord]]) -> None:
    """Wrench, joint, contact and tf CSVs name axes and units as documented."""
    _, paths, _ = exported
    headers = {p.name: _read(p)[0] for p in paths}
    assert "wrench_S_tz_N_m" in headers["wrench_raw.csv"]
    assert "wrench_comp_B_W_fz_N" in headers["wrench_compensated.csv"]
    assert {"S1.position_rad", "W2.velocity_rad_s", "E1_cmd.velocity_rad_s"} <= set(
        headers["arm_joint_states.csv"]
    )
    assert {"testbed.foot_force_W_6_z_N", "reference.in_contact_1"} <= set(headers["contacts.csv"])
    assert "L6_knee.position_rad" in headers["robot_joint_states.csv"]
    assert {"twist_B_W_wz_rad_s", "vcom_W_z_m_s"} <= set(headers["truth_robot.csv"])
    assert "reference/astro_base.translation_z_m" in headers["tf.csv"]
    assert {"kind", "message", "data.value_N"} <= set(headers["events.csv"])

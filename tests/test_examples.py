"""Every script in examples/ runs as it is (short settings) and prints what it promises."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def run(name: str, *args: str) -> str:
    """The example's stdout; it imports this checkout's app (PYTHONPATH: the script's own
    folder comes first on its path, not the repository root)."""
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        cwd=ROOT,
        env=os.environ | {"PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_every_example_is_tested() -> None:
    """Each numbered example has a test below (a new example cannot go untested)."""
    names = sorted(p.name for p in EXAMPLES.glob("[0-9][0-9]_*.py"))
    tested = sorted(n for n in TESTED)
    assert names == tested


def test_01_landing_matches_the_reference() -> None:
    """The landing example prints both worlds and a restitution error within 5 %."""
    out = run("01_landing.py", "--short")
    assert re.search(r"^emulation\s+0\.1\d+ m/s", out, re.M), out
    err = float(re.search(r"restitution error: ([+-][\d.]+) %", out).group(1))  # type: ignore[union-attr]
    assert abs(err) < 5.0


def test_02_sweep_prints_one_row_per_delay() -> None:
    """The sweep example prints a row per delay for each arm; every row is within issue
    11's 2 % of the reference (measured: realistic arm -0.9 % / -0.8 %, ideal arm -0.7 % /
    -0.7 % at 0 / 10 ms sensor delay; the former predictor left +4.0 % on the realistic arm).
    """
    out = run("02_sweep.py", "--short")
    row = r"^\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s+([+-][\d.]+)$"
    realistic, ideal = (re.findall(row, part, re.M) for part in out.split("ideal arm:"))
    for rows in (realistic, ideal):
        assert [float(r[0]) for r in rows] == [0.0, 10.0]
    for rows in (realistic, ideal):
        assert all(abs(float(r[3])) < 2.0 for r in rows), rows


def test_03_read_log_writes_the_plot(tmp_path: Path) -> None:
    """The log example reads the cycles back and writes a PNG of the landing."""
    png = tmp_path / "landing.png"
    out = run("03_read_log.py", "--out", str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    n = int(re.search(r"landing\.mcap: (\d+) cycles", out).group(1))  # type: ignore[union-attr]
    assert n > 1500  # settle + launch + 1.5 s of emulation at 1 kHz
    peak = float(re.search(r"peak \|F_z\| ([\d.]+) N", out).group(1))  # type: ignore[union-attr]
    assert peak > 5.0


def test_04_engine_library_ends_in_fault_after_the_estop() -> None:
    """The engine example starts, retunes C live and ends in FAULT after its e-stop."""
    out = run("04_engine_library.py")
    last = out.strip().splitlines()[-1]
    assert last.startswith("100 cycles after the e-stop") and "FAULT" in last
    assert "C_z = 5 N s/m" in out


def test_05_custom_experiment_runs_and_bad_values_are_refused() -> None:
    """The custom experiment file runs (emulation within 10 % of the reference) and a bad
    file is refused with its YAML path."""
    out = run("05_custom_experiment.py")
    e = {
        m.group(1): float(m.group(2))
        for m in re.finditer(r"^(emulation|reference)\s.*restitution ([\d.]+)$", out, re.M)
    }
    assert e["reference"] > 0.2
    assert abs(e["emulation"] - e["reference"]) / e["reference"] < 0.10
    assert "refused as expected" in out and "surface.tilt_deg" in out


TESTED = [
    "01_landing.py",
    "02_sweep.py",
    "03_read_log.py",
    "04_engine_library.py",
    "05_custom_experiment.py",
]


@pytest.fixture(autouse=True)
def _examples_exist() -> None:
    assert EXAMPLES.is_dir()

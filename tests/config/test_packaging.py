"""The configuration ships inside the package: an installed mgemu finds its presets from
any working directory, $MGEMU_CONFIG_DIR replaces them, and no presets is a loud error."""

from __future__ import annotations

import fnmatch
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import app
from app import cli, config

REPO = Path(__file__).resolve().parents[2]


def test_every_config_file_is_package_data():
    """Each file under app/config_data/ matches a package-data glob of pyproject.toml."""
    globs = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"
    ]["app"]
    files = [p for p in config.PACKAGE_CONFIG_DIR.rglob("*") if p.is_file()]
    assert len(files) >= 7
    assert config.PACKAGE_CONFIG_DIR.parent == Path(app.__file__).parent
    for p in files:
        rel = p.relative_to(REPO / "app").as_posix()
        assert any(fnmatch.fnmatch(rel, g) and rel.count("/") == g.count("/") for g in globs), rel


def test_config_dir_override(tmp_path, monkeypatch):
    """$MGEMU_CONFIG_DIR replaces the shipped directory: its default and presets are used."""
    shutil.copytree(config.PACKAGE_CONFIG_DIR, tmp_path / "cfg")
    (tmp_path / "cfg" / "experiments" / "mine.yaml").write_text("experiment: {name: mine}\n")
    text = (tmp_path / "cfg" / "default.yaml").read_text().replace("rate_hz: 1000", "rate_hz: 500")
    (tmp_path / "cfg" / "default.yaml").write_text(text)
    monkeypatch.setenv("MGEMU_CONFIG_DIR", str(tmp_path / "cfg"))
    monkeypatch.chdir(tmp_path)
    assert "mine" in config.list_experiments()
    cfg = config.load("mine")
    assert (cfg.experiment.name, cfg.loop.rate_hz) == ("mine", 500)


def test_list_fails_loudly_without_presets(tmp_path, monkeypatch, capsys):
    """`mgemu list` exits non-zero saying where it looked when it finds no presets."""
    monkeypatch.setenv("MGEMU_CONFIG_DIR", str(tmp_path))
    assert cli.main(["list"]) == 2
    err = capsys.readouterr().err
    assert "no experiment presets" in err and str(tmp_path) in err and "MGEMU_CONFIG_DIR" in err


def test_missing_default_names_the_override(tmp_path, monkeypatch):
    """A config directory without default.yaml says it came from $MGEMU_CONFIG_DIR."""
    monkeypatch.setenv("MGEMU_CONFIG_DIR", str(tmp_path))
    with pytest.raises(config.ConfigError, match=r"default\.yaml: no such file.*MGEMU_CONFIG_DIR"):
        config.load()


def test_list_prints_every_preset(capsys):
    """`mgemu list` prints each shipped preset with its description."""
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in config.list_experiments())


def _run(cmd: list, cwd: Path, env: dict, timeout: float = 300) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"{cmd}\n{res.stdout[-2000:]}\n{res.stderr[-4000:]}"
    return res


@pytest.mark.slow
def test_wheel_install_runs_a_preset_from_another_directory(tmp_path):
    """A non-editable `pip install .` into a fresh venv (nothing downloaded) runs
    `mgemu run velocity_profile --json` from an unrelated directory, writing its log."""
    src = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    shutil.copytree(REPO / "app", src / "app", ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, src / name)
    venv = tmp_path / "venv"
    subprocess.run(
        [sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)],
        check=True,
        timeout=120,
    )
    py, mgemu = venv / "bin" / "python", venv / "bin" / "mgemu"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "MGEMU_CONFIG_DIR")}
    pip = [str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    _run([*pip, "--no-deps", "--no-build-isolation", "--no-index", str(src)], tmp_path, env)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = _run([str(py), "-c", "import app.config as c; print(c.config_dir())"], elsewhere, env)
    assert Path(where.stdout.strip()).is_relative_to(venv)  # the wheel's copy, not the repo's
    res = _run([str(mgemu), "run", "velocity_profile", "--json"], elsewhere, env)
    summary = json.loads(res.stdout)
    assert summary["experiment"] == "velocity_profile"
    assert summary["emulation"]["restitution"] > 0.5
    assert len(list((elsewhere / "runs").glob("velocity_profile-*.mcap"))) == 1

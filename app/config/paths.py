"""The config directory: the package's ``config_data/`` or ``$MGEMU_CONFIG_DIR``."""

from __future__ import annotations

import os
from pathlib import Path

CONFIG_DIR_ENV = "MGEMU_CONFIG_DIR"
PACKAGE_CONFIG_DIR = Path(__file__).resolve().parent.parent / "config_data"
"""The configuration shipped in the package (default.yaml, experiments/)."""


def config_dir() -> Path:
    """$MGEMU_CONFIG_DIR if set, else the package's ``config_data/`` (any working directory)."""
    env = os.environ.get(CONFIG_DIR_ENV, "").strip()
    return Path(env).expanduser() if env else PACKAGE_CONFIG_DIR


CONFIG_DIR = config_dir()
"""The config directory in force when this module was imported."""

"""Headless Chromium (Debian's) for the console's end-to-end tests."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

CHROMIUM = "/usr/bin/chromium"
WAIT_MS = 240_000
"""Bound of every wait on a page [ms]: software-rendered Chromium on a loaded 2-core
machine can take minutes to show the console; only a broken page reaches it."""
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
    "--disable-quic",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]


def pixels(png: bytes) -> np.ndarray:
    """RGB pixels (h, w, 3) of a PNG screenshot."""
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def looks_rendered(rgb: np.ndarray) -> bool:
    """True when an image is not blank: many colours and real contrast (a 3D scene)."""
    flat = rgb.reshape(-1, 3)
    colours = len(np.unique(flat[:: max(1, len(flat) // 50_000)], axis=0))
    return colours > 50 and float(flat.std(axis=0).mean()) > 10.0

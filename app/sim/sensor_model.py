"""Simulated F/T sensor electronics: delay, noise, quantization, saturation (pure numpy).

Applied in this order to the true wrench of each cycle:

1. delay of ``round(delay_s / dt)`` samples (a FIFO; before it fills, the first wrench
   repeats, as if the sensor had been seeing it all along);
2. additive Gaussian noise of ``noise_std`` per axis (``numpy`` generator seeded by
   ``sensor.seed``, so runs are repeatable);
3. quantization to ``resolution`` per axis (round to the nearest count);
4. saturation at +/- ``range`` per axis; the status word gets :data:`STATUS_SATURATED` and
   the bit ``1 << (8 + axis)`` of every saturated axis.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from app.config import SensorConfig

STATUS_SATURATED = 0x1
"""Status bit: at least one axis is at its range limit."""
NOISE_BLOCK = 1024
"""Noise samples drawn per generator call (the stream is fixed by the seed)."""
STATUS_AXIS_SHIFT = 8
"""Bit ``STATUS_AXIS_SHIFT + k`` is set when axis k (Fx..Tz) is saturated."""


class SensorReading(NamedTuple):
    wrench_S: np.ndarray
    """(6,) measured force [N] and torque [N m] in S."""
    status: int
    """0 healthy; see STATUS_SATURATED."""


class SensorModel:
    """Turns the true wrench of each cycle into what the sensor reports."""

    def __init__(self, sensor_cfg: SensorConfig, dt: float) -> None:
        """sensor_cfg: sensor section of the config. dt: Sample period [s]."""
        self._setup(
            int(round(sensor_cfg.delay_s / dt)),
            np.asarray(sensor_cfg.noise_std, dtype=float),
            np.asarray(sensor_cfg.resolution, dtype=float),
            np.asarray(sensor_cfg.range, dtype=float),
            np.asarray(sensor_cfg.bias_S, dtype=float),
            sensor_cfg.seed,
        )

    @classmethod
    def accelerometer(cls, sensor_cfg: SensorConfig, dt: float) -> SensorModel:
        """The same electronics for the accelerometer sampled with the wrench (3 axes, the
        wrench's delay, ``sensor.accelerometer``'s noise, quantum and range, no bias; its
        noise stream seeded by ``sensor.seed + 1``)."""
        acc = sensor_cfg.accelerometer
        model = cls.__new__(cls)
        model._setup(
            int(round(sensor_cfg.delay_s / dt)),
            np.full(3, acc.noise_std_m_s2),
            np.full(3, acc.resolution_m_s2),
            np.full(3, acc.range_m_s2),
            np.zeros(3),
            sensor_cfg.seed + 1,
        )
        return model

    def _setup(
        self,
        delay_samples: int,
        noise_std: np.ndarray,
        resolution: np.ndarray,
        range_: np.ndarray,
        bias: np.ndarray,
        seed: int,
    ) -> None:
        n = len(noise_std)
        self.axes = n
        """Values per sample (6: force and torque; 3: an accelerometer)."""
        self.delay_samples = delay_samples
        self.noise_std, self.resolution, self.range = noise_std, resolution, range_
        self._inv_resolution = 1.0 / self.resolution
        self._noisy = bool(np.any(self.noise_std > 0))
        self.bias = bias
        """(axes,) offset the simulated electronics add (exercises tare and calibration)."""
        self._params = np.array([self.bias, self._inv_resolution, self.resolution, self.range])
        """(4, axes) bias, 1 / resolution, resolution, range: the kernel's constants."""
        self._rng = np.random.default_rng(seed)
        self._noise_block = np.zeros((NOISE_BLOCK, n))
        self._noise_row = NOISE_BLOCK
        self._fifo = np.zeros((self.delay_samples + 1, n))
        """Ring of the true values over the delay (row _slot is written next)."""
        self._slot = -1
        """-1 before the first sample."""
        self._no_noise = np.zeros((1, n))
        load_kernel()

    def measure(self, true_wrench_S: np.ndarray) -> SensorReading:
        """One sample from the true wrench in S [N, N m] (or acceleration [m/s^2]) ->
        (measured values, status)."""
        w_true = np.asarray(true_wrench_S, dtype=float).reshape(self.axes)
        if self._slot < 0:  # the FIFO starts full of the first wrench
            self._fifo[:] = w_true
            self._slot = 0
        noise, row = self._no_noise, 0
        if self._noisy:  # the next row of a block of NOISE_BLOCK draws (faster than one)
            if self._noise_row >= NOISE_BLOCK:
                self._rng.standard_normal(out=self._noise_block)
                self._noise_block *= self.noise_std
                self._noise_row = 0
            noise, row = self._noise_block, self._noise_row
            self._noise_row += 1
        out = np.empty(self.axes)
        status = _electronics(w_true, self._fifo, self._slot, noise, row, self._params, out)
        self._slot = (self._slot + 1) % len(self._fifo)
        return SensorReading(out, status)


_loaded = False


def load_kernel() -> None:
    """Load (or compile) the kernel once per process, before any cycle needs it."""
    global _loaded
    if not _loaded:
        _electronics(
            np.ones(6), np.zeros((1, 6)), 0, np.zeros((1, 6)), 0, np.ones((4, 6)), np.zeros(6)
        )
        _loaded = True


@njit(cache=True, error_model="numpy")
def _electronics(
    w_true: np.ndarray,
    fifo: np.ndarray,
    slot: int,
    noise: np.ndarray,
    row: int,
    params: np.ndarray,
    out: np.ndarray,
) -> int:  # pragma: no cover - compiled
    """Steps 1-4 of the module docstring into out (axes,); returns the status word.

    fifo: (delay + 1, axes) ring of true values; this one goes to row ``slot`` and the one
    ``delay`` samples old is read from the next row. noise[row]: this sample's noise (axes,).
    params: (4, axes) bias, 1 / resolution, resolution, range."""
    fifo[slot] = w_true
    old = fifo[(slot + 1) % fifo.shape[0]]
    bias, inv_resolution, resolution, range_ = params[0], params[1], params[2], params[3]
    status = 0
    for i in range(out.shape[0]):
        w = np.rint(((old[i] + noise[row, i]) + bias[i]) * inv_resolution[i]) * resolution[i]
        if abs(w) >= range_[i]:
            status |= STATUS_SATURATED | (1 << (STATUS_AXIS_SHIFT + i))
            w = min(max(w, -range_[i]), range_[i])
        out[i] = w
    return status

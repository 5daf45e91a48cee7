r"""The simulated PA10's servo interface: encoders going out, a lagged command coming in.

Preallocated arrays, nothing allocated per cycle; each part's cycle is one compiled function
(numba, like :mod:`app.sim.sensor_model`): :func:`_encode`, :func:`_command_step`. Everything
the controller sees of the simulated arm passes through :class:`ArmInterface`:

- **Encoders** (:class:`EncoderModel`, ``arm.encoders``): each control cycle the true
  joint angle is quantized to ``resolution_rad`` (round to the nearest count); the
  reported velocity is what a servo interface gives, the difference of two consecutive
  quantized angles over the cycle, through a first-order low-pass of cut-off
  ``velocity_filter_hz`` (exact discretization, :math:`\alpha = 1 - e^{-2\pi f_c \Delta t}`),
  plus Gaussian noise of ``velocity_noise_rad_s`` (generator seeded by
  ``arm.encoders.seed``). ``enabled: false`` reports the plant's exact angles and
  velocities.
- **Command path** (:class:`ServoCommandPath`): a command reaches the joint servo
  ``controller.command_latency_s`` later (a ring of whole control cycles), then through the
  drive's first-order velocity lag ``arm.servo.velocity_time_constant_s``,
  :math:`y_{k+1} = y_k + (1 - e^{-\Delta t/\tau})(u_k - y_k)`, held over the cycle.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from app.config import Config, EncoderConfig

N_JOINTS = 7
NOISE_BLOCK = 1024
"""Velocity-noise samples drawn per generator call (the stream is fixed by the seed)."""


class EncoderModel:
    """Joint angles and velocities as the servo interface reports them (module docstring)."""

    def __init__(self, enc: EncoderConfig, dt: float) -> None:
        """enc: the ``arm.encoders`` section. dt: sample period [s]."""
        self.enabled = enc.enabled
        self.resolution_rad = float(enc.resolution_rad)
        self.noise_rad_s = float(enc.velocity_noise_rad_s) if enc.enabled else 0.0
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * enc.velocity_filter_hz * dt)
        self.inv_dt = 1.0 / dt
        self._seed = enc.seed
        self.q_rad = np.zeros(N_JOINTS)
        """(7,) reported (quantized) joint angles [rad]."""
        self.qd_rad_s = np.zeros(N_JOINTS)
        """(7,) reported joint velocities [rad/s]."""
        self._resolution = self.resolution_rad if enc.enabled else 0.0
        """The count the angles are rounded to [rad] (0: none)."""
        self._q_prev = np.zeros(N_JOINTS)
        self._qd_filt = np.zeros(N_JOINTS)
        self._noise = np.zeros((NOISE_BLOCK, N_JOINTS))
        self._no_noise = np.zeros(N_JOINTS)
        self._row = NOISE_BLOCK
        self._rng = np.random.default_rng(self._seed)
        load_kernels()

    def reset(self, q_true_rad: np.ndarray) -> None:
        """Start at rest at these true angles [rad] (filter and noise stream restarted)."""
        self._rng = np.random.default_rng(self._seed)
        self._row = NOISE_BLOCK
        _quantize(q_true_rad, self._resolution, self._q_prev)
        self.q_rad[:] = self._q_prev
        self._qd_filt[:] = 0.0
        self.qd_rad_s[:] = 0.0

    def sample(self, q_true_rad: np.ndarray, qd_true_rad_s: np.ndarray) -> None:
        """One cycle: update q_rad and qd_rad_s from the plant's true state [rad, rad/s]."""
        if not self.enabled:
            self.q_rad[:] = q_true_rad
            self.qd_rad_s[:] = qd_true_rad_s
            return
        noise = self._no_noise
        if self.noise_rad_s > 0.0:
            if self._row >= NOISE_BLOCK:
                self._rng.standard_normal(out=self._noise)
                self._noise *= self.noise_rad_s
                self._row = 0
            noise = self._noise[self._row]
            self._row += 1
        _encode(
            q_true_rad, self._resolution, self.inv_dt, self.alpha, noise,
            self.q_rad, self._q_prev, self._qd_filt, self.qd_rad_s,
        )  # fmt: skip


class ServoCommandPath:
    """Command latency (whole cycles) then the drive's first-order velocity lag."""

    def __init__(self, latency_cycles: int, time_constant_s: float, dt: float) -> None:
        """latency_cycles: control cycles a command waits (>= 0). time_constant_s: lag tau
        [s] (0: none). dt: control period [s]."""
        if latency_cycles < 0:
            raise ValueError(f"latency_cycles must be >= 0, got {latency_cycles}")
        self.latency_cycles = int(latency_cycles)
        self.gain = 1.0 - math.exp(-dt / time_constant_s) if time_constant_s > 0.0 else 1.0
        self._ring = np.zeros((self.latency_cycles + 1, N_JOINTS))
        self._head = 0
        self.setpoint_rad_s = np.zeros(N_JOINTS)
        """(7,) velocity setpoint at the joint servo this cycle [rad/s]."""
        load_kernels()

    def clear(self) -> None:
        """Zero every command in flight and the lag's state."""
        self._ring[:] = 0.0
        self.setpoint_rad_s[:] = 0.0

    def step(self, command_rad_s: np.ndarray) -> np.ndarray:
        """Queue this cycle's command [rad/s] (7,); the servo setpoint for the cycle now
        starting (a view, valid until the next step)."""
        self._head = _command_step(
            self._ring, self._head, command_rad_s, self.gain, self.setpoint_rad_s
        )
        return self.setpoint_rad_s


class ArmInterface:
    """Encoders and command path of the simulated arm, from the config."""

    def __init__(self, cfg: Config, dt: float) -> None:
        """cfg: the whole config (arm.encoders, arm.servo, controller.command_latency_s).
        dt: control period [s]."""
        self.encoders = EncoderModel(cfg.arm.encoders, dt)
        self.command_path = ServoCommandPath(
            int(round(cfg.controller.command_latency_s / dt)),
            cfg.arm.servo.velocity_time_constant_s,
            dt,
        )


_loaded = False


def load_kernels() -> None:
    """Load (or compile) the kernels once per process, before any cycle needs them."""
    global _loaded
    if not _loaded:
        z = np.zeros(N_JOINTS)
        _quantize(z, 1.0, z.copy())
        _encode(z, 1.0, 1.0, 1.0, z, z.copy(), z.copy(), z.copy(), z.copy())
        _command_step(np.zeros((1, N_JOINTS)), 0, z, 1.0, z.copy())
        _loaded = True


@njit(cache=True, error_model="numpy")
def _quantize(
    q_rad: np.ndarray, resolution_rad: float, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Angles q_rad rounded to the nearest count of resolution_rad (0: as they are) into
    out."""
    for i in range(q_rad.shape[0]):
        q = q_rad[i]
        out[i] = np.rint(q / resolution_rad) * resolution_rad if resolution_rad > 0.0 else q


@njit(cache=True, error_model="numpy")
def _encode(
    q_true: np.ndarray,
    resolution_rad: float,
    inv_dt: float,
    alpha: float,
    noise: np.ndarray,
    q_out: np.ndarray,
    q_prev: np.ndarray,
    qd_filt: np.ndarray,
    qd_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """One cycle of :meth:`EncoderModel.sample` (module docstring): q_out the quantized
    angles, qd_filt += alpha ((q_out - q_prev) / dt - qd_filt), qd_out = qd_filt + noise,
    q_prev = q_out."""
    _quantize(q_true, resolution_rad, q_out)
    for i in range(q_true.shape[0]):
        d = (q_out[i] - q_prev[i]) * inv_dt
        f = qd_filt[i] + (d - qd_filt[i]) * alpha
        qd_filt[i] = f
        q_prev[i] = q_out[i]
        qd_out[i] = f + noise[i]


@njit(cache=True, error_model="numpy")
def _command_step(
    ring: np.ndarray, head: int, command: np.ndarray, gain: float, setpoint: np.ndarray
) -> int:  # pragma: no cover - compiled
    """One cycle of :meth:`ServoCommandPath.step`: command into ring[head], the command of
    latency_cycles ago (the next row) through the lag, setpoint += gain (arrived -
    setpoint); returns the next head."""
    head_next = (head + 1) % ring.shape[0]
    for i in range(command.shape[0]):
        ring[head, i] = command[i]
    for i in range(command.shape[0]):
        setpoint[i] += (ring[head_next, i] - setpoint[i]) * gain
    return head_next

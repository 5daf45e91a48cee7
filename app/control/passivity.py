r"""Passivity observer: energy through the emulator port against the virtual model's energy.

The emulator is a *port* between the real world and the virtual model of eq. (1). Per
cycle the observer integrates the port energy

.. math::  E_{port}(t) = \sum_k \tfrac12 (P_{k-1} + P_k)\, \Delta t, \quad
           P_k = F_k \cdot v_k \quad [J]  \text{ (trapezoidal rule)},

**the energy delivered to the emulated body through the port** by its surroundings:
``F`` is the wrench the surroundings apply to the body (the compensated contact wrench,
in W) and ``v`` the body's twist at the same instant (in W). Positive: the surroundings did
work on the body. The virtual model stores :math:`E_{model} = \tfrac12 \sum_i m_i v_i^2 +
\tfrac12 \sum_i K_i \Delta x_i^2` and dissipates :math:`\sum_i C_i v_i^2`, so an ideal
(passive) emulation has

.. math::  E_{net} = (E_{model}(t) - E_{model}(0)) - E_{port}(t) \le 0 ,

zero for a lossless model (C = 0). ``E_net > 0`` is energy the emulator *created* (delay,
sampling, lag): the run gains energy. This is the observer of Ryu, Hannaford et al.,
"Time Domain Passivity Control of Haptic Interfaces", IEEE T-RA 18(1), 2002, with the sign
chosen so that "positive = generated".

Pairing: ``F`` and ``v`` must belong to the same physical instant. A sensor sample that is
``d`` late should be paired with the twist ``d`` earlier; :class:`TwistDelayLine` keeps
that history. The update is plain float arithmetic (a few microseconds per call).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np


def model_energy(
    m: np.ndarray | list[float],
    K: np.ndarray | list[float],
    dx: np.ndarray | list[float],
    v: np.ndarray | list[float],
) -> float:
    r"""Energy stored in the virtual model, :math:`\tfrac12 m v^2 + \tfrac12 K \Delta x^2`
    summed over the axes [J]. m, K, dx, v: (6,) in the units of eq. (1)."""
    e = 0.0
    for mi, ki, xi, vi in zip(m, K, dx, v, strict=True):
        e += 0.5 * (float(mi) * float(vi) * float(vi) + float(ki) * float(xi) * float(xi))
    return e


class PassivityObserver:
    """Accumulates the port energy every control cycle and reports the net energy created."""

    __slots__ = ("dt", "e_port_J", "e_model0_J", "_last_power_W")

    def __init__(self, dt: float, initial_model_energy_J: float = 0.0) -> None:
        """dt: control period [s]. initial_model_energy_J: E_model when observing starts [J]."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.dt = float(dt)
        self.e_port_J = 0.0
        self.e_model0_J = float(initial_model_energy_J)
        self._last_power_W = 0.0

    def reset(self, model_energy_J: float = 0.0) -> None:
        """Start observing afresh from a model that stores ``model_energy_J`` [J]."""
        self.e_port_J = 0.0
        self.e_model0_J = float(model_energy_J)
        self._last_power_W = 0.0

    def update(self, wrench_W: np.ndarray, twist_W: np.ndarray) -> float:
        """Add F . v dt for one cycle; returns the accumulated port energy E_port [J].

        wrench_W: (6,) wrench on the body [N, N m]. twist_W: (6,) body twist at the same
        instant [m/s, rad/s].
        """
        f = wrench_W.tolist() if isinstance(wrench_W, np.ndarray) else list(wrench_W)
        w = twist_W.tolist() if isinstance(twist_W, np.ndarray) else list(twist_W)
        p = f[0] * w[0] + f[1] * w[1] + f[2] * w[2] + f[3] * w[3] + f[4] * w[4] + f[5] * w[5]
        self.e_port_J += 0.5 * (p + self._last_power_W) * self.dt
        self._last_power_W = p
        return self.e_port_J

    def restore(self, e_port_J: float, power_W: float) -> None:
        """Take over the port energy [J] and the last power [W] of an update made
        elsewhere (the compiled passivity controller's, the same sums)."""
        self.e_port_J = e_port_J
        self._last_power_W = power_W

    @property
    def power_W(self) -> float:
        """Port power of the last update [W]."""
        return self._last_power_W

    def net(self, model_energy_J: float) -> float:
        """Energy the emulator created so far [J]: (E_model - E_model(0)) - E_port.

        Positive: the run gains energy (not passive). Zero: ideal lossless emulation.
        Negative: the model dissipated (damping C).
        """
        return (float(model_energy_J) - self.e_model0_J) - self.e_port_J


class TwistDelayLine:
    """The twist of ``delay_steps`` cycles ago, to pair with a sensor sample that old."""

    __slots__ = ("_buf",)

    def __init__(self, delay_steps: int) -> None:
        """delay_steps: sensor delay in control cycles (>= 0)."""
        if delay_steps < 0:
            raise ValueError(f"delay_steps must be >= 0, got {delay_steps}")
        self._buf: deque[np.ndarray] = deque(maxlen=delay_steps + 1)

    def push(self, twist_W: np.ndarray) -> np.ndarray:
        """Store the current twist; return the one ``delay_steps`` cycles old (or the oldest)."""
        self._buf.append(np.asarray(twist_W, dtype=float))
        return self._buf[0]


def observe_run(
    dt: float,
    wrench_W: np.ndarray,
    twist_W: np.ndarray,
    model_energy_J: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Offline observer over a recorded run: (E_port (n,), E_net (n,)) [J].

    wrench_W: (n, 6) or (n, 3); twist_W: same shape, time-aligned; model_energy_J: (n,).
    Uses the same trapezoidal rule as :class:`PassivityObserver` (E_port[k] includes k).
    """
    F = np.asarray(wrench_W, dtype=float)
    V = np.asarray(twist_W, dtype=float)
    p = np.einsum("ij,ij->i", F, V)
    e_port = np.cumsum(0.5 * (p + np.concatenate(([0.0], p[:-1])))) * dt
    e_model = np.asarray(model_energy_J, dtype=float)
    return e_port, (e_model - e_model[0]) - e_port

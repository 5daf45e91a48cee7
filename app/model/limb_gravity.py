r"""The gravity ASTRO's limbs carry on the testbed, and what their servos cancel of it.

On the testbed ASTRO hangs on the arm in the lab's 1 g; in the world it emulates its limbs
carry the emulated gravity :math:`g_e` only, and none in free flight (a uniform field
accelerates base and limbs alike). The arm gives the base the emulated body's motion, in
free flight its fall :math:`g_e`, so in the base's frame the testbed's limbs feel
:math:`g - a_B`: :math:`G - g_e` in free flight, :math:`G` once landed, against 0 and
:math:`g_e` in the emulated world. Servos that cancel :math:`G - g_e` of it (along
:math:`-z_W`) leave exactly the emulated world's load in both phases.
"""

from __future__ import annotations

import numpy as np

from app.config import G_EARTH, Config


def servo_gravity_W(cfg: Config) -> np.ndarray:
    """The gravity the testbed's limb servos cancel, in W [m/s^2] -> (3,): the lab's 1 g
    less the emulated gravity when ``robot.limbs.gravity_compensation``, else none."""
    if cfg.robot.payload != "astro" or not cfg.robot.limbs.gravity_compensation:
        return np.zeros(3)
    return np.array([0.0, 0.0, -(G_EARTH - cfg.controller.gravity.g_m_s2)])


def limb_load_gravity_W(cfg: Config) -> np.ndarray:
    """The gravity ASTRO's limbs carry on the testbed once their servos cancel theirs, in W
    [m/s^2] -> (3,): the emulated gravity with compensation, else the lab's 1 g."""
    return np.array([0.0, 0.0, -G_EARTH]) - servo_gravity_W(cfg)

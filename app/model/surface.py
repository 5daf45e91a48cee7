r"""The landing table as a physical spring-damper: a light top on a slide along its normal.

MuJoCo's soft contacts act in constraint space: a contact row behaves as
:math:`\ddot r + b\dot r + k r = (1-d)\,a_u`, so its stiffness in N/m is :math:`k` times the
row's effective mass, i.e. whatever is behind the foot (a free body plus the virtual mass
in the reference world, the payload on the servoed arm in the testbed). Measured with the
former direct solref :math:`k = K/m_s`: 3000 N/m configured gave ~18,000 N/m in the
reference world and ~11,600 N/m in the testbed for the same probe.

Here the compliance is a joint, whose passive forces are not mass-scaled:

- body ``table_top`` (mass ``surface.top_mass_kg``, weight compensated with ``gravcomp``
  so it rests at ``surface.height_m`` in 1 g and in micro-g alike) on the slide joint
  ``table_slide`` along the tilted normal, with MuJoCo ``stiffness`` :math:`K` =
  ``surface.stiffness_N_m`` [N/m] and ``damping`` :math:`c` [N s/m]:
  :math:`m_t\ddot x = -Kx - c\dot x + f_{feet}`;
- :math:`c` = ``surface.damping_Ns_m``, a property of the table, never of what lands on
  it: a rigid body of mass M landing on the table has damping ratio
  :math:`\zeta = c / (2\sqrt{K M})` (restitution :math:`e^{-\pi\zeta/\sqrt{1-\zeta^2}}`,
  :func:`damping_ratio_for`), so a lighter virtual mass rebounds less and a heavier one
  more, as on a real table; undamped, contact time :math:`\pi\sqrt{(M + m_t)/K}` (eq. 20,
  the top's mass added);
- the foot/top contact itself is stiff: standard solref ``(timeconst, dampratio)`` with
  timeconst = :data:`CONTACT_TIMECONST_STEPS` physics steps, dampratio
  :data:`CONTACT_DAMPRATIO` and the constant impedance of :data:`app.model.mjcf.CONTACT_SOLIMP`.
  Its stiffness is about :math:`m_{eff}/(\tau\zeta_c)^2` with :math:`m_{eff} \le m_t` the
  row's effective mass (:func:`contact_stiffness_N_m`), in series with K;
  :func:`check_surface` refuses a configuration where that would soften K by more than
  :data:`MAX_CONTACT_COMPLIANCE`, or where the top's own modes are too fast for the step.

At the first touch the top is brought to the foot's speed (an inner collision: the feet and
the top bounce for a few ms, which impact analysis merges into one contact; the top takes a
share :math:`m_t/(m+m_t)` of the energy). Measured (tests/sim/test_surface.py): a probe of
6 or 12 kg on 3000 N/m with a 0.1 kg top touches for pi sqrt(m/K) within ~1.5 % in the
reference world, and the emulated probe within ~2.5 % of pi sqrt(M/K) in the testbed.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from app.config import Config
from app.errors import ConfigError

CONTACT_TIMECONST_STEPS = 4.0
"""Time constant of the foot/top contact row, in physics steps [-]."""
CONTACT_DAMPRATIO = 0.5
"""Damping ratio of the foot/top contact row [-]. With timeconst = 4 steps the row's
stiffness is (omega h)^2 = 1/4 and its damping b h = 1/2. Measured (probe drops, 12 kg on
3000 N/m): in the testbed (semi-implicit steps) b h = 1 or omega h = 0.7 kick the top off
the foot at the first touch (the probe and the top bounce, contact time -5 to -13 %, the
emulation drifts from the reference); softer rows (omega h = 1/4 with a 0.1 kg top) add
~5-30 % compliance on a 30 kN/m table."""
MAX_CONTACT_COMPLIANCE = 0.1
"""Largest K / contact stiffness accepted [-]. Measured on probe drops: 0.03 adds ~1.5 % to
the contact time, 0.1 ~4 %."""
MAX_TOP_OMEGA_DT = 2.0
"""Largest |s| h of the top's own modes (roots of m_t s^2 + c s + K) accepted [-] (RK4,
the reference world's integrator, is stable to 2.78 on the real axis)."""


class SurfaceParams(NamedTuple):
    stiffness_N_m: float
    """K of the top's suspension [N/m]."""
    damping_Ns_m: float
    """c of the top's suspension [N s/m]."""
    top_mass_kg: float
    """Moving mass of the top [kg]."""
    contact_solref: tuple[float, float]
    """Foot/top contact (timeconst [s], dampratio [-])."""
    contact_stiffness_N_m: float
    """Approximate stiffness of the foot/top contact, in series with K [N/m]."""


def physics_step_s(cfg: Config) -> float:
    """Plant step = 1 / (loop rate * substeps) [s]."""
    return 1.0 / (cfg.loop.rate_hz * cfg.loop.physics_substeps)


def damping_ratio_for(cfg: Config, mass_kg: float) -> float:
    r"""Damping ratio :math:`c / (2\sqrt{K M})` of a rigid body of mass M on the table [-]."""
    s = cfg.surface
    return float(s.damping_Ns_m) / (2.0 * math.sqrt(s.stiffness_N_m * mass_kg))


def contact_stiffness_N_m(cfg: Config) -> float:
    r"""Foot/top contact stiffness :math:`m_t / (\tau\zeta_c)^2` [N/m] (upper bound: the
    row's effective mass is the top's in series with the body behind the foot)."""
    tau = CONTACT_TIMECONST_STEPS * physics_step_s(cfg)
    return cfg.surface.top_mass_kg / (tau * CONTACT_DAMPRATIO) ** 2


def surface_params(cfg: Config) -> SurfaceParams:
    """Suspension and contact parameters of the table (see module doc)."""
    s = cfg.surface
    tau = CONTACT_TIMECONST_STEPS * physics_step_s(cfg)
    return SurfaceParams(
        stiffness_N_m=float(s.stiffness_N_m),
        damping_Ns_m=float(s.damping_Ns_m),
        top_mass_kg=float(s.top_mass_kg),
        contact_solref=(tau, CONTACT_DAMPRATIO),
        contact_stiffness_N_m=contact_stiffness_N_m(cfg),
    )


def check_surface(cfg: Config, p: SurfaceParams) -> None:
    """Raise ConfigError when the contact is too soft for K or the top too fast for the step."""
    h = physics_step_s(cfg)
    ratio = p.stiffness_N_m / p.contact_stiffness_N_m
    if ratio > MAX_CONTACT_COMPLIANCE:
        m_min = p.top_mass_kg * ratio / MAX_CONTACT_COMPLIANCE
        raise ConfigError(
            f"surface.stiffness_N_m: {p.stiffness_N_m:g} N/m is too stiff for a "
            f"{p.top_mass_kg:g} kg table top at a {h:g} s physics step (the foot contact, "
            f"~{p.contact_stiffness_N_m:.3g} N/m, would add {100 * ratio:.0f} % compliance); "
            f"raise surface.top_mass_kg to >= {m_min:.3g} or loop.physics_substeps"
        )
    roots = np.roots([p.top_mass_kg, p.damping_Ns_m, p.stiffness_N_m])
    if np.abs(roots).max() * h > MAX_TOP_OMEGA_DT:
        raise ConfigError(
            f"surface: the {p.top_mass_kg:g} kg table top on K = {p.stiffness_N_m:g} N/m, "
            f"c = {p.damping_Ns_m:.3g} N s/m moves too fast for the {h:g} s physics step "
            f"(|s| h = {np.abs(roots).max() * h:.2f} > {MAX_TOP_OMEGA_DT}); raise "
            "surface.top_mass_kg, lower surface.damping_Ns_m or raise "
            "loop.physics_substeps"
        )

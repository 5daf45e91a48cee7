r"""The paper's closed-form predictions (eq. 17-28) and the quasi-static criterion.

- limb compliance :math:`C = J K^{-1} J^T` (eq. 17), and from it the limb's stiffness along
  the surface normal for the foot's two regimes: a **sliding** foot carries only a normal
  force, :math:`k_n = 1 / (n^T C n)`; a **held** foot (sticking friction) is pinned, the
  body pressing it along n, :math:`k_n = n^T C^{-1} n` (stiffer: the other joints' lever
  arms hold it too). Which one applies (:func:`foot_regime`): held when the tangential /
  normal force ratio the held foot needs (from :math:`C^{-1} n`, or measured on the feet)
  is at most :math:`\mu`, sliding otherwise;
- the table (:mod:`app.model.surface`): one top on one spring :math:`K_s` =
  ``surface.stiffness_N_m`` shared by the touching limbs, so the landing stiffness is
  :math:`(\sum k_i)` in series with :math:`K_s`, i.e. limb i in series with its share
  :math:`K_s k_i / \sum k_j` (the foot contact and the top's mass change it by a few %);
- contact duration :math:`\Delta t = \pi\sqrt{m/K}` (eq. 20);
- contact force :math:`F = 2 m v / \Delta t = \tfrac{2}{\pi}\sqrt{mK}\,v` (eq. 19, 21), the
  *mean* force over the contact; the peak of the half-sine is :math:`\sqrt{mK}\,v`;
- the no-slip condition on a tilt :math:`\theta`: a contact force along the approach
  (W's vertical) has tangential / normal ratio :math:`\tan\theta` on the tilted top, so the
  foot holds iff :math:`\mu \ge \tan\theta` (:func:`no_slip`), whatever the approach speed.

About eq. (25)-(28): eq. (26) compares the dimensionless :math:`\mu` with a force
(:math:`\mu > f_{ci}\tan\theta`), and eq. (27)-(28) carry that into an approach-velocity
"bound" :math:`v < \tan\theta\,\mu\,\pi\sqrt{m/K} / (2m)` whose units are s/kg, not m/s:
the printed eq. (25)-(28) are dimensionally wrong. The ratio of eq. (25) done right is the
no-slip condition above. :func:`approach_velocity_bound_as_printed` keeps the printed
eq. (28) (a number in SI units only), labelled as printed wherever it is shown.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from app.errors import EmulatorError

if TYPE_CHECKING:
    from app.config import Config


def limb_compliance(J: np.ndarray, joint_stiffness: np.ndarray) -> np.ndarray:
    r"""Cartesian compliance of a limb's foot, eq. (17): C = J K^-1 J^T -> (3, 3) [m/N].

    J: (3, n) foot Jacobian [m/rad]. joint_stiffness: (n,) k_i of eq. (12) [N m/rad] (> 0).
    """
    k = np.asarray(joint_stiffness, dtype=float)
    if np.any(k <= 0.0):
        raise EmulatorError(f"joint stiffness must be > 0 for eq. (17), got {k.tolist()}")
    J = np.asarray(J, dtype=float)
    return (J / k) @ J.T


def normal_stiffness(C: np.ndarray, normal_W: np.ndarray) -> float:
    """Stiffness of a compliance C [m/N] along the unit normal n: 1 / (n^T C n) [N/m]."""
    n = np.asarray(normal_W, dtype=float)
    n = n / np.linalg.norm(n)
    c = float(n @ C @ n)
    return math.inf if c <= 0.0 else 1.0 / c


def series(*k: float) -> float:
    """Springs in series [N/m]: 1 / sum(1/k_i) (an infinite stiffness adds nothing)."""
    s = sum(0.0 if math.isinf(x) else 1.0 / x for x in k)
    return math.inf if s == 0.0 else 1.0 / s


def held_normal_stiffness(C: np.ndarray, normal_W: np.ndarray) -> float:
    """Stiffness along n of a foot held in place (no slip): n^T C^-1 n [N/m]."""
    n = np.asarray(normal_W, dtype=float)
    n = n / np.linalg.norm(n)
    return float(n @ np.linalg.pinv(C) @ n)


def held_force_ratio(C: np.ndarray, normal_W: np.ndarray) -> float:
    """Tangential / normal ratio of the force a held foot takes when pressed along n [-]:
    f = C^-1 n, |f - (f.n) n| / (f.n) (what friction must supply for the foot to hold)."""
    n = np.asarray(normal_W, dtype=float)
    n = n / np.linalg.norm(n)
    f = np.linalg.pinv(C) @ n
    fn = float(f @ n)
    return math.inf if fn <= 0.0 else float(np.linalg.norm(f - fn * n)) / fn


def foot_regime(mu: float, tangential_normal_ratio: float) -> str:
    """'held' when friction can supply the ratio (ratio <= mu), else 'sliding'."""
    return "held" if tangential_normal_ratio <= mu else "sliding"


def no_slip(mu: float, theta_rad: float) -> bool:
    r"""The no-slip condition on a tilt theta: :math:`\mu \ge \tan\theta` [-]."""
    return mu >= math.tan(theta_rad)


def contact_duration(m: float, K: float) -> float:
    r"""Elastic contact duration, eq. (20): pi sqrt(m/K) [s]. m [kg], K [N/m]."""
    return math.pi * math.sqrt(m / K)


def contact_force_mean(m: float, K: float, v: float) -> float:
    r"""Mean contact force, eq. (21): (2/pi) sqrt(m K) v [N]; total over the N limbs (22)."""
    return 2.0 / math.pi * math.sqrt(m * K) * v


def contact_force_peak(m: float, K: float, v: float) -> float:
    """Peak of the half-sine contact force of the same mass-spring model: sqrt(m K) v [N]."""
    return math.sqrt(m * K) * v


def approach_velocity_bound_as_printed(m: float, K: float, mu: float, theta_rad: float) -> float:
    r"""The paper's eq. (28) **as printed**, :math:`\tan\theta\,\mu\,\pi\sqrt{m/K} / (2m)`:
    dimensionally wrong (s/kg), a number in SI units only; see :func:`no_slip`."""
    return math.tan(theta_rad) * mu * contact_duration(m, K) / (2.0 * m)


@dataclass(frozen=True)
class ImpactPrediction:
    mass_kg: float
    """Emulated mass m [kg]."""
    stiffness_N_m: float
    """Total contact stiffness K along the normal (limbs in parallel) [N/m]."""
    n_contacts: int
    """N, limbs (or probe) touching at landing."""
    contact_duration_s: float
    contact_force_mean_N: float
    contact_force_peak_N: float
    limb_normal_stiffness_N_m: tuple[float, ...]
    """Per-limb stiffness along the normal in the regime that applies, limb compliance
    (eq. 17) in series with its share of the table spring when the first-touching limbs
    share it [N/m]; empty for the probe."""
    foot_regime: str = "held"
    """'held' (sticking feet, n^T C^-1 n) or 'sliding' (1 / n^T C n): which eq. (17)
    stiffness applies; 'held' for the probe (no limbs)."""
    tangential_normal_ratio: float = 0.0
    """Tangential / normal foot force ratio the regime was chosen from [-]."""
    ratio_source: str = "model"
    """'model' (what a held foot needs, from C^-1 n) or 'measured' (the run's feet)."""
    limb_stiffness_held_N_m: float = math.nan
    """Own normal stiffness of one first-touching limb, foot held: n^T C^-1 n [N/m]."""
    limb_stiffness_sliding_N_m: float = math.nan
    """Own normal stiffness of one first-touching limb, foot sliding: 1 / n^T C n [N/m]."""
    friction: float = math.nan
    """mu [-]."""
    no_slip: bool = True
    """mu >= tan(theta): a force along the approach does not slide the feet."""
    friction_needed: float = 0.0
    """tan(theta), the friction the no-slip condition needs [-]."""
    approach_velocity_bound_as_printed: float = 0.0
    """The paper's eq. (28) as printed (dimensionally wrong: s/kg), SI numbers only."""

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def predict_impact(
    mass_kg: float,
    contact_stiffness_N_m: list[float],
    v_approach_m_s: float,
    mu: float,
    theta_rad: float,
    limb_stiffness_N_m: tuple[float, ...] = (),
) -> ImpactPrediction:
    """Predictions for N contacts in parallel (stiffness per contact [N/m]); the foot
    regime fields are :func:`predict_from_config`'s."""
    K = float(sum(contact_stiffness_N_m))
    if K <= 0.0 or mass_kg <= 0.0:
        raise EmulatorError(f"need a positive mass and contact stiffness, got {mass_kg}, {K}")
    return ImpactPrediction(
        mass_kg=mass_kg,
        stiffness_N_m=K,
        n_contacts=len(contact_stiffness_N_m),
        contact_duration_s=contact_duration(mass_kg, K),
        contact_force_mean_N=contact_force_mean(mass_kg, K, v_approach_m_s),
        contact_force_peak_N=contact_force_peak(mass_kg, K, v_approach_m_s),
        limb_normal_stiffness_N_m=limb_stiffness_N_m,
        friction=mu,
        no_slip=no_slip(mu, theta_rad),
        friction_needed=math.tan(theta_rad),
        approach_velocity_bound_as_printed=approach_velocity_bound_as_printed(
            mass_kg, K, mu, theta_rad
        ),
    )


@dataclass(frozen=True)
class QuasiStatic:
    """The quasi-static criterion over a run: all normal contact forces positive."""

    ok: bool
    """True when no foot pulled and no foot lifted while others held the surface."""
    n_negative: int
    """Samples where a touching foot's normal force was negative."""
    lifts: tuple[tuple[float, int], ...]
    """(t [s], foot) where a foot left the surface while another foot stayed in contact."""


def quasi_static_check(
    t_s: np.ndarray,
    foot_force_W: np.ndarray,
    normal_W: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0),
    threshold_N: float = 0.05,
) -> QuasiStatic:
    """Check eq. (24)'s normal components over a run and flag the limbs that would lift.

    t_s: (n,) [s]. foot_force_W: (n, k, 3) [N]. A foot is touching when its force norm
    exceeds threshold_N. A contact cannot pull, so a negative normal force is a violation;
    in a simulated or measured run (forces >= 0) the sign of it is a touching foot going to
    zero while the robot still stands on others: that limb lifts.
    """
    F = np.asarray(foot_force_W, dtype=float)
    n = np.asarray(normal_W, dtype=float)
    n = n / np.linalg.norm(n)
    touching = np.linalg.norm(F, axis=2) > threshold_N  # (n, k)
    fn = F @ n  # (n, k)
    n_neg = int(np.count_nonzero(touching & (fn < 0.0)))
    left = touching[:-1] & ~touching[1:]  # (n-1, k): foot j stops touching at sample i+1
    others = touching[1:].sum(axis=1, keepdims=True) > 0
    i_idx, j_idx = np.nonzero(left & others)
    t = np.asarray(t_s, dtype=float)
    lifts = tuple((float(t[i + 1]), int(j)) for i, j in zip(i_idx, j_idx, strict=True))
    return QuasiStatic(ok=n_neg == 0 and not lifts, n_negative=n_neg, lifts=lifts)


def surface_normal_W(tilt_deg: float) -> np.ndarray:
    """Outward unit normal of the table tilted by theta about W's y axis -> (3,): the
    table's z axis, R_y(theta) e_z, as app.model.mjcf builds it (+x edge down)."""
    th = math.radians(tilt_deg)
    return np.array([math.sin(th), 0.0, math.cos(th)])


def shared_table(
    limb_k_N_m: tuple[float, ...], touching: np.ndarray, k_table_N_m: float
) -> tuple[float, ...]:
    """Each limb in series with its share k_i / sum(k_touching) of one table spring [N/m]."""
    total = float(sum(limb_k_N_m[i] for i in touching))
    return tuple(series(k, k_table_N_m * k / total) for k in limb_k_N_m)


def predict_from_config(
    cfg: Config,
    v_approach_m_s: float | None = None,
    measured_ratio: float | None = None,
) -> ImpactPrediction:
    """Predictions for a :class:`app.config.Config`: emulated mass, the limbs that touch
    first in their rest posture (eq. 17, held or sliding feet) in parallel, in series with
    the table's spring.

    The robot is taken level (B parallel to W); the touching limbs are those whose feet lie
    within 1 mm of the lowest along the surface normal. v_approach_m_s: default the
    experiment's landing velocity [m/s]. measured_ratio: the tangential / normal foot force
    ratio measured in a run [-]; the regime is chosen from it against mu (default: the
    ratio a held foot needs, from the model).
    """
    from app.model.astro import Astro
    from app.model.emulated import emulated_body

    c = cfg
    n_W = surface_normal_W(c.surface.tilt_deg)
    v = c.experiment.landing_velocity_m_s if v_approach_m_s is None else v_approach_m_s
    k_surf = float(c.surface.stiffness_N_m)
    mass = float(emulated_body(c).mass_kg)
    mu, theta = float(c.surface.friction), math.radians(c.surface.tilt_deg)
    if c.robot.payload == "probe":
        return predict_impact(mass, [k_surf], float(v), mu, theta)
    astro = Astro(c.robot)
    q = astro.q_rest_rad
    k_joint = np.asarray(c.robot.limbs.joint_stiffness_Nm_rad, dtype=float)
    height = astro.rest_feet_B() @ n_W
    first = np.flatnonzero(height <= height.min() + 1e-3)
    C = [limb_compliance(astro.limb_jacobian(i, q), k_joint) for i in range(astro.n_limbs)]
    held = tuple(held_normal_stiffness(Ci, n_W) for Ci in C)
    sliding = tuple(normal_stiffness(Ci, n_W) for Ci in C)
    ratio = (
        max(held_force_ratio(C[i], n_W) for i in first)
        if measured_ratio is None
        else float(measured_ratio)
    )
    regime = foot_regime(mu, ratio)
    limb_k = shared_table(held if regime == "held" else sliding, first, k_surf)
    p = predict_impact(mass, [limb_k[i] for i in first], float(v), mu, theta, limb_k)
    return replace(
        p,
        foot_regime=regime,
        tangential_normal_ratio=ratio,
        ratio_source="model" if measured_ratio is None else "measured",
        limb_stiffness_held_N_m=held[int(first[0])],
        limb_stiffness_sliding_N_m=sliding[int(first[0])],
    )
